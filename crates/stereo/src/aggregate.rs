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
    sums: Sums<'_>,
    fresh: &[T],
) {
    debug_assert!(dxs.len() == 2 || dxs.len() == 3);
    debug_assert!(next.len() == dxs.len());
    let row = SpanRow {
        costs,
        intensity,
        before,
        dxs,
        first: span.start,
        disparities,
        penalties,
        fresh,
    };
    // The sums' mode and the path count are chosen once per span, not per pixel, so each
    // pixel loop is specialised and keeps its state in registers.
    match (sums, dxs.len() == 3) {
        (Sums::Skip, true) => row.steps::<SKIP, true>(span, next, &mut [], &[]),
        (Sums::Skip, false) => row.steps::<SKIP, false>(span, next, &mut [], &[]),
        (Sums::Assign(sum), true) => row.steps::<ASSIGN_MODE, true>(span, next, sum, &[]),
        (Sums::Assign(sum), false) => row.steps::<ASSIGN_MODE, false>(span, next, sum, &[]),
        (Sums::Add(sum), true) => row.steps::<ADD, true>(span, next, sum, &[]),
        (Sums::Add(sum), false) => row.steps::<ADD, false>(span, next, sum, &[]),
        (Sums::AddBase(sum, base), true) => row.steps::<ADD_BASE, true>(span, next, sum, base),
        (Sums::AddBase(sum, base), false) => row.steps::<ADD_BASE, false>(span, next, sum, base),
    }
}

/// What every pixel of one [`vertical_span_body`] call reads; `sum`, `base` and `costs` start
/// at column `first`.
struct SpanRow<'a, 'r, T> {
    costs: &'a [u8],
    intensity: &'a [u8],
    before: Option<(&'a [u8], &'a [PathRow<'r, T>])>,
    dxs: &'a [isize],
    first: usize,
    disparities: usize,
    penalties: Penalties<'a>,
    fresh: &'a [T],
}

impl<T: PathCost> SpanRow<'_, '_, T> {
    /// The columns of `span`: those whose predecessors all lie in the image in one tight loop,
    /// the one or two at the image's sides (and a pass's first row) pixel by pixel. Columns of
    /// one row are independent, so the order does not matter.
    #[inline(always)]
    fn steps<const MODE: u8, const THIRD: bool>(
        &self,
        span: std::ops::Range<usize>,
        next: &mut [PathRowMut<'_, T>],
        sum: &mut [u16],
        base: &[u16],
    ) {
        let width = self.intensity.len();
        let (lo, hi) = match self.before {
            Some(_) => {
                let left = self.dxs.iter().map(|&dx| dx.max(0) as usize).max();
                let right = self.dxs.iter().map(|&dx| (-dx).max(0) as usize).max();
                let lo = span.start.max(left.unwrap_or(0)).min(span.end);
                let hi = span
                    .end
                    .min(width.saturating_sub(right.unwrap_or(0)))
                    .max(lo);
                (lo, hi)
            }
            None => (span.end, span.end),
        };
        for x in (span.start..lo).chain(hi..span.end) {
            self.edge_step::<MODE, THIRD>(x, next, sum, base);
        }
        if lo < hi {
            self.interior::<MODE, THIRD>(lo..hi, next, sum, base);
        }
    }

    /// One pixel, each path from its predecessor where that lies in the image, else afresh.
    #[inline(always)]
    fn edge_step<const MODE: u8, const THIRD: bool>(
        &self,
        x: usize,
        next: &mut [PathRowMut<'_, T>],
        sum: &mut [u16],
        base: &[u16],
    ) {
        let (d, stride) = (self.disparities, self.disparities + 2);
        let width = self.intensity.len();
        let penalties = self.penalties;
        let fresh_jump = T::from_u16(penalties.p2_by_step[0]);
        let mut previous = [self.fresh; 3];
        let mut previous_min = [T::from_u16(0); 3];
        let mut jump = [fresh_jump; 3];
        for (k, &dx) in self.dxs.iter().enumerate() {
            let before_x = x as isize - dx;
            if let Some((before_intensity, rows)) = self.before {
                if before_x >= 0 && (before_x as usize) < width {
                    let bx = before_x as usize;
                    let row = &rows[k];
                    let at = bx - row.origin;
                    previous[k] = &row.costs[at * stride..(at + 1) * stride];
                    previous_min[k] = row.mins[at];
                    let step = self.intensity[x].abs_diff(before_intensity[bx]);
                    jump[k] =
                        previous_min[k].plus(T::from_u16(penalties.p2_by_step[step as usize]));
                }
            }
        }
        let cell = (x - self.first) * d..(x - self.first + 1) * d;
        let (sum, base) = cell_sums::<MODE>(sum, base, cell.clone());
        let [n0, n1, rest @ ..] = next else {
            unreachable!("two or three paths")
        };
        let (at0, at1) = (x - n0.origin, x - n1.origin);
        let mut none: [T; 0] = [];
        let (next2, at2) = match rest.first_mut() {
            Some(n2) if THIRD => {
                let at = x - n2.origin;
                (
                    &mut n2.costs[at * stride..(at + 1) * stride],
                    Some((at, &mut *n2.mins)),
                )
            }
            _ => (&mut none[..], None),
        };
        let mins = fused_step::<T, MODE, THIRD>(
            &self.costs[cell],
            previous,
            previous_min,
            jump,
            T::from_u16(penalties.p1),
            &mut n0.costs[at0 * stride..(at0 + 1) * stride],
            &mut n1.costs[at1 * stride..(at1 + 1) * stride],
            next2,
            sum,
            base,
        );
        n0.mins[at0] = mins[0];
        n1.mins[at1] = mins[1];
        if let Some((at, mins2)) = at2 {
            mins2[at] = mins[2];
        }
    }

    /// The columns `columns`, whose predecessors all lie in the image: every path's slices
    /// cut once, then one step per pixel.
    #[inline(always)]
    fn interior<const MODE: u8, const THIRD: bool>(
        &self,
        columns: std::ops::Range<usize>,
        next: &mut [PathRowMut<'_, T>],
        sum: &mut [u16],
        base: &[u16],
    ) {
        let (d, stride) = (self.disparities, self.disparities + 2);
        let count = columns.len();
        let (before_intensity, rows) = self.before.expect("interior columns have a row before");
        let table = self.penalties.p2_by_step;
        let p1 = T::from_u16(self.penalties.p1);
        // Path k's state before column `columns.start + j` at index j (the third path stands
        // in for itself only when it runs).
        let path = |k: usize| {
            let k = if k < self.dxs.len() { k } else { 0 };
            let row = &rows[k];
            let start = (columns.start as isize - self.dxs[k]) as usize;
            let at = start - row.origin;
            (
                &row.costs[at * stride..(at + count) * stride],
                &row.mins[at..at + count],
                &before_intensity[start..start + count],
            )
        };
        let ((prev0, mins0, i0), (prev1, mins1, i1), (prev2, mins2, i2)) =
            (path(0), path(1), path(2));
        let intensity = &self.intensity[columns.clone()];
        let offset = columns.start - self.first;
        let costs = &self.costs[offset * d..(offset + count) * d];
        let (sum, base) = cell_sums::<MODE>(sum, base, offset * d..(offset + count) * d);
        let [n0, n1, rest @ ..] = next else {
            unreachable!("two or three paths")
        };
        let cut = |n: &mut PathRowMut<'_, T>| {
            let at = columns.start - n.origin;
            (at * stride..(at + count) * stride, at..at + count)
        };
        let (c0, m0) = cut(n0);
        let (c1, m1) = cut(n1);
        let (next0, out0) = (&mut n0.costs[c0], &mut n0.mins[m0]);
        let (next1, out1) = (&mut n1.costs[c1], &mut n1.mins[m1]);
        let (mut none, mut no_mins): ([T; 0], [T; 0]) = ([], []);
        let (next2, out2) = match rest.first_mut() {
            Some(n2) if THIRD => {
                let (c2, m2) = cut(n2);
                (&mut n2.costs[c2], &mut n2.mins[m2])
            }
            _ => (&mut none[..], &mut no_mins[..]),
        };
        for j in 0..count {
            let here = intensity[j];
            let jump =
                |min: T, before: u8| min.plus(T::from_u16(table[here.abs_diff(before) as usize]));
            let previous_min = [mins0[j], mins1[j], if THIRD { mins2[j] } else { mins0[j] }];
            let jumps = [
                jump(previous_min[0], i0[j]),
                jump(previous_min[1], i1[j]),
                if THIRD {
                    jump(previous_min[2], i2[j])
                } else {
                    previous_min[0]
                },
            ];
            let state = j * stride..(j + 1) * stride;
            let previous = [
                &prev0[state.clone()],
                &prev1[state.clone()],
                if THIRD {
                    &prev2[state.clone()]
                } else {
                    &prev0[state.clone()]
                },
            ];
            let cell = j * d..(j + 1) * d;
            let (sum, base) = cell_sums::<MODE>(sum, base, cell.clone());
            let next2 = if THIRD {
                &mut next2[state.clone()]
            } else {
                &mut next2[..0]
            };
            let mins = fused_step::<T, MODE, THIRD>(
                &costs[cell],
                previous,
                previous_min,
                jumps,
                p1,
                &mut next0[state.clone()],
                &mut next1[state],
                next2,
                sum,
                base,
            );
            out0[j] = mins[0];
            out1[j] = mins[1];
            if THIRD {
                out2[j] = mins[2];
            }
        }
    }
}

/// The sums (and stored sums) of `cell`, empty where `MODE` does not use them.
#[inline(always)]
fn cell_sums<'s, 'b, const MODE: u8>(
    sum: &'s mut [u16],
    base: &'b [u16],
    cell: std::ops::Range<usize>,
) -> (&'s mut [u16], &'b [u16]) {
    let sum = if MODE == SKIP {
        &mut sum[..0]
    } else {
        &mut sum[cell.clone()]
    };
    let base = if MODE == ADD_BASE {
        &base[cell]
    } else {
        &base[..0]
    };
    (sum, base)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::isa::Isa;

    /// A small generator, so the test needs no crate.
    struct Lcg(u64);

    impl Lcg {
        fn below(&mut self, bound: u32) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 33) % bound as u64) as u32
        }
    }

    /// One row of vertical paths by the recurrence written out pixel by pixel in u32, against
    /// [`PathCost::vertical_span`] of every cost type and instruction set, over spans that touch
    /// the image's sides and spans that do not, with and without a row before, in every mode.
    fn check<T: PathCost>(seed: u64) {
        let (width, disparities, max_cost, p1, p2) = (37usize, 19usize, 48u32, 6u16, 96u16);
        let stride = disparities + 2;
        let mut table = [0u16; 256];
        for (step, p) in table.iter_mut().enumerate() {
            *p = (p2 as usize * 16 / (16 + step)).max(p1 as usize) as u16;
        }
        let penalties = Penalties {
            p1,
            p2_by_step: &table,
        };
        let mut random = Lcg(seed);
        let costs: Vec<u8> = (0..width * disparities)
            .map(|_| random.below(max_cost + 1) as u8)
            .collect();
        let intensity: Vec<u8> = (0..width).map(|_| random.below(256) as u8).collect();
        let before_intensity: Vec<u8> = (0..width).map(|_| random.below(256) as u8).collect();
        let fresh = fresh_path_state::<T>(disparities);
        for dxs in [&[-1isize, 1][..], &[-1, 0, 1][..]] {
            let paths = dxs.len();
            // The previous row's states, each column's minimum the true one.
            let mut before_costs = vec![T::SENTINEL; paths * width * stride];
            let mut before_mins = vec![T::SENTINEL; paths * width];
            for (column, min) in before_costs.chunks_mut(stride).zip(&mut before_mins) {
                let values: Vec<u32> = (0..disparities)
                    .map(|_| random.below(max_cost + p2 as u32 + 1))
                    .collect();
                for (slot, &v) in column[1..=disparities].iter_mut().zip(&values) {
                    *slot = T::from_u16(v as u16);
                }
                *min = T::from_u16(*values.iter().min().unwrap() as u16);
            }
            let rows: Vec<PathRow<'_, T>> = (0..paths)
                .map(|k| PathRow {
                    origin: 0,
                    costs: &before_costs[k * width * stride..(k + 1) * width * stride],
                    mins: &before_mins[k * width..(k + 1) * width],
                })
                .collect();
            let base: Vec<u16> = (0..width * disparities)
                .map(|_| random.below(2000) as u16)
                .collect();
            let start: Vec<u16> = (0..width * disparities)
                .map(|_| random.below(2000) as u16)
                .collect();
            for has_before in [false, true] {
                // Path k's value at (x, d) and its minimum at x, by the recurrence.
                let expected = |k: usize, x: usize| -> (Vec<u32>, u32) {
                    let bx = x as isize - dxs[k];
                    let inside = has_before && bx >= 0 && (bx as usize) < width;
                    let (previous, min, jump): (Vec<u32>, u32, u32) = if inside {
                        let bx = bx as usize;
                        let column = &before_costs[(k * width + bx) * stride..][..stride];
                        let min = before_mins[k * width + bx].widen() as u32;
                        let step = intensity[x].abs_diff(before_intensity[bx]) as usize;
                        let previous = column.iter().map(|v| v.widen() as u32).collect();
                        (previous, min, min + table[step] as u32)
                    } else {
                        let previous = fresh.iter().map(|v| v.widen() as u32).collect();
                        (previous, 0, table[0] as u32)
                    };
                    let values: Vec<u32> = (0..disparities)
                        .map(|d| {
                            let cost = costs[x * disparities + d] as u32;
                            let neighbour = previous[d].min(previous[d + 2]) + p1 as u32;
                            cost + previous[d + 1].min(neighbour).min(jump) - min
                        })
                        .collect();
                    let least = *values.iter().min().unwrap();
                    (values, least)
                };
                for span in [0..width, 0..9, 5..20, 20..width] {
                    for mode in 0..4 {
                        let mut next_costs = vec![T::SENTINEL; paths * width * stride];
                        let mut next_mins = vec![T::SENTINEL; paths * width];
                        let cells = span.start * disparities..span.end * disparities;
                        let mut sum = start[cells.clone()].to_vec();
                        for isa in Isa::ALL.into_iter().filter(|isa| isa.is_available()) {
                            sum.copy_from_slice(&start[cells.clone()]);
                            let mut next: Vec<PathRowMut<'_, T>> = next_costs
                                .chunks_mut(width * stride)
                                .zip(next_mins.chunks_mut(width))
                                .map(|(costs, mins)| PathRowMut {
                                    origin: 0,
                                    costs,
                                    mins,
                                })
                                .collect();
                            let sums = match mode {
                                0 => Sums::Skip,
                                1 => Sums::Assign(&mut sum),
                                2 => Sums::Add(&mut sum),
                                _ => Sums::AddBase(&mut sum, &base[cells.clone()]),
                            };
                            T::vertical_span(
                                isa,
                                &costs[cells.clone()],
                                &intensity,
                                has_before.then_some((&before_intensity[..], &rows[..])),
                                dxs,
                                span.clone(),
                                disparities,
                                penalties,
                                &mut next,
                                sums,
                                &fresh,
                            );
                            drop(next);
                            for x in span.clone() {
                                let mut total = vec![0u32; disparities];
                                for k in 0..paths {
                                    let (values, least) = expected(k, x);
                                    let at = (k * width + x) * stride;
                                    let got: Vec<u32> = next_costs[at + 1..at + 1 + disparities]
                                        .iter()
                                        .map(|v| v.widen() as u32)
                                        .collect();
                                    let context = format!("{} {dxs:?} x {x} k {k}", isa.name());
                                    assert_eq!(got, values, "{context}");
                                    assert_eq!(next_mins[k * width + x].widen() as u32, least);
                                    for (t, v) in total.iter_mut().zip(&values) {
                                        *t += v;
                                    }
                                }
                                for (d, &total) in total.iter().enumerate() {
                                    let (i, at) =
                                        ((x - span.start) * disparities + d, x * disparities + d);
                                    let (s, b, t) = (start[at], base[at], total as u16);
                                    let want = match mode {
                                        0 => s,
                                        1 => t,
                                        2 => s.wrapping_add(t),
                                        _ => s.wrapping_add(b).wrapping_add(t),
                                    };
                                    assert_eq!(sum[i], want, "mode {mode} x {x} d {d}");
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn vertical_paths_follow_the_recurrence_on_every_instruction_set() {
        check::<u8>(5);
        check::<u16>(6);
    }
}
