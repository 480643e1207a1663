//! The matching-cost volume: for left pixel (x, y) and disparity d, the Hamming distance
//! between its census string and that of right pixel (x − d, y), one byte per cost, laid out
//! `[y][x][d]`. Disparities that would look left of the right image's border get the largest
//! cost, so they never win on their own.
//!
//! The distance is summed byte by byte: the right row is split into byte planes (byte k of
//! every code, read backwards so the loop over disparities runs forwards), and the bit count
//! of a byte vectorises 32 disparities per AVX2 instruction, where a 64-bit count takes four.
//! (The sums are accumulated in the u32 that `count_ones` gives and narrowed once; u8 additions
//! throughout vectorise the same.)

use crate::isa::dispatch;

/// Most bytes a census code has (7×7: 48 bits).
const MAX_CODE_BYTES: usize = 6;

/// The costs of one left pixel whose code has the bytes `code` against the right planes
/// `rows` (each already started at the pixel's d = 0, as long as `costs`). With 3 bytes the
/// last three planes are ignored.
#[inline(always)]
fn pixel_costs<const SIX: bool>(code: [u8; 8], rows: [&[u8]; MAX_CODE_BYTES], costs: &mut [u8]) {
    let count = costs.len();
    let (r0, r1, r2) = (&rows[0][..count], &rows[1][..count], &rows[2][..count]);
    let (r3, r4, r5) = if SIX {
        (&rows[3][..count], &rows[4][..count], &rows[5][..count])
    } else {
        (&rows[0][..count], &rows[0][..count], &rows[0][..count])
    };
    let [c0, c1, c2, c3, c4, c5, _, _] = code;
    for i in 0..count {
        let mut sum =
            (c0 ^ r0[i]).count_ones() + (c1 ^ r1[i]).count_ones() + (c2 ^ r2[i]).count_ones();
        if SIX {
            sum +=
                (c3 ^ r3[i]).count_ones() + (c4 ^ r4[i]).count_ones() + (c5 ^ r5[i]).count_ones();
        }
        costs[i] = sum as u8;
    }
}

/// Fills one row of the volume: `out` is `width × disparities` bytes; `planes` is scratch of
/// `code_bytes × width` (3 for a 5×5 census, 6 for 7×7; codes have no bits above them).
#[inline(always)]
fn cost_row_body(
    left: &[u64],
    right: &[u64],
    disparities: usize,
    code_bytes: usize,
    max_cost: u8,
    out: &mut [u8],
    planes: &mut [u8],
) {
    let width = left.len();
    debug_assert!(code_bytes == 3 || code_bytes == MAX_CODE_BYTES);
    let planes = &mut planes[..code_bytes * width];
    // planes[k][width − 1 − x] = byte k of right[x].
    for (k, plane) in planes.chunks_exact_mut(width).enumerate() {
        for (slot, &code) in plane.iter_mut().zip(right.iter().rev()) {
            *slot = (code >> (8 * k)) as u8;
        }
    }
    for (x, (&code, costs)) in left
        .iter()
        .zip(out.chunks_exact_mut(disparities))
        .enumerate()
    {
        let reachable = disparities.min(x + 1);
        let (matched, outside) = costs.split_at_mut(reachable);
        // right[x − d] for d = 0, 1, … is planes[k][width − 1 − x + d].
        let start = width - 1 - x;
        let bytes = code.to_le_bytes();
        let row = |k: usize| {
            let plane = if k < code_bytes { k } else { 0 };
            &planes[plane * width + start..plane * width + width]
        };
        let rows = [row(0), row(1), row(2), row(3), row(4), row(5)];
        if code_bytes == 3 {
            pixel_costs::<false>(bytes, rows, matched);
        } else {
            pixel_costs::<true>(bytes, rows, matched);
        }
        outside.fill(max_cost);
    }
}

dispatch!(pub(crate) fn cost_row(
    left: &[u64],
    right: &[u64],
    disparities: usize,
    code_bytes: usize,
    max_cost: u8,
    out: &mut [u8],
    planes: &mut [u8],
) => cost_row_body);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::isa::Isa;

    #[test]
    fn the_byte_sums_are_the_hamming_distances_on_every_instruction_set() {
        let width = 77;
        let mut state = 99u64;
        let mut code = |bits: u32| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 7) & ((1u64 << bits) - 1)
        };
        for (bits, bytes) in [(24, 3), (48, 6)] {
            let left: Vec<u64> = (0..width).map(|_| code(bits)).collect();
            let right: Vec<u64> = (0..width).map(|_| code(bits)).collect();
            for disparities in [1, 5, 33, 64, 70] {
                let mut expected = vec![0u8; width * disparities];
                for x in 0..width {
                    for d in 0..disparities {
                        expected[x * disparities + d] = if d <= x {
                            (left[x] ^ right[x - d]).count_ones() as u8
                        } else {
                            bits as u8
                        };
                    }
                }
                for isa in Isa::ALL.into_iter().filter(|isa| isa.is_available()) {
                    let mut out = vec![0u8; width * disparities];
                    let mut planes = vec![0u8; bytes * width];
                    cost_row(
                        isa,
                        &left,
                        &right,
                        disparities,
                        bytes,
                        bits as u8,
                        &mut out,
                        &mut planes,
                    );
                    assert_eq!(out, expected, "{} {bits} bits {disparities}", isa.name());
                }
            }
        }
    }
}
