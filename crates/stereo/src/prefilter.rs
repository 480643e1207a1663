//! Smoothing both images before the census, where image noise would otherwise decide it.
//!
//! The census compares each pixel with its neighbours, so noise that differs between the two
//! views — a path tracer's few samples per pixel, a sensor in low light — flips bits of both
//! codes independently and the true match stops standing out. Blender renders at 48 samples
//! (`tcod render`'s stereo rig, 192×128, 8 frames) matched unsmoothed kept only 23 % of the
//! pixels valid (bad-2 77 %, OpenCV's SGBM 67 %); smoothed by a Gaussian of σ = 2.5 px, 71 %
//! (bad-2 32 %). On clean pairs the same smoothing costs detail: the synthetic rig's bad-2 went
//! from 4.5 % to 6–7 %.
//! Smoothed pairs also get a stricter uniqueness margin
//! ([`crate::Config::smoothed_uniqueness`]), for the near-ties the blur leaves at depth edges, a
//! stiffer P1 ([`crate::Config::smoothed_p1`]) and the erosion of the strip a nearer surface's
//! disparity is carried onto ([`crate::Config::smoothed_edge_erosion`]); with those the σ is now
//! 2 px, which fattens depth edges less ([`NOISY_PAIR_SIGMA`] has the figures).
//!
//! So [`Prefilter::Auto`] measures the pair first: the median, over the pixels that see the
//! whole disparity range, of the smallest census distance between a left pixel and the right
//! pixels it could match. Where the content is matchable that distance is small (2–4 % of the
//! bits on clean pairs, textured or not); where noise decides the bits it is large (17–19 % on
//! the renders). Above [`NOISY_MATCH_DISTANCE`] the pair is smoothed by [`NOISY_PAIR_SIGMA`].

use rayon::prelude::*;
use tcod_geometry::Image;

use crate::census::GrayImage;

/// Smoothing of both images before the census.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prefilter {
    /// Measured per pair (the module doc): a Gaussian of [`NOISY_PAIR_SIGMA`] where noise
    /// decides the census, none elsewhere.
    Auto,
    /// None.
    Off,
    /// A Gaussian of this σ in pixels, always.
    Gaussian(f32),
}

/// The median best-match census distance, as a fraction of the code's bits, above which a pair
/// counts as noisy: between the 2–4 % of clean pairs and the 17–19 % of noisy renders.
pub const NOISY_MATCH_DISTANCE: f32 = 0.10;

/// The σ, px, a noisy pair is smoothed by. 2.5 kept more pixels valid, but with the stiffer P1
/// and the edge erosion of smoothed pairs ([`crate::Config::smoothed_p1`],
/// [`crate::Config::smoothed_edge_erosion`]) 2 px fattens depth edges less: on the 128×96
/// Blender renders (16 samples) mean error 0.524 px against 0.547 at 2.5 (OpenCV's SGBM 0.546),
/// bad-2 54.9 % against 51.8 %; on the 192×128 ones (48 samples) 0.444 px against 0.463, bad-2
/// 52.7 % against 49.7 % (OpenCV 0.632 px, 58.4 %). 1.75 px lost more pixels for no better error.
pub const NOISY_PAIR_SIGMA: f32 = 2.0;

/// The largest σ a [`Prefilter::Gaussian`] may have.
pub const MAX_SIGMA: f32 = 8.0;

/// The measurement samples every 16th row and every 2nd column: the statistic is a median, so
/// a few thousand pixels give it to within a bit, and sampling every 4th row of a 640×480 pair
/// with 128 disparities cost 13–15 ms, a fifth of the matcher's time (`tcod bench stereo`).
const SAMPLED_ROW_STEP: usize = 16;
const SAMPLED_COLUMN_STEP: usize = 2;

/// The median over sampled pixels of `min_d popcount(left[x] ^ right[x − d])`, as a fraction of
/// `bits`, over the pixels with the whole range `0 ≤ d < disparities` in the image (all pixels,
/// each with the disparities it has, when the image is narrower than the range).
pub fn median_match_distance(
    left_census: &[u64],
    right_census: &[u64],
    width: usize,
    disparities: usize,
    bits: u16,
) -> f32 {
    let first = if width > disparities {
        disparities - 1
    } else {
        0
    };
    let mut distances: Vec<u32> = left_census
        .par_chunks(width)
        .zip(right_census.par_chunks(width))
        .step_by(SAMPLED_ROW_STEP)
        .flat_map_iter(|(left, right)| {
            (first..width).step_by(SAMPLED_COLUMN_STEP).map(move |x| {
                let reachable = disparities.min(x + 1);
                (0..reachable)
                    .map(|d| (left[x] ^ right[x - d]).count_ones())
                    .min()
                    .unwrap_or(0)
            })
        })
        .collect();
    if distances.is_empty() {
        return 0.0;
    }
    let middle = distances.len() / 2;
    let (_, median, _) = distances.select_nth_unstable(middle);
    *median as f32 / bits.max(1) as f32
}

/// The σ `prefilter` asks for this pair, given its median best-match distance (measured only
/// for [`Prefilter::Auto`], so `distance` is called only then).
pub fn sigma_for(prefilter: Prefilter, distance: impl FnOnce() -> f32) -> Option<f32> {
    match prefilter {
        Prefilter::Off => None,
        Prefilter::Gaussian(sigma) => Some(sigma),
        Prefilter::Auto => (distance() > NOISY_MATCH_DISTANCE).then_some(NOISY_PAIR_SIGMA),
    }
}

/// `image` smoothed by a Gaussian of `sigma` px (separable, radius ⌈3σ⌉, edges clamped),
/// rounded back to gray levels.
pub fn gaussian_blur(image: &GrayImage, sigma: f32) -> GrayImage {
    let (width, height) = image.size();
    let radius = (3.0 * sigma).ceil().max(1.0) as usize;
    let weights: Vec<f32> = {
        let raw: Vec<f32> = (0..=2 * radius)
            .map(|i| {
                let offset = i as f32 - radius as f32;
                (-offset * offset / (2.0 * sigma * sigma)).exp()
            })
            .collect();
        let total: f32 = raw.iter().sum();
        raw.iter().map(|w| w / total).collect()
    };
    let pixels = image.data();
    let mut across = vec![0f32; width * height];
    across
        .par_chunks_mut(width)
        .zip(pixels.par_chunks(width))
        .for_each_init(Vec::new, |padded, (out, row)| {
            blur_row(row, &weights, padded, out)
        });
    let mut out = vec![0u8; width * height];
    out.par_chunks_mut(width)
        .enumerate()
        .for_each_init(Vec::new, |sums, (y, row)| {
            blur_column_into(&across, [width, height], y, &weights, sums, row)
        });
    Image::from_vec(width, height, 1, out).expect("one value per pixel")
}

/// One row of the horizontal pass: `out[x] = Σᵢ wᵢ·row[clamp(x + i − r)]`, the edge pixel
/// repeated. Tap by tap over the whole row, so the loop vectorises; each sum still adds its
/// products in tap order. Plain functions, not closures inside the parallel iterators: the
/// closure form measured 12–15 ms of a noisy 640×480 pair's 48–51 ms.
fn blur_row(row: &[u8], weights: &[f32], padded: &mut Vec<f32>, out: &mut [f32]) {
    let radius = weights.len() / 2;
    let (first, last) = (row[0] as f32, row[row.len() - 1] as f32);
    padded.clear();
    padded.extend(std::iter::repeat_n(first, radius));
    padded.extend(row.iter().map(|&value| value as f32));
    padded.extend(std::iter::repeat_n(last, radius));
    out.fill(0.0);
    for (tap, &weight) in weights.iter().enumerate() {
        for (sum, &value) in out.iter_mut().zip(&padded[tap..]) {
            *sum += weight * value;
        }
    }
}

/// Row `y` of the vertical pass over `across` (`[height][width]`), rounded to bytes: the same
/// tap-by-tap order as [`blur_row`], the edge row repeated.
fn blur_column_into(
    across: &[f32],
    [width, height]: [usize; 2],
    y: usize,
    weights: &[f32],
    sums: &mut Vec<f32>,
    out: &mut [u8],
) {
    let radius = weights.len() / 2;
    sums.clear();
    sums.resize(width, 0.0);
    for (tap, &weight) in weights.iter().enumerate() {
        let source = (y + tap).saturating_sub(radius).min(height - 1);
        for (sum, &value) in sums
            .iter_mut()
            .zip(&across[source * width..(source + 1) * width])
        {
            *sum += weight * value;
        }
    }
    for (value, &sum) in out.iter_mut().zip(sums.iter()) {
        *value = sum.round().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::census::census_transform;
    use crate::config::Census;
    use crate::isa::Isa;

    /// A textured image and its copy shifted right by `shift` px, each with its own noise of
    /// ±`noise` gray levels.
    fn pair(width: usize, height: usize, shift: usize, noise: i32) -> (GrayImage, GrayImage) {
        let texture = |x: usize, y: usize| {
            let value = 128.0 + 60.0 * ((x as f32 * 0.37).sin() * (y as f32 * 0.23).cos());
            value as i32
        };
        let mut state = 12345u64;
        let mut jitter = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) % (2 * noise as u64 + 1)) as i32 - noise
        };
        let mut left = vec![0u8; width * height];
        let mut right = vec![0u8; width * height];
        for y in 0..height {
            for x in 0..width {
                left[y * width + x] = (texture(x, y) + jitter()).clamp(0, 255) as u8;
                right[y * width + x] = (texture(x + shift, y) + jitter()).clamp(0, 255) as u8;
            }
        }
        (
            Image::from_vec(width, height, 1, left).unwrap(),
            Image::from_vec(width, height, 1, right).unwrap(),
        )
    }

    fn distance(left: &GrayImage, right: &GrayImage) -> f32 {
        let census = Census::Seven;
        let l = census_transform(Isa::Portable, left, census);
        let r = census_transform(Isa::Portable, right, census);
        median_match_distance(&l, &r, left.width(), 16, census.max_cost())
    }

    #[test]
    fn noise_that_differs_between_the_views_raises_the_match_distance_past_the_threshold() {
        let (left, right) = pair(96, 64, 5, 0);
        let clean = distance(&left, &right);
        let (left, right) = pair(96, 64, 5, 40);
        let noisy = distance(&left, &right);
        assert!(clean < NOISY_MATCH_DISTANCE / 2.0, "clean {clean}");
        assert!(noisy > NOISY_MATCH_DISTANCE, "noisy {noisy}");
        // Smoothing brings the noisy pair back under it.
        let smoothed = distance(
            &gaussian_blur(&left, NOISY_PAIR_SIGMA),
            &gaussian_blur(&right, NOISY_PAIR_SIGMA),
        );
        assert!(smoothed < NOISY_MATCH_DISTANCE, "smoothed {smoothed}");
        assert_eq!(sigma_for(Prefilter::Auto, || noisy), Some(NOISY_PAIR_SIGMA));
        assert_eq!(sigma_for(Prefilter::Auto, || clean), None);
        assert_eq!(sigma_for(Prefilter::Off, || unreachable!()), None);
        assert_eq!(
            sigma_for(Prefilter::Gaussian(1.5), || unreachable!()),
            Some(1.5)
        );
    }

    #[test]
    fn the_blur_keeps_flat_images_and_the_mean_and_spreads_an_impulse_symmetrically() {
        let flat = Image::from_vec(9, 7, 1, vec![77u8; 63]).unwrap();
        assert_eq!(gaussian_blur(&flat, 1.0).data(), flat.data());
        let mut impulse = vec![0u8; 21 * 21];
        impulse[10 * 21 + 10] = 255;
        let spread = gaussian_blur(&Image::from_vec(21, 21, 1, impulse).unwrap(), 1.0);
        let at = |x: usize, y: usize| spread.data()[y * 21 + x];
        assert!(at(10, 10) > at(11, 10) && at(11, 10) > at(12, 10) && at(12, 10) > 0);
        assert_eq!(at(9, 10), at(11, 10));
        assert_eq!(at(10, 9), at(10, 11));
        assert_eq!(at(10, 10), 41, "255 / (2π σ²) rounded");
    }

    #[test]
    fn the_blur_is_bit_for_bit_its_definition_on_odd_sizes() {
        // The definition, pixel by pixel: the edge repeated, each sum in tap order.
        fn direct(image: &GrayImage, sigma: f32) -> Vec<u8> {
            let (width, height) = image.size();
            let radius = (3.0 * sigma).ceil().max(1.0) as isize;
            let raw: Vec<f32> = (-radius..=radius)
                .map(|o| (-(o * o) as f32 / (2.0 * sigma * sigma)).exp())
                .collect();
            let total: f32 = raw.iter().sum();
            let weights: Vec<f32> = raw.iter().map(|w| w / total).collect();
            let at = |i: isize, len: usize| i.clamp(0, len as isize - 1) as usize;
            let pixel = |x: usize, y: usize| image.data()[y * width + x] as f32;
            let across: Vec<f32> = (0..width * height)
                .map(|i| {
                    let (x, y) = ((i % width) as isize, i / width);
                    let mut sum = 0.0f32;
                    for (t, w) in weights.iter().enumerate() {
                        sum += w * pixel(at(x + t as isize - radius, width), y);
                    }
                    sum
                })
                .collect();
            (0..width * height)
                .map(|i| {
                    let (x, y) = (i % width, (i / width) as isize);
                    let mut sum = 0.0f32;
                    for (t, w) in weights.iter().enumerate() {
                        sum += w * across[at(y + t as isize - radius, height) * width + x];
                    }
                    sum.round().clamp(0.0, 255.0) as u8
                })
                .collect()
        }
        let (left, _) = pair(37, 23, 3, 30);
        for sigma in [0.5, 2.0, 2.5] {
            assert_eq!(
                gaussian_blur(&left, sigma).data(),
                direct(&left, sigma),
                "σ {sigma}"
            );
        }
        // Narrower than the kernel: every tap beyond the image is the edge pixel.
        let (tiny, _) = pair(3, 2, 0, 10);
        assert_eq!(gaussian_blur(&tiny, 2.0).data(), direct(&tiny, 2.0));
    }
}
