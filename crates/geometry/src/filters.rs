//! Small image filters: the 3×3 median of depth, the box filter, bilinear resampling with
//! PyTorch's `align_corners=False` rule, and the release's outlier filter of the prior.
//!
//! Edges: every 3×3 or box window is clipped to the image (out-of-image cells are simply not
//! part of it), so edge pixels use the 4 or 6 cells that exist.

use crate::image::{is_valid_depth, DepthMap, Image};
use rayon::prelude::*;

/// The release's threshold of the prior outlier filter (depth units, metres).
pub const PRIOR_OUTLIER_THRESHOLD: f32 = 5e-2;

/// The release's factor of the box filter of the prior confidence (bilinear ×1/8 then ×8).
pub const CONFIDENCE_BOX_FACTOR: usize = 8;

/// Median of `values` (not empty); of an even count the lower of the two middle values, as
/// `torch.median` does.
fn lower_median(values: &mut [f32]) -> f32 {
    debug_assert!(!values.is_empty());
    // Insertion sort: at most nine values.
    for i in 1..values.len() {
        let mut j = i;
        while j > 0 && values[j - 1] > values[j] {
            values.swap(j - 1, j);
            j -= 1;
        }
    }
    values[(values.len() - 1) / 2]
}

/// The in-image 3×3 window of `(x, y)` as `(x, y)` pairs, written into `out`; returns the count.
#[inline]
fn window(width: usize, height: usize, x: usize, y: usize, out: &mut [(usize, usize); 9]) -> usize {
    let mut n = 0;
    for wy in y.saturating_sub(1)..(y + 2).min(height) {
        for wx in x.saturating_sub(1)..(x + 2).min(width) {
            out[n] = (wx, wy);
            n += 1;
        }
    }
    n
}

/// 3×3 median of the **valid** depths around each pixel (invalid cells are left out of the
/// window, as are cells outside the image). Invalid pixels stay invalid (0): the filter cleans
/// depth, it does not fill holes.
pub fn median3x3(depth: &DepthMap) -> DepthMap {
    assert_eq!(depth.channels(), 1, "a depth map has one channel");
    let (width, height) = depth.size();
    let mut out = Image::new(width, height, 1);
    out.data_mut()
        .par_chunks_mut(width.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            let mut cells = [(0, 0); 9];
            let mut values = [0.0f32; 9];
            for (x, value) in row.iter_mut().enumerate() {
                if !is_valid_depth(depth.get(x, y, 0)) {
                    continue;
                }
                let n = window(width, height, x, y, &mut cells);
                let mut m = 0;
                for &(wx, wy) in &cells[..n] {
                    let d = depth.get(wx, wy, 0);
                    if is_valid_depth(d) {
                        values[m] = d;
                        m += 1;
                    }
                }
                *value = lower_median(&mut values[..m]);
            }
        });
    out
}

/// Mean over the `(2·radius+1)²` window around each pixel, every channel, the window clipped
/// to the image (so the divisor at the edges is the number of in-image cells).
pub fn box_filter(image: &Image<f32>, radius: usize) -> Image<f32> {
    let (width, height, channels) = (image.width(), image.height(), image.channels());
    // Separable: rows, then columns, with prefix sums in f64.
    let mut horizontal = Image::new(width, height, channels);
    horizontal
        .data_mut()
        .par_chunks_mut((width * channels).max(1))
        .enumerate()
        .for_each(|(y, row)| {
            let source = image.row(y);
            let mut prefix = vec![0.0f64; width + 1];
            for c in 0..channels {
                for x in 0..width {
                    prefix[x + 1] = prefix[x] + source[x * channels + c] as f64;
                }
                for x in 0..width {
                    let (lo, hi) = (x.saturating_sub(radius), (x + radius + 1).min(width));
                    row[x * channels + c] = ((prefix[hi] - prefix[lo]) / (hi - lo) as f64) as f32;
                }
            }
        });
    let mut out = Image::new(width, height, channels);
    out.data_mut()
        .par_chunks_mut((width * channels).max(1))
        .enumerate()
        .for_each(|(y, row)| {
            let (lo, hi) = (y.saturating_sub(radius), (y + radius + 1).min(height));
            for (i, value) in row.iter_mut().enumerate() {
                let sum: f64 = (lo..hi).map(|wy| horizontal.row(wy)[i] as f64).sum();
                *value = (sum / (hi - lo) as f64) as f32;
            }
        });
    out
}

/// Source index and weights of one output coordinate under `align_corners=False`:
/// `src = scale·(dst + 0.5) − 0.5`, clamped at 0, neighbours `⌊src⌋` and the next one (or the
/// same one at the last input sample). This is PyTorch's CPU rule, computed in f32 like it.
#[inline]
fn linear_tap(dst: usize, scale: f32, input: usize) -> (usize, usize, f32, f32) {
    let src = (scale * (dst as f32 + 0.5) - 0.5).max(0.0);
    let i0 = (src as usize).min(input - 1);
    let i1 = if i0 + 1 < input { i0 + 1 } else { i0 };
    let l1 = (src - i0 as f32).min(1.0);
    (i0, i1, 1.0 - l1, l1)
}

/// Bilinear resampling to `width × height` with `align_corners=False` semantics, the same as
/// PyTorch's `interpolate(size=(height, width), mode="bilinear", align_corners=False)` (no
/// antialiasing: downsampling samples, it does not average).
pub fn resize_bilinear(image: &Image<f32>, width: usize, height: usize) -> Image<f32> {
    let scale_x = image.width() as f32 / width as f32;
    let scale_y = image.height() as f32 / height as f32;
    resize_bilinear_with_scales(image, width, height, scale_x, scale_y)
}

/// Bilinear resampling with explicit coordinate scales (input pixels per output pixel), the
/// mapping PyTorch uses when it is given `scale_factor = 1/scale` instead of a size.
pub fn resize_bilinear_with_scales(
    image: &Image<f32>,
    width: usize,
    height: usize,
    scale_x: f32,
    scale_y: f32,
) -> Image<f32> {
    let (in_width, in_height, channels) = (image.width(), image.height(), image.channels());
    assert!(
        in_width > 0 && in_height > 0,
        "cannot resample an empty image"
    );
    let columns: Vec<_> = (0..width)
        .map(|x| linear_tap(x, scale_x, in_width))
        .collect();
    let mut out = Image::new(width, height, channels);
    out.data_mut()
        .par_chunks_mut((width * channels).max(1))
        .enumerate()
        .for_each(|(y, row)| {
            let (y0, y1, h0, h1) = linear_tap(y, scale_y, in_height);
            let (r0, r1) = (image.row(y0), image.row(y1));
            for (x, &(x0, x1, w0, w1)) in columns.iter().enumerate() {
                for c in 0..channels {
                    let top = w0 * r0[x0 * channels + c] + w1 * r0[x1 * channels + c];
                    let bottom = w0 * r1[x0 * channels + c] + w1 * r1[x1 * channels + c];
                    row[x * channels + c] = h0 * top + h1 * bottom;
                }
            }
        });
    out
}

/// The release's box filter of the prior confidence: bilinear ×1/factor, then ×factor back to
/// the input size, both with PyTorch's `scale_factor` coordinate mapping. For sizes divisible
/// by `factor` (the release's, padded to multiples of 16) this is exactly its result.
pub fn box_filter_by_resampling(image: &Image<f32>, factor: usize) -> Image<f32> {
    assert!(factor >= 1, "resampling factor must be at least 1");
    let (width, height) = image.size();
    let f = factor as f32;
    let small = resize_bilinear_with_scales(
        image,
        (width / factor).max(1),
        (height / factor).max(1),
        f,
        f,
    );
    resize_bilinear_with_scales(&small, width, height, 1.0 / f, 1.0 / f)
}

/// The release's outlier filter of the rendered prior: every valid prior pixel whose depth
/// differs from its 3×3 median ([`median3x3`]) by more than `threshold` takes the median depth
/// and the per-channel median colour of the same valid window cells. Returns the filtered
/// depth and colour and the number of pixels replaced.
pub fn filter_prior_outliers(
    depth: &DepthMap,
    colour: &Image<f32>,
    threshold: f32,
) -> (DepthMap, Image<f32>, usize) {
    assert_eq!(
        depth.size(),
        colour.size(),
        "prior depth and colour differ in size"
    );
    let (width, height) = depth.size();
    let channels = colour.channels();
    let median = median3x3(depth);
    let mut out_depth = depth.clone();
    let mut out_colour = colour.clone();
    let replaced = out_depth
        .data_mut()
        .par_chunks_mut(width.max(1))
        .zip(
            out_colour
                .data_mut()
                .par_chunks_mut((width * channels).max(1)),
        )
        .enumerate()
        .map(|(y, (depth_row, colour_row))| {
            let mut cells = [(0, 0); 9];
            let mut values = [0.0f32; 9];
            let mut replaced = 0;
            for x in 0..width {
                let (d, m) = (depth_row[x], median.get(x, y, 0));
                if !is_valid_depth(d) || (d - m).abs() <= threshold {
                    continue;
                }
                depth_row[x] = m;
                replaced += 1;
                let n = window(width, height, x, y, &mut cells);
                for c in 0..channels {
                    let mut k = 0;
                    for &(wx, wy) in &cells[..n] {
                        if is_valid_depth(depth.get(wx, wy, 0)) {
                            values[k] = colour.get(wx, wy, c);
                            k += 1;
                        }
                    }
                    colour_row[x * channels + c] = lower_median(&mut values[..k]);
                }
            }
            replaced
        })
        .sum();
    (out_depth, out_colour, replaced)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_valid_depths_with_clipped_edges() {
        #[rustfmt::skip]
        let depth = Image::from_vec(4, 3, 1, vec![
            1.0, 2.0, 3.0, 4.0,
            5.0, 0.0, 7.0, 9.0,
            6.0, 8.0, 2.5, f32::NAN,
        ]).unwrap();
        let median = median3x3(&depth);
        // (0,0): window {1, 2, 5} (the 0 is invalid) → 2.
        assert_eq!(median.get(0, 0, 0), 2.0);
        // (2,1): {2,3,4,7,9,8,2.5} → sorted 2,2.5,3,4,7,8,9 → 4.
        assert_eq!(median.get(2, 1, 0), 4.0);
        // (0,2): {5, 6, 8} → 6.  (3,0): {3,4,7,9} → lower median 4.
        assert_eq!(median.get(0, 2, 0), 6.0);
        assert_eq!(median.get(3, 0, 0), 4.0);
        // Invalid pixels stay invalid.
        assert_eq!(median.get(1, 1, 0), 0.0);
        assert_eq!(median.get(3, 2, 0), 0.0);
    }

    #[test]
    fn box_filter_averages_clipped_windows() {
        let image = Image::from_vec(
            3,
            2,
            2,
            vec![
                1.0, 10.0, 2.0, 20.0, 3.0, 30.0, 4.0, 40.0, 5.0, 50.0, 6.0, 60.0,
            ],
        )
        .unwrap();
        let out = box_filter(&image, 1);
        // (0,0): mean of 1,2,4,5 = 3; (1,0): mean of all six = 3.5.
        assert!((out.get(0, 0, 0) - 3.0).abs() < 1e-6);
        assert!((out.get(1, 0, 0) - 3.5).abs() < 1e-6);
        assert!((out.get(1, 1, 1) - 35.0).abs() < 1e-5);
        assert!((out.get(2, 1, 0) - 4.0).abs() < 1e-6);
        assert_eq!(box_filter(&image, 0), image);
    }

    #[test]
    fn bilinear_resampling_follows_align_corners_false() {
        // 4 → 2 samples at 0.5 and 2.5: means of (0,1) and (2,3).
        let row = Image::from_vec(4, 1, 1, vec![0.0, 10.0, 20.0, 40.0]).unwrap();
        assert_eq!(resize_bilinear(&row, 2, 1).data(), &[5.0, 30.0]);
        // 2 → 4: sources -0.25 (clamped to 0), 0.25, 0.75, 1.25 (clamped neighbour).
        let two = Image::from_vec(2, 1, 1, vec![0.0, 8.0]).unwrap();
        assert_eq!(resize_bilinear(&two, 4, 1).data(), &[0.0, 2.0, 6.0, 8.0]);
        // Both axes at once, 2×2 → 3×3: centre samples (0.5, 0.5) = mean of all four.
        let square = Image::from_vec(2, 2, 1, vec![1.0, 3.0, 5.0, 7.0]).unwrap();
        let up = resize_bilinear(&square, 3, 3);
        assert!((up.get(1, 1, 0) - 4.0).abs() < 1e-6);
        // (0, 0): source (−1/6 → 0, −1/6 → 0) = 1.
        assert_eq!(up.get(0, 0, 0), 1.0);
        // (2, 0): source x = 2/3·2.5 − 0.5 = 7/6 → last sample 3.
        assert!((up.get(2, 0, 0) - 3.0).abs() < 1e-6);
    }

    #[test]
    fn box_filter_by_resampling_matches_hand_values() {
        // 16×1 row: ×1/8 samples at 3.5 and 11.5, i.e. means of (3,4) and (11,12).
        let row = Image::from_fn(16, 1, 1, |x, _, _| (x * x) as f32);
        let out = box_filter_by_resampling(&row, 8);
        let (a, b) = ((9.0 + 16.0) / 2.0, (121.0 + 144.0) / 2.0);
        // ×8 back: x maps to (x + 0.5)/8 − 0.5; below 0 clamps to a, above 1 clamps to b.
        for x in 0..16 {
            let src = ((x as f32 + 0.5) / 8.0 - 0.5).clamp(0.0, 1.0);
            let expected = a + (b - a) * src;
            assert!((out.get(x, 0, 0) - expected).abs() < 1e-3, "x = {x}");
        }
        let constant = Image::filled(24, 16, 1, 0.25f32);
        assert!(box_filter_by_resampling(&constant, 8)
            .data()
            .iter()
            .all(|&v| (v - 0.25).abs() < 1e-7));
    }

    #[test]
    fn prior_outliers_take_the_median_depth_and_colour() {
        let mut depth = Image::filled(5, 5, 1, 2.0f32);
        depth.set(2, 2, 0, 3.0);
        depth.set(0, 4, 0, 2.04); // within the threshold: kept
        depth.set(4, 0, 0, 0.0); // invalid: untouched
        let colour = Image::from_fn(5, 5, 3, |x, y, c| (x + 10 * y + 100 * c) as f32);
        let (out_depth, out_colour, replaced) =
            filter_prior_outliers(&depth, &colour, PRIOR_OUTLIER_THRESHOLD);
        assert_eq!(replaced, 1);
        assert_eq!(out_depth.get(2, 2, 0), 2.0);
        assert_eq!(out_depth.get(0, 4, 0), 2.04);
        assert_eq!(out_depth.get(4, 0, 0), 0.0);
        // Median of x + 10y over the 3×3 around (2,2) is the centre value 22, per channel.
        assert_eq!(out_colour.pixel(2, 2), &[22.0, 122.0, 222.0]);
        assert_eq!(out_colour.pixel(1, 1), colour.pixel(1, 1));
        let (_, _, none) = filter_prior_outliers(&depth, &colour, 2.0);
        assert_eq!(none, 0);
    }
}
