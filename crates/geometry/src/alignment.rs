//! Least-squares alignment of one image of values to another: `scale·x + shift ≈ y`.
//!
//! The fusion aligns monocular input depth to the static prior in **inverse depth** (docs/method.md §1,
//! refinements); these functions work on any values, so callers pass inverse depths.
//! - [`fit_scale_shift`] / [`fit_scale`]: one global fit over masked samples.
//! - [`fit_tiled_scale_shift`]: the release's tiled version: square tiles of side `W/4`, each
//!   fitted over itself grown by `W/48` on every side, and the per-tile factors blended
//!   bilinearly between tile centres across the image (constant beyond the outermost centres).

use crate::image::Image;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// `y ≈ scale·x + shift`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleShift {
    pub scale: f64,
    pub shift: f64,
}

impl ScaleShift {
    pub const IDENTITY: Self = Self {
        scale: 1.0,
        shift: 0.0,
    };

    #[inline]
    pub fn apply(&self, x: f64) -> f64 {
        self.scale * x + self.shift
    }
}

/// Running sums of a least-squares fit, centred on the first sample for accuracy.
#[derive(Clone, Copy, Default)]
struct Moments {
    count: usize,
    origin: (f64, f64),
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
}

impl Moments {
    #[inline]
    fn add(&mut self, x: f64, y: f64) {
        if self.count == 0 {
            self.origin = (x, y);
        }
        let (dx, dy) = (x - self.origin.0, y - self.origin.1);
        self.count += 1;
        self.sx += dx;
        self.sy += dy;
        self.sxx += dx * dx;
        self.sxy += dx * dy;
    }

    fn scale_shift(&self) -> Option<ScaleShift> {
        if self.count < 2 {
            return None;
        }
        let n = self.count as f64;
        let variance = self.sxx - self.sx * self.sx / n;
        // Degenerate when x (nearly) does not vary: the shift is then not separable.
        let spread = variance.partial_cmp(&(1e-12 * self.sxx.max(f64::MIN_POSITIVE)));
        if spread != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let scale = (self.sxy - self.sx * self.sy / n) / variance;
        let (mean_x, mean_y) = (self.sx / n + self.origin.0, self.sy / n + self.origin.1);
        let fit = ScaleShift {
            scale,
            shift: mean_y - scale * mean_x,
        };
        (fit.scale.is_finite() && fit.shift.is_finite()).then_some(fit)
    }
}

/// The samples `i` where `mask[i]` holds and both values are finite.
fn masked_pairs<'a>(
    x: &'a [f32],
    y: &'a [f32],
    mask: &'a [bool],
) -> impl Iterator<Item = (f64, f64)> + 'a {
    assert!(
        x.len() == y.len() && x.len() == mask.len(),
        "alignment inputs differ in length"
    );
    x.iter()
        .zip(y)
        .zip(mask)
        .filter(|&((a, b), &m)| m && a.is_finite() && b.is_finite())
        .map(|((&a, &b), _)| (a as f64, b as f64))
}

/// Least-squares `scale·x + shift ≈ y` over the masked samples; `None` with fewer than two
/// samples or when `x` is constant over them.
pub fn fit_scale_shift(x: &[f32], y: &[f32], mask: &[bool]) -> Option<ScaleShift> {
    let mut moments = Moments::default();
    for (a, b) in masked_pairs(x, y, mask) {
        moments.add(a, b);
    }
    moments.scale_shift()
}

/// Least-squares `scale·x ≈ y` over the masked samples; `None` when every masked `x` is 0.
pub fn fit_scale(x: &[f32], y: &[f32], mask: &[bool]) -> Option<f64> {
    let (xy, xx) =
        masked_pairs(x, y, mask).fold((0.0, 0.0), |(xy, xx), (a, b)| (xy + a * b, xx + a * a));
    (xx > 0.0)
        .then_some(xy / xx)
        .filter(|s: &f64| s.is_finite())
}

/// Tiling of [`fit_tiled_scale_shift`]; the defaults are the release's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TiledAlignmentConfig {
    /// Tile side = `width / tiles_across` pixels (the release: 4).
    pub tiles_across: usize,
    /// Each tile is fitted over itself grown by `width / overlap_divisor` pixels on every side
    /// (the release: 48).
    pub overlap_divisor: usize,
    /// A tile with fewer masked samples than this (or a degenerate fit) takes the global fit.
    pub min_samples: usize,
}

impl Default for TiledAlignmentConfig {
    fn default() -> Self {
        Self {
            tiles_across: 4,
            overlap_divisor: 48,
            min_samples: 32,
        }
    }
}

/// Per-pixel scale and shift, from [`fit_tiled_scale_shift`].
#[derive(Clone, Debug, PartialEq)]
pub struct ScaleShiftField {
    pub scale: Image<f32>,
    pub shift: Image<f32>,
    /// The per-tile fits, row-major over the tile grid, and the grid size (across, down).
    pub tiles: Vec<ScaleShift>,
    pub grid: (usize, usize),
}

impl ScaleShiftField {
    /// `scale·x + shift` per pixel (one-channel `x` of the field's size).
    pub fn apply(&self, x: &Image<f32>) -> Image<f32> {
        assert_eq!(
            x.size(),
            self.scale.size(),
            "field and image differ in size"
        );
        assert_eq!(x.channels(), 1, "alignment applies to one-channel images");
        let data = x
            .data()
            .par_iter()
            .zip(self.scale.data().par_iter().zip(self.shift.data()))
            .map(|(&v, (&a, &b))| a * v + b)
            .collect();
        Image::from_vec(x.width(), x.height(), 1, data).expect("same size as the input")
    }
}

/// Tile `i` of a `length`-pixel axis with tile side `side`: its pixel range.
fn tile_range(i: usize, side: usize, length: usize) -> (usize, usize) {
    (i * side, ((i + 1) * side).min(length))
}

/// For each pixel of an axis: the two tiles to blend and the weight of the second, with tile
/// centres at the middle of each tile's range.
fn blend_taps(length: usize, side: usize, tiles: usize) -> Vec<(usize, usize, f32)> {
    let centres: Vec<f64> = (0..tiles)
        .map(|i| {
            let (lo, hi) = tile_range(i, side, length);
            (lo + hi - 1) as f64 / 2.0
        })
        .collect();
    (0..length)
        .map(|p| {
            let p = p as f64;
            if p <= centres[0] {
                return (0, 0, 0.0);
            }
            if p >= centres[tiles - 1] {
                return (tiles - 1, tiles - 1, 0.0);
            }
            let i = centres
                .iter()
                .rposition(|&c| c <= p)
                .unwrap_or(0)
                .min(tiles - 2);
            let t = (p - centres[i]) / (centres[i + 1] - centres[i]);
            (i, i + 1, t as f32)
        })
        .collect()
}

/// Tiled least-squares `scale·x + shift ≈ y` (one-channel images of one size, `mask` per
/// pixel), blended bilinearly between tile centres. `None` when even the global fit is
/// degenerate (then there is nothing to align with).
pub fn fit_tiled_scale_shift(
    x: &Image<f32>,
    y: &Image<f32>,
    mask: &[bool],
    config: &TiledAlignmentConfig,
) -> Option<ScaleShiftField> {
    assert_eq!(x.size(), y.size(), "alignment inputs differ in size");
    assert!(
        x.channels() == 1 && y.channels() == 1,
        "alignment works on one-channel images"
    );
    assert_eq!(mask.len(), x.pixel_count(), "one mask entry per pixel");
    let global = fit_scale_shift(x.data(), y.data(), mask)?;
    let (width, height) = x.size();
    let side = (width / config.tiles_across.max(1)).max(1);
    let overlap = width / config.overlap_divisor.max(1);
    let (across, down) = (width.div_ceil(side), height.div_ceil(side));
    let tiles: Vec<ScaleShift> = (0..across * down)
        .into_par_iter()
        .map(|t| {
            let (tx, ty) = (t % across, t / across);
            let (x0, x1) = tile_range(tx, side, width);
            let (y0, y1) = tile_range(ty, side, height);
            let (x0, x1) = (x0.saturating_sub(overlap), (x1 + overlap).min(width));
            let (y0, y1) = (y0.saturating_sub(overlap), (y1 + overlap).min(height));
            let mut moments = Moments::default();
            for py in y0..y1 {
                for px in x0..x1 {
                    let i = py * width + px;
                    let (a, b) = (x.data()[i], y.data()[i]);
                    if mask[i] && a.is_finite() && b.is_finite() {
                        moments.add(a as f64, b as f64);
                    }
                }
            }
            let fit = (moments.count >= config.min_samples)
                .then(|| moments.scale_shift())
                .flatten();
            fit.unwrap_or(global)
        })
        .collect();
    let columns = blend_taps(width, side, across);
    let rows = blend_taps(height, side, down);
    let mut scale = Image::new(width, height, 1);
    let mut shift = Image::new(width, height, 1);
    scale
        .data_mut()
        .par_chunks_mut(width.max(1))
        .zip(shift.data_mut().par_chunks_mut(width.max(1)))
        .enumerate()
        .for_each(|(py, (scale_row, shift_row))| {
            let (r0, r1, v) = rows[py];
            for (px, &(c0, c1, u)) in columns.iter().enumerate() {
                let corner = |r: usize, c: usize| tiles[r * across + c];
                let weights = [(1.0 - u) * (1.0 - v), u * (1.0 - v), (1.0 - u) * v, u * v];
                let fits = [
                    corner(r0, c0),
                    corner(r0, c1),
                    corner(r1, c0),
                    corner(r1, c1),
                ];
                let (mut a, mut b) = (0.0f64, 0.0f64);
                for (w, fit) in weights.iter().zip(&fits) {
                    a += *w as f64 * fit.scale;
                    b += *w as f64 * fit.shift;
                }
                scale_row[px] = a as f32;
                shift_row[px] = b as f32;
            }
        });
    Some(ScaleShiftField {
        scale,
        shift,
        tiles,
        grid: (across, down),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn global_fits_recover_exact_affine_maps() {
        let x: Vec<f32> = (0..50).map(|i| 0.1 + 0.02 * i as f32).collect();
        let y: Vec<f32> = x.iter().map(|&v| 2.5 * v - 0.3).collect();
        let mut mask = vec![true; 50];
        mask[3] = false;
        let mut corrupted = y.clone();
        corrupted[3] = 100.0; // masked out, so it must not matter
        let fit = fit_scale_shift(&x, &corrupted, &mask).unwrap();
        assert!((fit.scale - 2.5).abs() < 1e-5 && (fit.shift + 0.3).abs() < 1e-5);
        let only_scale: Vec<f32> = x.iter().map(|&v| 0.7 * v).collect();
        assert!((fit_scale(&x, &only_scale, &mask).unwrap() - 0.7).abs() < 1e-6);
        assert!(fit_scale_shift(&[1.0; 5], &[2.0; 5], &[true; 5]).is_none());
        assert!(fit_scale_shift(&x, &y, &[false; 50]).is_none());
        assert!(fit_scale(&[0.0; 3], &[1.0; 3], &[true; 3]).is_none());
    }

    /// Inverse depth in [0.5, 1] (1 to 2 m) of a cluttered scene: a hash per pixel, so that within a tile
    /// the values do not correlate with position (a smooth scene would let the distortion's
    /// variation inside a tile leak into the per-tile fit).
    fn scene(width: usize, height: usize) -> Image<f32> {
        Image::from_fn(width, height, 1, |x, y, _| {
            let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
            h ^= h >> 29;
            h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h ^= h >> 32;
            0.5 + 0.5 * (h % 10_000) as f32 / 10_000.0
        })
    }

    #[test]
    fn tiled_fit_recovers_a_spatially_varying_affine_distortion() {
        let (width, height) = (128, 96);
        let truth = scene(width, height);
        // The input is the truth under a scale and shift that differ across the image. The
        // tiled model represents a field by per-tile factors at tile centres, blended linearly
        // between them and constant beyond the outer ones (tiles of 32 px: centres at 15.5,
        // 47.5, ... px), so the distortion here is one such field: ramps between the outer
        // tile centres, flat outside.
        let ramp =
            |p: usize, last_centre: f32| ((p as f32 - 15.5) / (last_centre - 15.5)).clamp(0.0, 1.0);
        let scale_at =
            |x: usize, y: usize| 1.0 + 0.08 * (ramp(x, 111.5) - 0.5) - 0.04 * (ramp(y, 79.5) - 0.5);
        let shift_at =
            |x: usize, y: usize| 0.015 * (ramp(y, 79.5) - 0.5) - 0.008 * (ramp(x, 111.5) - 0.5);
        let input = Image::from_fn(width, height, 1, |x, y, _| {
            (truth.get(x, y, 0) - shift_at(x, y)) / scale_at(x, y)
        });
        let mut mask = vec![true; width * height];
        for (i, m) in mask.iter_mut().enumerate() {
            *m = i % 7 != 0; // some pixels without a prior
        }
        let field =
            fit_tiled_scale_shift(&input, &truth, &mask, &TiledAlignmentConfig::default()).unwrap();
        assert_eq!(field.grid, (4, 3));
        let aligned = field.apply(&input);
        let worst = aligned
            .data()
            .iter()
            .zip(truth.data())
            .map(|(a, t)| ((a - t) / t).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 0.01,
            "tiled alignment off by {:.2} %",
            100.0 * worst
        );
        // A single global fit cannot do this, or the test would prove nothing.
        let global = fit_scale_shift(input.data(), truth.data(), &mask).unwrap();
        let global_worst = input
            .data()
            .iter()
            .zip(truth.data())
            .map(|(&a, t)| ((global.apply(a as f64) as f32 - t) / t).abs())
            .fold(0.0f32, f32::max);
        assert!(
            global_worst > 0.03,
            "global fit already within {global_worst}"
        );
    }

    #[test]
    fn tiles_without_data_fall_back_to_the_global_fit() {
        let truth = scene(64, 64);
        let input = truth.map(|&v| (v - 0.1) / 2.0);
        // Only the left half has a prior.
        let mask: Vec<bool> = (0..64 * 64).map(|i| i % 64 < 32).collect();
        let field =
            fit_tiled_scale_shift(&input, &truth, &mask, &TiledAlignmentConfig::default()).unwrap();
        for fit in &field.tiles {
            assert!((fit.scale - 2.0).abs() < 1e-3 && (fit.shift - 0.1).abs() < 1e-3);
        }
        let aligned = field.apply(&input);
        for (a, t) in aligned.data().iter().zip(truth.data()) {
            assert!((a - t).abs() < 1e-4);
        }
        assert!(fit_tiled_scale_shift(
            &input,
            &truth,
            &vec![false; 64 * 64],
            &TiledAlignmentConfig::default()
        )
        .is_none());
    }

    #[test]
    fn blending_is_constant_beyond_the_outer_centres_and_linear_between() {
        let taps = blend_taps(16, 4, 4);
        // Centres at 1.5, 5.5, 9.5, 13.5.
        assert_eq!(taps[0], (0, 0, 0.0));
        assert_eq!(taps[15], (3, 3, 0.0));
        assert_eq!(taps[2], (0, 1, 0.125));
        assert_eq!(taps[9], (1, 2, 0.875));
    }
}
