//! The fixed resampling operators of the networks on NCHW planes: max-pool 3×3 / 2 / 1 and
//! separable bilinear resizing (`align_corners` true or false).
//!
//! Each plane is independent, so planes are split over threads and every output value is
//! computed the same way whatever the thread count. The max-pool is exact (a maximum of the
//! same values, whatever the order); bilinear values are `w₀·x₀ + w₁·x₁` per axis, width
//! first, with PyTorch's source coordinates, and agree with burn's `interpolate` to rounding.

use rayon::prelude::*;

/// Planes below this many output values are grouped per task (thread hand-off dominates).
const MIN_TASK_VALUES: usize = 16 * 1024;

/// Output side of the max-pool (kernel 3, stride 2, padding 1) for an input side.
pub fn pool_size(size: usize) -> usize {
    (size - 1) / 2 + 1
}

/// Max-pool kernel 3, stride 2, padding 1 (padding never wins) of `planes` planes of
/// `height × width`; returns `planes` planes of `pool_size(height) × pool_size(width)`.
pub fn max_pool3_stride2(input: &[f32], planes: usize, height: usize, width: usize) -> Vec<f32> {
    assert_eq!(
        input.len(),
        planes * height * width,
        "max-pool input length"
    );
    assert!(height > 0 && width > 0, "max-pool of an empty plane");
    let (out_height, out_width) = (pool_size(height), pool_size(width));
    let mut output = vec![0.0f32; planes * out_height * out_width];
    let per_task = (MIN_TASK_VALUES / (out_height * out_width)).max(1);
    output
        .par_chunks_mut(per_task * out_height * out_width)
        .zip(input.par_chunks(per_task * height * width))
        .for_each(|(out_planes, in_planes)| {
            let mut row_max = vec![0.0f32; out_width];
            for (out, plane) in out_planes
                .chunks_exact_mut(out_height * out_width)
                .zip(in_planes.chunks_exact(height * width))
            {
                for (oy, out_row) in out.chunks_exact_mut(out_width).enumerate() {
                    // Rows 2·oy − 1, 2·oy, 2·oy + 1 that exist.
                    let rows = (2 * oy).saturating_sub(1)..(2 * oy + 2).min(height);
                    for (r, y) in rows.enumerate() {
                        let row = &plane[y * width..(y + 1) * width];
                        horizontal_max3(row, &mut row_max);
                        if r == 0 {
                            out_row.copy_from_slice(&row_max);
                        } else {
                            for (o, &m) in out_row.iter_mut().zip(&row_max) {
                                *o = o.max(m);
                            }
                        }
                    }
                }
            }
        });
    output
}

/// [`max_pool3_stride2`] that also returns, for each output, the flat index within its plane of
/// the input that won (the first of equal maxima in row-major order, as PyTorch picks), for the
/// backward in training.
pub fn max_pool3_stride2_indexed(
    input: &[f32],
    planes: usize,
    height: usize,
    width: usize,
) -> (Vec<f32>, Vec<u32>) {
    assert_eq!(
        input.len(),
        planes * height * width,
        "max-pool input length"
    );
    assert!(height > 0 && width > 0, "max-pool of an empty plane");
    assert!(
        height * width <= u32::MAX as usize,
        "max-pool plane too large for u32 indices"
    );
    let (out_height, out_width) = (pool_size(height), pool_size(width));
    let out_plane = out_height * out_width;
    let mut output = vec![0.0f32; planes * out_plane];
    let mut indices = vec![0u32; planes * out_plane];
    let per_task = (MIN_TASK_VALUES / out_plane).max(1);
    output
        .par_chunks_mut(per_task * out_plane)
        .zip(indices.par_chunks_mut(per_task * out_plane))
        .zip(input.par_chunks(per_task * height * width))
        .for_each(|((out_planes, index_planes), in_planes)| {
            let mut row_max = vec![0.0f32; out_width];
            let mut row_column = vec![0u32; out_width];
            for ((out, winners), plane) in out_planes
                .chunks_exact_mut(out_plane)
                .zip(index_planes.chunks_exact_mut(out_plane))
                .zip(in_planes.chunks_exact(height * width))
            {
                pool_plane_indexed(
                    plane,
                    [height, width],
                    (out, winners),
                    (&mut row_max, &mut row_column),
                );
            }
        });
    (output, indices)
}

/// One plane of [`max_pool3_stride2_indexed`], row by row as [`max_pool3_stride2`]: each input
/// row's maximum of three (the first of equals) and its column, then the rows combined top to
/// bottom keeping the first of equals, which is the first in row-major order. `row_max` and
/// `row_column` are scratch of the output width. A plain function over copied sizes: as a
/// closure inside the parallel iterator the loops measured several times slower.
fn pool_plane_indexed(
    plane: &[f32],
    [height, width]: [usize; 2],
    (out, winners): (&mut [f32], &mut [u32]),
    (row_max, row_column): (&mut [f32], &mut [u32]),
) {
    let out_width = row_max.len();
    for (oy, (out_row, winner_row)) in out
        .chunks_exact_mut(out_width)
        .zip(winners.chunks_exact_mut(out_width))
        .enumerate()
    {
        let rows = (2 * oy).saturating_sub(1)..(2 * oy + 2).min(height);
        for (r, y) in rows.enumerate() {
            let row = &plane[y * width..(y + 1) * width];
            horizontal_max3_indexed(row, row_max, row_column);
            let offset = (y * width) as u32;
            for (((out, winner), &m), &column) in out_row
                .iter_mut()
                .zip(winner_row.iter_mut())
                .zip(row_max.iter())
                .zip(row_column.iter())
            {
                if r == 0 || m > *out {
                    *out = m;
                    *winner = offset + column;
                }
            }
        }
    }
}

/// [`horizontal_max3`] with the column of the first maximum.
#[inline]
fn horizontal_max3_indexed(row: &[f32], out: &mut [f32], columns: &mut [u32]) {
    for (i, (o, column)) in out.iter_mut().zip(columns.iter_mut()).enumerate() {
        let centre = 2 * i;
        let (mut m, mut at) = if centre > 0 {
            (row[centre - 1], centre - 1)
        } else {
            (row[centre], centre)
        };
        for (x, &value) in row.iter().enumerate().take(centre + 2).skip(centre) {
            if value > m {
                m = value;
                at = x;
            }
        }
        *o = m;
        *column = at as u32;
    }
}

/// The gradient of the max-pool with respect to its input: each output's gradient goes to the
/// input [`max_pool3_stride2_indexed`] chose, added in output order within each plane.
pub fn max_pool3_stride2_backward(
    grad: &[f32],
    indices: &[u32],
    planes: usize,
    height: usize,
    width: usize,
) -> Vec<f32> {
    let out_plane = pool_size(height) * pool_size(width);
    assert_eq!(grad.len(), planes * out_plane, "max-pool gradient length");
    assert_eq!(indices.len(), grad.len(), "max-pool indices length");
    let mut input = vec![0.0f32; planes * height * width];
    let per_task = (MIN_TASK_VALUES / out_plane).max(1);
    input
        .par_chunks_mut(per_task * height * width)
        .zip(grad.par_chunks(per_task * out_plane))
        .zip(indices.par_chunks(per_task * out_plane))
        .for_each(|((in_planes, grad_planes), index_planes)| {
            for ((plane, grads), winners) in in_planes
                .chunks_exact_mut(height * width)
                .zip(grad_planes.chunks_exact(out_plane))
                .zip(index_planes.chunks_exact(out_plane))
            {
                for (&g, &winner) in grads.iter().zip(winners) {
                    plane[winner as usize] += g;
                }
            }
        });
    input
}

/// `out[i] = max(row[2i − 1], row[2i], row[2i + 1])` over the entries that exist.
#[inline]
fn horizontal_max3(row: &[f32], out: &mut [f32]) {
    let width = row.len();
    for (i, o) in out.iter_mut().enumerate() {
        let centre = 2 * i;
        let mut m = row[centre];
        if centre > 0 {
            m = m.max(row[centre - 1]);
        }
        if centre + 1 < width {
            m = m.max(row[centre + 1]);
        }
        *o = m;
    }
}

/// The two source indices and weights of each output position along one axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tap {
    first: usize,
    second: usize,
    first_weight: f32,
    second_weight: f32,
}

/// PyTorch's bilinear source coordinates along an axis of `input` → `output` values.
fn taps(input: usize, output: usize, align_corners: bool) -> Vec<Tap> {
    (0..output)
        .map(|o| {
            let source = if align_corners {
                if output > 1 {
                    o as f64 * (input - 1) as f64 / (output - 1) as f64
                } else {
                    0.0
                }
            } else {
                ((o as f64 + 0.5) * input as f64 / output as f64 - 0.5).max(0.0)
            };
            let first = (source.floor() as usize).min(input - 1);
            let second = (first + 1).min(input - 1);
            let fraction = (source - first as f64) as f32;
            Tap {
                first,
                second,
                first_weight: 1.0 - fraction,
                second_weight: fraction,
            }
        })
        .collect()
}

/// Bilinear resizing of `planes` planes of `height × width` to `size` = `[height', width']`.
pub fn resize_bilinear(
    input: &[f32],
    planes: usize,
    height: usize,
    width: usize,
    size: [usize; 2],
    align_corners: bool,
) -> Vec<f32> {
    assert_eq!(input.len(), planes * height * width, "resize input length");
    assert!(height > 0 && width > 0, "resize of an empty plane");
    let [out_height, out_width] = size;
    let rows = taps(height, out_height, align_corners);
    let columns = taps(width, out_width, align_corners);
    let len = planes * out_height * out_width;
    if len == 0 {
        return Vec::new();
    }
    // Every value is written below (no zero fill needed).
    let mut output: Vec<f32> = Vec::with_capacity(len);
    let per_task = (MIN_TASK_VALUES / (out_height * out_width)).max(1);
    output.spare_capacity_mut()[..len]
        .par_chunks_mut(per_task * out_height * out_width)
        .zip(input.par_chunks(per_task * height * width))
        .for_each(|(out_planes, in_planes)| {
            // The plane resized along its width, every input row.
            let mut wide = vec![0.0f32; height * out_width];
            for (out, plane) in out_planes
                .chunks_exact_mut(out_height * out_width)
                .zip(in_planes.chunks_exact(height * width))
            {
                for (wide_row, row) in wide
                    .chunks_exact_mut(out_width)
                    .zip(plane.chunks_exact(width))
                {
                    for (o, tap) in wide_row.iter_mut().zip(&columns) {
                        *o =
                            row[tap.first] * tap.first_weight + row[tap.second] * tap.second_weight;
                    }
                }
                for (out_row, tap) in out.chunks_exact_mut(out_width).zip(&rows) {
                    let first = &wide[tap.first * out_width..(tap.first + 1) * out_width];
                    let second = &wide[tap.second * out_width..(tap.second + 1) * out_width];
                    for ((o, &a), &b) in out_row.iter_mut().zip(first).zip(second) {
                        o.write(a * tap.first_weight + b * tap.second_weight);
                    }
                }
            }
        });
    // SAFETY: the chunks cover the `len` values and every one was written.
    unsafe { output.set_len(len) };
    output
}

/// The gradient of [`resize_bilinear`] with respect to its input: `planes` planes of
/// `height × width` from the output gradient `grad` (`planes` planes of `size`). The forward is
/// `out = R · in · Cᵀ` with the row and column tap matrices `R` and `C`; this is `Rᵀ · grad · C`,
/// each output row and column adding its two weighted shares to its sources in increasing order,
/// so the result does not depend on the thread count.
pub fn resize_bilinear_backward(
    grad: &[f32],
    planes: usize,
    [height, width]: [usize; 2],
    size: [usize; 2],
    align_corners: bool,
) -> Vec<f32> {
    let [out_height, out_width] = size;
    assert_eq!(
        grad.len(),
        planes * out_height * out_width,
        "resize gradient length"
    );
    assert!(height > 0 && width > 0, "resize of an empty plane");
    let rows = taps(height, out_height, align_corners);
    let columns = taps(width, out_width, align_corners);
    let mut input = vec![0.0f32; planes * height * width];
    if out_height * out_width == 0 {
        return input;
    }
    let per_task = (MIN_TASK_VALUES / (out_height * out_width)).max(1);
    input
        .par_chunks_mut(per_task * height * width)
        .zip(grad.par_chunks(per_task * out_height * out_width))
        .for_each(|(in_planes, grad_planes)| {
            let mut wide = vec![0.0f32; height * out_width];
            for (plane_in, plane_grad) in in_planes
                .chunks_exact_mut(height * width)
                .zip(grad_planes.chunks_exact(out_height * out_width))
            {
                wide.fill(0.0);
                for (grad_row, tap) in plane_grad.chunks_exact(out_width).zip(&rows) {
                    for (share, weight) in [
                        (tap.first, tap.first_weight),
                        (tap.second, tap.second_weight),
                    ] {
                        let target = &mut wide[share * out_width..(share + 1) * out_width];
                        for (t, &g) in target.iter_mut().zip(grad_row) {
                            *t += g * weight;
                        }
                    }
                }
                for (row, wide_row) in plane_in
                    .chunks_exact_mut(width)
                    .zip(wide.chunks_exact(out_width))
                {
                    for (&g, tap) in wide_row.iter().zip(&columns) {
                        row[tap.first] += g * tap.first_weight;
                        row[tap.second] += g * tap.second_weight;
                    }
                }
            }
        });
    input
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsampling_taps_are_the_quarter_weights() {
        let taps = taps(4, 8, false);
        assert_eq!((taps[0].first, taps[0].second_weight), (0, 0.0));
        assert_eq!((taps[2].first, taps[2].first_weight), (0, 0.25));
        assert_eq!((taps[3].first, taps[3].first_weight), (1, 0.75));
        assert_eq!((taps[7].first, taps[7].second), (3, 3));
    }

    #[test]
    fn max_pool_by_hand() {
        // 1 plane, 3×4: the windows of output (0, 1) are rows 0–1, columns 1–3.
        let input = [1.0, 5.0, 2.0, 0.0, 3.0, 1.0, 9.0, 4.0, 7.0, 0.0, 0.0, 8.0];
        let out = max_pool3_stride2(&input, 1, 3, 4);
        assert_eq!(out, vec![5.0, 9.0, 7.0, 9.0]);
        let (indexed, winners) = max_pool3_stride2_indexed(&input, 1, 3, 4);
        assert_eq!(indexed, out);
        assert_eq!(winners, vec![1, 6, 8, 6]);
        // Output (0, 1) and (1, 1) both took the 9 at index 6: its gradient is their sum.
        let grad = max_pool3_stride2_backward(&[1.0, 2.0, 3.0, 4.0], &winners, 1, 3, 4);
        assert_eq!(
            grad,
            vec![0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 6.0, 0.0, 3.0, 0.0, 0.0, 0.0]
        );
    }

    #[test]
    fn equal_maxima_go_to_the_first_in_row_major_order() {
        let input = [0.0f32; 9];
        let (_, winners) = max_pool3_stride2_indexed(&input, 1, 3, 3);
        // Windows: rows 0–1 × columns 0–1, 0–1 × 1–2, 1–2 × 0–1, 1–2 × 1–2.
        assert_eq!(winners, vec![0, 1, 3, 4]);
    }
    #[test]
    fn the_indexed_pool_matches_its_definition_on_every_small_size_with_ties() {
        // Values from a few levels, so that most windows hold equal maxima.
        let mut state = 7u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 29) as f32
        };
        for height in 1..=9 {
            for width in 1..=9 {
                let input: Vec<f32> = (0..2 * height * width).map(|_| next()).collect();
                let (values, winners) = max_pool3_stride2_indexed(&input, 2, height, width);
                let (oh, ow) = (pool_size(height), pool_size(width));
                for plane in 0..2 {
                    let base = plane * height * width;
                    for oy in 0..oh {
                        for ox in 0..ow {
                            // The first of the window's maxima in row-major order.
                            let mut best: Option<usize> = None;
                            for y in (2 * oy).saturating_sub(1)..(2 * oy + 2).min(height) {
                                for x in (2 * ox).saturating_sub(1)..(2 * ox + 2).min(width) {
                                    let at = y * width + x;
                                    if best.is_none_or(|b| input[base + at] > input[base + b]) {
                                        best = Some(at);
                                    }
                                }
                            }
                            let best = best.unwrap();
                            let out = plane * oh * ow + oy * ow + ox;
                            assert_eq!(
                                winners[out] as usize, best,
                                "{height}x{width} ({oy}, {ox})"
                            );
                            assert_eq!(values[out], input[base + best]);
                        }
                    }
                }
            }
        }
    }
}
