//! Winner-take-all over the aggregated costs, with the checks that turn a best guess into a
//! trusted one: the uniqueness test (the winner must clearly beat every disparity more than
//! 1 px away), the parabola through the winner and its two neighbours for sub-pixel disparity,
//! and the left–right check — the right image's own winners, read from the same aggregated
//! volume (`S(x_r + d, d)` for right pixel x_r), must point back to within `lr_max_diff` px.
//! Pixels that fail any check are 0 (invalid).

use crate::isa::dispatch;

/// What selection needs of the configuration.
#[derive(Clone, Copy)]
pub(crate) struct Selection {
    pub disparities: usize,
    pub uniqueness: u16,
    pub subpixel: bool,
    pub lr_max_diff: Option<u16>,
}

/// Marks a pixel without a winner in `left_winner`.
const NO_WINNER: u16 = u16::MAX;

/// `⌊2³² / divisor⌋ + 1`, for [`ceil_div`].
fn reciprocal(divisor: u32) -> u64 {
    (1u64 << 32) / divisor as u64 + 1
}

/// `⌈n / divisor⌉` without a division per pixel (its latency was a tenth of the selection's
/// time): an estimate by the reciprocal, then corrected to the exact value by comparing
/// products, so it is exact whatever the estimate's rounding.
#[inline(always)]
fn ceil_div(n: u32, divisor: u32, reciprocal: u64) -> u32 {
    let (n, divisor) = (n as u64, divisor as u64);
    // n ≤ 65 535 · 100 keeps the estimate within n / 2³² < 0.002 above n / divisor, so it is
    // ⌊n / divisor⌋ (a step down guards it anyway) and the ceiling is at most one step up:
    // two compares instead of loops whose exits the branch predictor missed.
    let mut quotient = (n * reciprocal) >> 32;
    quotient += u64::from(quotient * divisor < n);
    quotient -= u64::from(quotient > 0 && (quotient - 1) * divisor >= n);
    quotient as u32
}

/// Selects one row: `out` gets the disparities; the two buffers are scratch of `width`.
#[inline(always)]
fn select_row_body(
    sum_row: &[u16],
    selection: Selection,
    out: &mut [f32],
    right_best: &mut [u32],
    left_winner: &mut [u16],
) {
    let disparities = selection.disparities;
    let keep = 100 - selection.uniqueness as u32;
    let reciprocal = reciprocal(keep);
    let width = out.len();
    // Right pixel r's best so far lives at index width − 1 − r, so that for left pixel x the
    // right pixels x, x − 1, …, x − d are consecutive slots and the loop runs forwards.
    right_best.fill(u32::MAX);
    for (x, costs) in sum_row.chunks_exact(disparities).enumerate() {
        let reachable = disparities.min(x + 1);
        let costs = &costs[..reachable];
        let base = width - 1 - x;
        // Cost and disparity packed, so the smaller cost, then the smaller disparity, wins.
        let mut best = u32::MAX;
        for (d, (right, &cost)) in right_best[base..base + reachable]
            .iter_mut()
            .zip(costs)
            .enumerate()
        {
            let packed = ((cost as u32) << 16) | d as u32;
            *right = (*right).min(packed);
            best = best.min(packed);
        }
        let best_cost = (best >> 16) as u16;
        let winner = (best & 0xFFFF) as usize;
        // Rivals: costs c with c·(100 − u) < best·100, i.e. c < ⌈best·100 / (100 − u)⌉.
        let threshold =
            ceil_div(best_cost as u32 * 100, keep, reciprocal).min(u16::MAX as u32) as u16;
        // A u16 count keeps 16 lanes per vector (at most 1024 disparities).
        let rivals: u16 = costs.iter().map(|&c| u16::from(c < threshold)).sum();
        let near = costs[winner.saturating_sub(1)..(winner + 2).min(reachable)]
            .iter()
            .map(|&c| u16::from(c < threshold))
            .sum::<u16>();
        if rivals > near {
            left_winner[x] = NO_WINNER;
            out[x] = 0.0;
            continue;
        }
        left_winner[x] = winner as u16;
        let mut disparity = winner as f32;
        if selection.subpixel && winner > 0 && winner + 1 < reachable {
            let (before, at, after) = (
                costs[winner - 1] as f32,
                costs[winner] as f32,
                costs[winner + 1] as f32,
            );
            let curvature = before + after - 2.0 * at;
            if curvature > 0.0 {
                disparity += (before - after) / (2.0 * curvature);
            }
        }
        out[x] = disparity;
    }
    if let Some(max_diff) = selection.lr_max_diff {
        for (x, value) in out.iter_mut().enumerate() {
            let winner = left_winner[x];
            if winner == NO_WINNER {
                continue;
            }
            let right_x = x - winner as usize;
            let right_winner = (right_best[width - 1 - right_x] & 0xFFFF) as u16;
            if right_winner.abs_diff(winner) > max_diff {
                *value = 0.0;
            }
        }
    }
}

dispatch!(pub(crate) fn select_row(
    sum_row: &[u16],
    selection: Selection,
    out: &mut [f32],
    right_best: &mut [u32],
    left_winner: &mut [u16],
) => select_row_body);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ceiling_division_is_exact() {
        for divisor in 1..=100u32 {
            let reciprocal = reciprocal(divisor);
            for n in
                (0..70_000u32).chain([65_535 * 100, 65_535 * 100 - 1, u16::MAX as u32 * 100 + 99])
            {
                assert_eq!(
                    ceil_div(n, divisor, reciprocal),
                    n.div_ceil(divisor),
                    "{n} / {divisor}"
                );
            }
        }
    }
}
