//! The matching-cost volume: for left pixel (x, y) and disparity d, the Hamming distance
//! between its census string and that of right pixel (x − d, y), one byte per cost, laid out
//! `[y][x][d]`. Disparities that would look left of the right image's border get the largest
//! cost, so they never win on their own.

use crate::isa::dispatch;

/// Fills one row of the volume: `out` is `width × disparities` bytes; `reversed` is scratch
/// of `width` for the right row read backwards (so the loop over disparities runs forwards).
#[inline(always)]
fn cost_row_body(
    left: &[u64],
    right: &[u64],
    disparities: usize,
    max_cost: u8,
    out: &mut [u8],
    reversed: &mut [u64],
) {
    let width = left.len();
    for (slot, &code) in reversed.iter_mut().zip(right.iter().rev()) {
        *slot = code;
    }
    for (x, (&code, costs)) in left
        .iter()
        .zip(out.chunks_exact_mut(disparities))
        .enumerate()
    {
        let reachable = disparities.min(x + 1);
        let (matched, outside) = costs.split_at_mut(reachable);
        // right[x − d] for d = 0, 1, … is reversed[width − 1 − x + d].
        let start = width - 1 - x;
        for (cost, &other) in matched.iter_mut().zip(&reversed[start..start + reachable]) {
            *cost = (code ^ other).count_ones() as u8;
        }
        outside.fill(max_cost);
    }
}

dispatch!(pub(crate) fn cost_row(
    left: &[u64],
    right: &[u64],
    disparities: usize,
    max_cost: u8,
    out: &mut [u8],
    reversed: &mut [u64],
) => cost_row_body);
