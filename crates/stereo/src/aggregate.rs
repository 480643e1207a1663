//! Semi-global aggregation (Hirschmüller 2008): along each path direction r the cost
//!
//! `L_r(p, d) = C(p, d) + min(L_r(p−r, d), L_r(p−r, d±1) + P1, min_k L_r(p−r, k) + P2') − min_k L_r(p−r, k)`
//!
//! is propagated pixel by pixel, and the sum over all paths `S(p, d)` is what the
//! winner-take-all reads. Subtracting the previous minimum keeps every `L_r ≤ C_max + P2`, so
//! u16 holds the sum of eight paths, and the path costs themselves fit a byte where
//! `C_max + P2 ≤ 255` (the defaults: 48 + 96), else u16 ([`PathCost`]). P2' is the
//! intensity-adaptive penalty (a table indexed by the intensity step along the path).
//!
//! This file holds the recurrence itself, one row at a time: both horizontal paths of a row
//! (independent of every other row), and one step of the vertical and diagonal paths, two or
//! three at once over a run of columns, from the previous row's path costs to this row's. The
//! order of rows and the threads live in [`crate::pipeline`].

use crate::isa::dispatch;

/// The out-of-range neighbours d = −1 and d = D of a path's previous costs: large enough never
/// to win after adding P1, small enough not to overflow.
pub(crate) const SENTINEL: u16 = u16::MAX / 4;

/// Penalties shared by every path.
#[derive(Clone, Copy)]
pub(crate) struct Penalties<'a> {
    pub p1: u16,
    /// P2' by the absolute intensity step 0–255 along the path.
    pub p2_by_step: &'a [u16; 256],
}

/// One step along a path at one pixel. `previous` holds the path's costs at the previous pixel
/// with a sentinel on each side (`D + 2` values), `next` receives this pixel's costs the same
/// way (only `1..=D` is written), `sum` gets them added (or, with `ASSIGN`, set: the first
/// path of a row, which saves clearing it). Returns the new minimum.
#[inline(always)]
fn path_step<T: PathCost, const ASSIGN: bool>(
    costs: &[u8],
    previous: &[T],
    previous_min: T,
    p1: T,
    p2: T,
    next: &mut [T],
    sum: &mut [u16],
) -> T {
    let count = costs.len();
    let lower = &previous[..count];
    let centre = &previous[1..count + 1];
    let upper = &previous[2..count + 2];
    let next = &mut next[1..count + 1];
    let sum = &mut sum[..count];
    let jump = previous_min.plus(p2);
    let mut new_min = T::SENTINEL;
    for i in 0..count {
        let value = value(
            costs[i],
            lower[i],
            centre[i],
            upper[i],
            jump,
            p1,
            previous_min,
        );
        next[i] = value;
        new_min = new_min.least(value);
        if !T::SPLIT_SUMS {
            sum[i] = if ASSIGN {
                value.widen()
            } else {
                sum[i].wrapping_add(value.widen())
            };
        }
    }
    if T::SPLIT_SUMS {
        let next = &next[..count];
        for i in 0..count {
            sum[i] = if ASSIGN {
                next[i].widen()
            } else {
                sum[i].wrapping_add(next[i].widen())
            };
        }
    }
    new_min
}

/// Both horizontal paths over one row: `sum` (`width × D`) is overwritten with their sum.
/// `scratch` holds `3 (D + 2)` path costs, the last third a fresh state.
#[inline(always)]
fn horizontal_row_body<T: PathCost>(
    costs: &[u8],
    intensity: &[u8],
    disparities: usize,
    penalties: Penalties<'_>,
    sum: &mut [u16],
    scratch: &mut [T],
) {
    let width = intensity.len();
    let stride = disparities + 2;
    let (a, rest) = scratch.split_at_mut(stride);
    let (b, fresh) = rest.split_at_mut(stride);
    let fresh = &fresh[..stride];
    let p1 = T::from_u16(penalties.p1);
    for forward in [true, false] {
        let (mut previous, mut next) = (&mut *a, &mut *b);
        previous.copy_from_slice(fresh);
        next.copy_from_slice(fresh);
        let mut previous_min = T::from_u16(0);
        for step in 0..width {
            let x = if forward { step } else { width - 1 - step };
            let p2 = if step == 0 {
                penalties.p2_by_step[0]
            } else {
                let before = if forward { x - 1 } else { x + 1 };
                penalties.p2_by_step[intensity[x].abs_diff(intensity[before]) as usize]
            };
            let p2 = T::from_u16(p2);
            let cell = x * disparities..(x + 1) * disparities;
            let (costs, sum) = (&costs[cell.clone()], &mut sum[cell]);
            previous_min = if forward {
                path_step::<T, true>(costs, previous, previous_min, p1, p2, next, sum)
            } else {
                path_step::<T, false>(costs, previous, previous_min, p1, p2, next, sum)
            };
            std::mem::swap(&mut previous, &mut next);
        }
    }
}

dispatch!(fn horizontal_row_u16(
    costs: &[u8],
    intensity: &[u8],
    disparities: usize,
    penalties: Penalties<'_>,
    sum: &mut [u16],
    scratch: &mut [u16],
) => horizontal_row_body::<u16>);

dispatch!(fn horizontal_row_u8(
    costs: &[u8],
    intensity: &[u8],
    disparities: usize,
    penalties: Penalties<'_>,
    sum: &mut [u16],
    scratch: &mut [u8],
) => horizontal_row_body::<u8>);

/// The type a vertical path's costs are kept in. Every value is at most `C_max + P2` and the
/// recurrence never needs more, so where that fits a byte (7×7 census: 48 + P2 ≤ 255, the
/// defaults' 144) the paths run on bytes, twice the lanes per instruction and half the memory
/// of u16, with the same results: `+ P1` and `+ P2` saturate, and a saturated candidate is at
/// least the centre one, so it never changes the minimum.
pub(crate) trait PathCost: Copy + Send + Sync + 'static {
    /// The out-of-range neighbours d = −1 and d = D.
    const SENTINEL: Self;
    /// Whether the sums are best added in a loop of their own (bytes: so the path loop keeps
    /// its byte lanes instead of the sums' 16-bit ones).
    const SPLIT_SUMS: bool;
    /// A penalty or cost that [`PathCost::fits`] said fits.
    fn from_u16(value: u16) -> Self;
    fn from_cost(cost: u8) -> Self;
    fn widen(self) -> u16;
    fn least(self, other: Self) -> Self;
    /// `self + penalty`, saturating for bytes (exact below the saturation, see above).
    fn plus(self, penalty: Self) -> Self;
    /// `self − other` for `self ≥ other`.
    fn minus(self, other: Self) -> Self;
    fn add(self, other: Self) -> Self;
    /// Whether every path cost of this configuration fits.
    fn fits(max_cost: u16, p2: u16) -> bool;
    /// [`horizontal_row_body`] on `isa`.
    fn horizontal_row(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        disparities: usize,
        penalties: Penalties<'_>,
        sum: &mut [u16],
        scratch: &mut [Self],
    );
    /// [`vertical_span_body`] on `isa`.
    #[allow(clippy::too_many_arguments)]
    fn vertical_span(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        before: Option<(&[u8], &[PathRow<'_, Self>])>,
        dxs: &[isize],
        span: std::ops::Range<usize>,
        disparities: usize,
        penalties: Penalties<'_>,
        next: &mut [PathRowMut<'_, Self>],
        sums: Sums<'_>,
        fresh: &[Self],
    );
}

impl PathCost for u16 {
    const SENTINEL: Self = SENTINEL;
    const SPLIT_SUMS: bool = false;
    fn from_u16(value: u16) -> Self {
        value
    }
    fn from_cost(cost: u8) -> Self {
        cost as u16
    }
    fn widen(self) -> u16 {
        self
    }
    fn least(self, other: Self) -> Self {
        Ord::min(self, other)
    }
    // Wrapping arithmetic that never wraps (every value stays below SENTINEL + P2): it keeps
    // debug builds' overflow checks, which would stop the loops vectorising, out of them.
    fn plus(self, penalty: Self) -> Self {
        self.wrapping_add(penalty)
    }
    fn minus(self, other: Self) -> Self {
        self.wrapping_sub(other)
    }
    fn add(self, other: Self) -> Self {
        self.wrapping_add(other)
    }
    fn fits(_: u16, _: u16) -> bool {
        true
    }
    fn horizontal_row(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        disparities: usize,
        penalties: Penalties<'_>,
        sum: &mut [u16],
        scratch: &mut [Self],
    ) {
        horizontal_row_u16(isa, costs, intensity, disparities, penalties, sum, scratch)
    }
    fn vertical_span(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        before: Option<(&[u8], &[PathRow<'_, Self>])>,
        dxs: &[isize],
        span: std::ops::Range<usize>,
        disparities: usize,
        penalties: Penalties<'_>,
        next: &mut [PathRowMut<'_, Self>],
        sums: Sums<'_>,
        fresh: &[Self],
    ) {
        vertical_span_u16(
            isa,
            costs,
            intensity,
            before,
            dxs,
            span,
            disparities,
            penalties,
            next,
            sums,
            fresh,
        )
    }
}

impl PathCost for u8 {
    const SENTINEL: Self = u8::MAX;
    const SPLIT_SUMS: bool = true;
    fn from_u16(value: u16) -> Self {
        value.min(u8::MAX as u16) as u8
    }
    fn from_cost(cost: u8) -> Self {
        cost
    }
    fn widen(self) -> u16 {
        self as u16
    }
    fn least(self, other: Self) -> Self {
        Ord::min(self, other)
    }
    fn plus(self, penalty: Self) -> Self {
        self.saturating_add(penalty)
    }
    fn minus(self, other: Self) -> Self {
        self.wrapping_sub(other)
    }
    fn add(self, other: Self) -> Self {
        self.wrapping_add(other)
    }
    fn fits(max_cost: u16, p2: u16) -> bool {
        max_cost as u32 + p2 as u32 <= u8::MAX as u32
    }
    fn horizontal_row(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        disparities: usize,
        penalties: Penalties<'_>,
        sum: &mut [u16],
        scratch: &mut [Self],
    ) {
        horizontal_row_u8(isa, costs, intensity, disparities, penalties, sum, scratch)
    }
    fn vertical_span(
        isa: crate::isa::Isa,
        costs: &[u8],
        intensity: &[u8],
        before: Option<(&[u8], &[PathRow<'_, Self>])>,
        dxs: &[isize],
        span: std::ops::Range<usize>,
        disparities: usize,
        penalties: Penalties<'_>,
        next: &mut [PathRowMut<'_, Self>],
        sums: Sums<'_>,
        fresh: &[Self],
    ) {
        vertical_span_u8(
            isa,
            costs,
            intensity,
            before,
            dxs,
            span,
            disparities,
            penalties,
            next,
            sums,
            fresh,
        )
    }
}

/// A path's state before its first pixel: zero costs, so the first step yields the raw cost.
pub(crate) fn fresh_path_state<T: PathCost>(disparities: usize) -> Vec<T> {
    let mut state = vec![T::from_u16(0); disparities + 2];
    state[0] = T::SENTINEL;
    state[disparities + 1] = T::SENTINEL;
    state
}

/// One vertical or diagonal path's costs at a run of consecutive columns of one row: `D + 2`
/// values per column (a sentinel on each side, as [`path_step`] wants) and each column's
/// minimum, the first column being `origin`.
pub(crate) struct PathRow<'a, T> {
    pub origin: usize,
    pub costs: &'a [T],
    pub mins: &'a [T],
}

/// Where a [`PathRow`] is written.
pub(crate) struct PathRowMut<'a, T> {
    pub origin: usize,
    pub costs: &'a mut [T],
    pub mins: &'a mut [T],
}

/// What a row of vertical paths does with its costs besides carrying them to the next row.
pub(crate) enum Sums<'a> {
    /// Nothing: columns a piece computes only so that its own columns of later rows are exact
    /// (see [`crate::pipeline`]).
    Skip,
    /// `sum = Σ paths`.
    Assign(&'a mut [u16]),
    /// `sum += Σ paths`.
    Add(&'a mut [u16]),
    /// `sum += base + Σ paths`.
    AddBase(&'a mut [u16], &'a [u16]),
}

const SKIP: u8 = 0;
const ASSIGN_MODE: u8 = 1;
const ADD: u8 = 2;
const ADD_BASE: u8 = 3;

/// One path's value: [`path_step`]'s recurrence, `jump` being the previous minimum plus P2'.
#[inline(always)]
fn value<T: PathCost>(cost: u8, lower: T, centre: T, upper: T, jump: T, p1: T, min: T) -> T {
    T::from_cost(cost).add(
        centre
            .least(lower.least(upper).plus(p1))
            .least(jump)
            .minus(min),
    )
}

/// `sum` (per `MODE`) gets `total` (and `base`).
#[inline(always)]
fn accumulate<const MODE: u8>(sum: &mut u16, base: u16, total: u16) {
    match MODE {
        ASSIGN_MODE => *sum = total,
        ADD => *sum = sum.wrapping_add(total),
        ADD_BASE => *sum = sum.wrapping_add(base).wrapping_add(total),
        _ => {}
    }
}

/// One pixel of two or three vertical paths at once (`THIRD`: the third one runs), so the cost
/// and the sum are read and written once for all of them. Returns the new minima.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fused_step<T: PathCost, const MODE: u8, const THIRD: bool>(
    costs: &[u8],
    previous: [&[T]; 3],
    previous_min: [T; 3],
    jump: [T; 3],
    p1: T,
    next0: &mut [T],
    next1: &mut [T],
    next2: &mut [T],
    sum: &mut [u16],
    base: &[u16],
) -> [T; 3] {
    let count = costs.len();
    let (l0, c0, u0) = (
        &previous[0][..count],
        &previous[0][1..count + 1],
        &previous[0][2..count + 2],
    );
    let (l1, c1, u1) = (
        &previous[1][..count],
        &previous[1][1..count + 1],
        &previous[1][2..count + 2],
    );
    let third = if THIRD { previous[2] } else { previous[0] };
    let (l2, c2, u2) = (&third[..count], &third[1..count + 1], &third[2..count + 2]);
    let next0 = &mut next0[1..count + 1];
    let next1 = &mut next1[1..count + 1];
    let next2 = if THIRD {
        &mut next2[1..count + 1]
    } else {
        &mut next2[..0]
    };
    let sum = if MODE == SKIP {
        &mut sum[..0]
    } else {
        &mut sum[..count]
    };
    let base = if MODE == ADD_BASE {
        &base[..count]
    } else {
        &base[..0]
    };
    let [m0, m1, m2] = previous_min;
    let [j0, j1, j2] = jump;
    let (mut n0, mut n1, mut n2) = (T::SENTINEL, T::SENTINEL, T::SENTINEL);
    for i in 0..count {
        let cost = costs[i];
        let v0 = value(cost, l0[i], c0[i], u0[i], j0, p1, m0);
        let v1 = value(cost, l1[i], c1[i], u1[i], j1, p1, m1);
        next0[i] = v0;
        next1[i] = v1;
        n0 = n0.least(v0);
        n1 = n1.least(v1);
        let mut total = v0.widen().wrapping_add(v1.widen());
        if THIRD {
            let v2 = value(cost, l2[i], c2[i], u2[i], j2, p1, m2);
            next2[i] = v2;
            n2 = n2.least(v2);
            total = total.wrapping_add(v2.widen());
        }
        if !T::SPLIT_SUMS && MODE != SKIP {
            let base = if MODE == ADD_BASE { base[i] } else { 0 };
            accumulate::<MODE>(&mut sum[i], base, total);
        }
    }
    if T::SPLIT_SUMS && MODE != SKIP {
        let (next0, next1) = (&next0[..count], &next1[..count]);
        for i in 0..count {
            let mut total = next0[i].widen().wrapping_add(next1[i].widen());
            if THIRD {
                total = total.wrapping_add(next2[i].widen());
            }
            let base = if MODE == ADD_BASE { base[i] } else { 0 };
            accumulate::<MODE>(&mut sum[i], base, total);
        }
    }
    [n0, n1, n2]
}

/// The vertical and diagonal paths of one row over the columns `span`: path k's pixel x
/// follows pixel `x − dxs[k]` of the previous row in the pass. `before` has the previous row's
/// intensities and each path's costs there (`None` on the pass's first row); pixels whose
/// predecessor lies outside the image start afresh. `costs` holds the row's matching costs of
/// the span's columns; `next` receives each path's costs, `sums` the sum of the span's columns.
/// Two paths (`dxs.len() == 2`) or three.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn vertical_span_body<T: PathCost>(
    costs: &[u8],
    intensity: &[u8],
    before: Option<(&[u8], &[PathRow<'_, T>])>,
    dxs: &[isize],
    span: std::ops::Range<usize>,
    disparities: usize,
    penalties: Penalties<'_>,
    next: &mut [PathRowMut<'_, T>],
    mut sums: Sums<'_>,
    fresh: &[T],
) {
    let width = intensity.len();
    let stride = disparities + 2;
    let paths = dxs.len();
    debug_assert!(paths == 2 || paths == 3);
    debug_assert!(next.len() == paths);
    let p1 = T::from_u16(penalties.p1);
    let fresh_jump = T::from_u16(penalties.p2_by_step[0]);
    let mut dummy_next: [T; 0] = [];
    for x in span.clone() {
        let mut previous = [fresh; 3];
        let mut previous_min = [T::from_u16(0); 3];
        let mut jump = [fresh_jump; 3];
        for k in 0..paths {
            let before_x = x as isize - dxs[k];
            if let Some((before_intensity, rows)) = before {
                if before_x >= 0 && (before_x as usize) < width {
                    let bx = before_x as usize;
                    let row = &rows[k];
                    let at = bx - row.origin;
                    previous[k] = &row.costs[at * stride..(at + 1) * stride];
                    previous_min[k] = row.mins[at];
                    let step = intensity[x].abs_diff(before_intensity[bx]);
                    jump[k] =
                        previous_min[k].plus(T::from_u16(penalties.p2_by_step[step as usize]));
                }
            }
        }
        let cell = (x - span.start) * disparities..(x - span.start + 1) * disparities;
        let costs = &costs[cell.clone()];
        let (first, rest) = next.split_at_mut(1);
        let (second, rest) = rest.split_at_mut(1);
        let (n0, n1) = (&mut first[0], &mut second[0]);
        let at0 = (x - n0.origin) * stride;
        let at1 = (x - n1.origin) * stride;
        let next0 = &mut n0.costs[at0..at0 + stride];
        let next1 = &mut n1.costs[at1..at1 + stride];
        let (next2, at2) = match rest.first_mut() {
            Some(n2) => {
                let at = (x - n2.origin) * stride;
                (&mut n2.costs[at..at + stride], x - n2.origin)
            }
            None => (&mut dummy_next[..], 0),
        };
        macro_rules! step {
            ($mode:expr, $third:expr, $sum:expr, $base:expr) => {
                fused_step::<T, { $mode }, { $third }>(
                    costs,
                    previous,
                    previous_min,
                    jump,
                    p1,
                    next0,
                    next1,
                    next2,
                    $sum,
                    $base,
                )
            };
        }
        let mins = match (&mut sums, paths == 3) {
            (Sums::Skip, true) => step!(SKIP, true, &mut [], &[]),
            (Sums::Skip, false) => step!(SKIP, false, &mut [], &[]),
            (Sums::Assign(sum), true) => step!(ASSIGN_MODE, true, &mut sum[cell], &[]),
            (Sums::Assign(sum), false) => step!(ASSIGN_MODE, false, &mut sum[cell], &[]),
            (Sums::Add(sum), true) => step!(ADD, true, &mut sum[cell], &[]),
            (Sums::Add(sum), false) => step!(ADD, false, &mut sum[cell], &[]),
            (Sums::AddBase(sum, base), true) => {
                step!(ADD_BASE, true, &mut sum[cell.clone()], &base[cell])
            }
            (Sums::AddBase(sum, base), false) => {
                step!(ADD_BASE, false, &mut sum[cell.clone()], &base[cell])
            }
        };
        n0.mins[x - n0.origin] = mins[0];
        n1.mins[x - n1.origin] = mins[1];
        if let Some(n2) = rest.first_mut() {
            n2.mins[at2] = mins[2];
        }
    }
}

dispatch!(fn vertical_span_u16(
    costs: &[u8],
    intensity: &[u8],
    before: Option<(&[u8], &[PathRow<'_, u16>])>,
    dxs: &[isize],
    span: std::ops::Range<usize>,
    disparities: usize,
    penalties: Penalties<'_>,
    next: &mut [PathRowMut<'_, u16>],
    sums: Sums<'_>,
    fresh: &[u16],
) => vertical_span_body::<u16>);

dispatch!(fn vertical_span_u8(
    costs: &[u8],
    intensity: &[u8],
    before: Option<(&[u8], &[PathRow<'_, u8>])>,
    dxs: &[isize],
    span: std::ops::Range<usize>,
    disparities: usize,
    penalties: Penalties<'_>,
    next: &mut [PathRowMut<'_, u8>],
    sums: Sums<'_>,
    fresh: &[u8],
) => vertical_span_body::<u8>);
