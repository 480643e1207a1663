//! Semi-global aggregation (Hirschmüller 2008): along each path direction r the cost
//!
//! `L_r(p, d) = C(p, d) + min(L_r(p−r, d), L_r(p−r, d±1) + P1, min_k L_r(p−r, k) + P2') − min_k L_r(p−r, k)`
//!
//! is propagated pixel by pixel, and the sum over all paths `S(p, d)` is what the
//! winner-take-all reads. Subtracting the previous minimum keeps every `L_r ≤ C_max + P2`, so
//! u16 holds the costs and the sum of eight paths. P2' is the intensity-adaptive penalty
//! (a table indexed by the intensity step along the path).
//!
//! This file holds the recurrence itself, one row at a time: both horizontal paths of a row
//! (independent of every other row), and one step of a vertical or diagonal path from the
//! previous row's path costs to this row's. The order of rows and the threads live in
//! [`crate::pipeline`].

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
fn path_step<const ASSIGN: bool>(
    costs: &[u8],
    previous: &[u16],
    previous_min: u16,
    p1: u16,
    p2: u16,
    next: &mut [u16],
    sum: &mut [u16],
) -> u16 {
    let count = costs.len();
    let lower = &previous[..count];
    let centre = &previous[1..count + 1];
    let upper = &previous[2..count + 2];
    let next = &mut next[1..count + 1];
    let sum = &mut sum[..count];
    // Wrapping arithmetic that never wraps (every value stays below SENTINEL + P2, the sum of
    // eight paths below 2¹⁵): it keeps debug builds' overflow checks, which would stop the loop
    // vectorising, out of it.
    let jump = previous_min.wrapping_add(p2);
    let mut new_min = u16::MAX;
    for i in 0..count {
        let best = centre[i]
            .min(lower[i].wrapping_add(p1))
            .min(upper[i].wrapping_add(p1))
            .min(jump);
        let value = (costs[i] as u16).wrapping_add(best.wrapping_sub(previous_min));
        next[i] = value;
        sum[i] = if ASSIGN {
            value
        } else {
            sum[i].wrapping_add(value)
        };
        new_min = new_min.min(value);
    }
    new_min
}

/// A path's state before its first pixel: zero costs, so the first step yields the raw cost.
pub(crate) fn fresh_state(disparities: usize) -> Vec<u16> {
    let mut state = vec![0u16; disparities + 2];
    state[0] = SENTINEL;
    state[disparities + 1] = SENTINEL;
    state
}

/// Both horizontal paths over one row: `sum` (`width × D`) is overwritten with their sum.
#[inline(always)]
fn horizontal_row_body(
    costs: &[u8],
    intensity: &[u8],
    disparities: usize,
    penalties: Penalties<'_>,
    sum: &mut [u16],
    scratch: &mut [u16],
) {
    let width = intensity.len();
    let stride = disparities + 2;
    let (a, rest) = scratch.split_at_mut(stride);
    let (b, fresh) = rest.split_at_mut(stride);
    let fresh = &fresh[..stride];
    for forward in [true, false] {
        let (mut previous, mut next) = (&mut *a, &mut *b);
        previous.copy_from_slice(fresh);
        next.copy_from_slice(fresh);
        let mut previous_min = 0u16;
        for step in 0..width {
            let x = if forward { step } else { width - 1 - step };
            let p2 = if step == 0 {
                penalties.p2_by_step[0]
            } else {
                let before = if forward { x - 1 } else { x + 1 };
                penalties.p2_by_step[intensity[x].abs_diff(intensity[before]) as usize]
            };
            let cell = x * disparities..(x + 1) * disparities;
            let (costs, sum) = (&costs[cell.clone()], &mut sum[cell]);
            previous_min = if forward {
                path_step::<true>(costs, previous, previous_min, penalties.p1, p2, next, sum)
            } else {
                path_step::<false>(costs, previous, previous_min, penalties.p1, p2, next, sum)
            };
            std::mem::swap(&mut previous, &mut next);
        }
    }
}

dispatch!(pub(crate) fn horizontal_row(
    costs: &[u8],
    intensity: &[u8],
    disparities: usize,
    penalties: Penalties<'_>,
    sum: &mut [u16],
    scratch: &mut [u16],
) => horizontal_row_body);

/// A vertical or diagonal path over one row: pixel x follows pixel `x − dx` of the previous row
/// in the pass (`before`, with its intensities, path costs and minima; `None` on the first
/// row). Writes this row's path costs and minima to `next` and adds them to `sum`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn vertical_row_body(
    costs: &[u8],
    intensity: &[u8],
    before: Option<(&[u8], &[u16], &[u16])>,
    dx: isize,
    disparities: usize,
    penalties: Penalties<'_>,
    next: (&mut [u16], &mut [u16]),
    sum: &mut [u16],
    fresh: &[u16],
) {
    let width = intensity.len();
    let stride = disparities + 2;
    let (next_costs, next_mins) = next;
    for x in 0..width {
        let before_x = x as isize - dx;
        let (previous, previous_min, p2) = match before {
            Some((before_intensity, before_costs, before_mins))
                if before_x >= 0 && (before_x as usize) < width =>
            {
                let bx = before_x as usize;
                let step = intensity[x].abs_diff(before_intensity[bx]);
                (
                    &before_costs[bx * stride..(bx + 1) * stride],
                    before_mins[bx],
                    penalties.p2_by_step[step as usize],
                )
            }
            _ => (fresh, 0, penalties.p2_by_step[0]),
        };
        next_mins[x] = path_step::<false>(
            &costs[x * disparities..(x + 1) * disparities],
            previous,
            previous_min,
            penalties.p1,
            p2,
            &mut next_costs[x * stride..(x + 1) * stride],
            &mut sum[x * disparities..(x + 1) * disparities],
        );
    }
}

dispatch!(pub(crate) fn vertical_row(
    costs: &[u8],
    intensity: &[u8],
    before: Option<(&[u8], &[u16], &[u16])>,
    dx: isize,
    disparities: usize,
    penalties: Penalties<'_>,
    next: (&mut [u16], &mut [u16]),
    sum: &mut [u16],
    fresh: &[u16],
) => vertical_row_body);
