//! The estimated-depth simulator: turns ground-truth depth into the depth `d_t` a real
//! per-frame estimator would give, with that estimator's typical defects.
//!
//! Two presets:
//! - [`StereoModel`] (`stereo`): an error growing with z² (σ = k·z², as for a fixed disparity
//!   error), mostly low-frequency and drawn independently per frame (so it flickers), the nearer
//!   surface bleeding a few pixels over the farther one at depth discontinuities (foreground
//!   fattening of window matching), and small holes (written as 0 = invalid).
//! - [`MonoModel`] (`mono`): the per-frame affine ambiguity of monocular networks in inverse
//!   depth (random scale and shift), smooth low-frequency distortions and loss of fine
//!   structure (a blur of inverse depth across edges).
//!
//! The output is a function of the ground truth and a seed only; generators pass a seed derived
//! from (sequence, camera, frame), so the same seed always gives the same depth.
//!
//! **Error band of `stereo`** (default parameters, default scenes): the median relative error
//! `|d − g| / g` over valid pixels lies in [`STEREO_MEDIAN_RELATIVE_ERROR_BAND`] = 0.8 %–3 %
//! (σ/z = k·z = 2 % at 5 m, a typical median depth of the rooms; the median of |N(0,1)| is
//! 0.67σ; measured 1.5–1.9 % on the test scenes); tested.

use super::rng::{value_noise, SynthRng};
use tcod_geometry::{is_valid_depth, DepthMap, Image};

/// Where the median relative error of the `stereo` preset lies on the default scenes.
pub const STEREO_MEDIAN_RELATIVE_ERROR_BAND: (f64, f64) = (0.008, 0.03);

/// Parameters of the stereo-like simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoModel {
    /// `k` in σ(z) = k·z², m⁻¹: the standard deviation of the depth error at depth z.
    /// 0.004 gives 0.4 cm at 1 m, 3.6 cm at 3 m, 10 cm at 5 m.
    pub noise_k: f64,
    /// Share of the error variance in the smooth per-frame field; the rest is per-pixel white
    /// noise.
    pub low_frequency_share: f64,
    /// Feature size of the smooth field, as a fraction of the image width.
    pub low_frequency_scale: f64,
    /// At most this many pixels of the nearer surface spread over the farther one at a
    /// discontinuity (the actual width varies smoothly along the edge, 0 to this).
    pub bleed_pixels: usize,
    /// A neighbour counts as "across a discontinuity" when it is nearer by this fraction.
    pub discontinuity: f64,
    /// Fraction of pixels turned into holes (0 = invalid).
    pub hole_fraction: f64,
    /// Typical hole diameter in pixels.
    pub hole_size: f64,
}

impl Default for StereoModel {
    fn default() -> Self {
        Self {
            noise_k: 0.004,
            low_frequency_share: 0.8,
            low_frequency_scale: 0.15,
            bleed_pixels: 3,
            discontinuity: 0.05,
            hole_fraction: 0.015,
            hole_size: 3.0,
        }
    }
}

/// Parameters of the monocular-like simulator. All distortions act on inverse depth.
#[derive(Clone, Debug, PartialEq)]
pub struct MonoModel {
    /// The per-frame scale of inverse depth is log-uniform in this range.
    pub scale_range: (f64, f64),
    /// The per-frame shift of inverse depth is uniform in ±this fraction of the frame's median
    /// inverse depth.
    pub shift: f64,
    /// Amplitude of the smooth multiplicative distortion: inverse depth × exp(a·field), the
    /// field with unit RMS.
    pub distortion: f64,
    /// Feature size of the distortion field, as a fraction of the image width.
    pub distortion_scale: f64,
    /// σ of the Gaussian blur of inverse depth, as a fraction of the image width.
    pub blur: f64,
}

impl Default for MonoModel {
    fn default() -> Self {
        Self {
            scale_range: (0.85, 1.18),
            shift: 0.08,
            distortion: 0.05,
            distortion_scale: 0.3,
            blur: 0.012,
        }
    }
}

/// One of the two simulated estimators.
#[derive(Clone, Debug, PartialEq)]
pub enum Estimator {
    /// The stereo-like simulator (`stereo`).
    Stereo(StereoModel),
    /// The monocular-like simulator (`mono`).
    Mono(MonoModel),
}

impl Estimator {
    /// The preset called `stereo` or `mono`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "stereo" => Some(Self::Stereo(StereoModel::default())),
            "mono" => Some(Self::Mono(MonoModel::default())),
            _ => None,
        }
    }

    /// The preset's name, `stereo` or `mono`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Stereo(_) => "stereo",
            Self::Mono(_) => "mono",
        }
    }

    /// The simulated estimate of `ground_truth` for `seed`. Invalid ground truth stays invalid.
    pub fn simulate(&self, ground_truth: &DepthMap, seed: u64) -> DepthMap {
        match self {
            Self::Stereo(model) => model.simulate(ground_truth, seed),
            Self::Mono(model) => model.simulate(ground_truth, seed),
        }
    }
}

/// A smooth random field of one frame, normalised to unit RMS over the image.
fn smooth_field(width: usize, height: usize, feature_pixels: f64, seed: u64) -> Vec<f64> {
    let mut rng = SynthRng::new(seed);
    let (ou, ov) = (rng.uniform(0.0, 1000.0), rng.uniform(0.0, 1000.0));
    let noise_seed = rng.next_u64();
    let feature = feature_pixels.max(1.0);
    let mut field: Vec<f64> = (0..width * height)
        .map(|i| {
            value_noise(
                noise_seed,
                ou + (i % width) as f64 / feature,
                ov + (i / width) as f64 / feature,
            )
        })
        .collect();
    let rms = (field.iter().map(|v| v * v).sum::<f64>() / field.len().max(1) as f64).sqrt();
    if rms > 0.0 {
        field.iter_mut().for_each(|v| *v /= rms);
    }
    field
}

impl StereoModel {
    /// The stereo-like estimate of `ground_truth` for `seed`; invalid stays invalid.
    pub fn simulate(&self, ground_truth: &DepthMap, seed: u64) -> DepthMap {
        let (width, height) = ground_truth.size();
        let mut rng = SynthRng::stream(seed, "stereo", 0);
        let bled = self.bleed(ground_truth, rng.next_u64());
        let smooth = smooth_field(
            width,
            height,
            self.low_frequency_scale * width as f64,
            rng.next_u64(),
        );
        let holes = smooth_field(width, height, self.hole_size, rng.next_u64());
        let hole_threshold = upper_quantile(&holes, self.hole_fraction);
        let (a, b) = (
            self.low_frequency_share.sqrt(),
            (1.0 - self.low_frequency_share).sqrt(),
        );
        let data = bled
            .data()
            .iter()
            .enumerate()
            .map(|(i, &z)| {
                let white = rng.normal();
                if !is_valid_depth(z) || (self.hole_fraction > 0.0 && holes[i] >= hole_threshold) {
                    return 0.0;
                }
                let z = z as f64;
                let error = self.noise_k * z * z * (a * smooth[i] + b * white);
                (z + error).max(0.05 * z) as f32
            })
            .collect();
        Image::from_vec(width, height, 1, data).expect("same size as the input")
    }

    /// Foreground fattening: each pixel takes the nearest depth within a radius that varies
    /// smoothly from 0 to `bleed_pixels`, when that depth is across a discontinuity.
    fn bleed(&self, depth: &DepthMap, seed: u64) -> DepthMap {
        let (width, height) = depth.size();
        if self.bleed_pixels == 0 {
            return depth.clone();
        }
        let radius_field = smooth_field(width, height, 8.0, seed);
        Image::from_fn(width, height, 1, |x, y, _| {
            let z = depth.get(x, y, 0);
            if !is_valid_depth(z) {
                return z;
            }
            let share = (0.5 + 0.35 * radius_field[y * width + x]).clamp(0.0, 1.0);
            let r = (share * self.bleed_pixels as f64).round() as usize;
            let mut nearest = z;
            for ny in y.saturating_sub(r)..(y + r + 1).min(height) {
                for nx in x.saturating_sub(r)..(x + r + 1).min(width) {
                    let n = depth.get(nx, ny, 0);
                    if is_valid_depth(n) && n < nearest {
                        nearest = n;
                    }
                }
            }
            if nearest < z * (1.0 - self.discontinuity as f32) {
                nearest
            } else {
                z
            }
        })
    }
}

/// The value above which a `fraction` of `values` lies.
fn upper_quantile(values: &[f64], fraction: f64) -> f64 {
    if values.is_empty() || fraction <= 0.0 {
        return f64::INFINITY;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let index = ((1.0 - fraction) * sorted.len() as f64).floor() as usize;
    sorted[index.min(sorted.len() - 1)]
}

impl MonoModel {
    /// The monocular-like estimate of `ground_truth` for `seed`; invalid stays invalid.
    pub fn simulate(&self, ground_truth: &DepthMap, seed: u64) -> DepthMap {
        let (width, height) = ground_truth.size();
        let mut rng = SynthRng::stream(seed, "mono", 0);
        let valid: Vec<bool> = ground_truth
            .data()
            .iter()
            .map(|&z| is_valid_depth(z))
            .collect();
        let inverse: Vec<f64> = ground_truth
            .data()
            .iter()
            .map(|&z| {
                if is_valid_depth(z) {
                    1.0 / z as f64
                } else {
                    0.0
                }
            })
            .collect();
        let blurred =
            masked_gaussian_blur(&inverse, &valid, width, height, self.blur * width as f64);
        let field = smooth_field(
            width,
            height,
            self.distortion_scale * width as f64,
            rng.next_u64(),
        );
        let mut valid_inverse: Vec<f64> = blurred
            .iter()
            .zip(&valid)
            .filter(|(_, &v)| v)
            .map(|(&i, _)| i)
            .collect();
        valid_inverse.sort_by(|a, b| a.total_cmp(b));
        let median = valid_inverse
            .get(valid_inverse.len() / 2)
            .copied()
            .unwrap_or(1.0);
        let scale = rng.log_uniform(self.scale_range.0, self.scale_range.1);
        let shift = rng.uniform(-self.shift, self.shift) * median;
        let data = (0..width * height)
            .map(|i| {
                if !valid[i] {
                    return 0.0;
                }
                let distorted = blurred[i] * (self.distortion * field[i]).exp();
                // Keep inverse depth positive: a shift must not flip far points behind the camera.
                let estimate = (scale * distorted + shift).max(1e-2 * median);
                (1.0 / estimate) as f32
            })
            .collect();
        Image::from_vec(width, height, 1, data).expect("same size as the input")
    }
}

/// Separable Gaussian blur of `values` over the pixels where `valid` holds (normalised by the
/// weight of the valid neighbours, so holes do not pull values to zero).
fn masked_gaussian_blur(
    values: &[f64],
    valid: &[bool],
    width: usize,
    height: usize,
    sigma: f64,
) -> Vec<f64> {
    if sigma < 0.3 {
        return values.to_vec();
    }
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let weights: Vec<f64> = valid.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect();
    let weighted: Vec<f64> = values.iter().zip(&weights).map(|(v, w)| v * w).collect();
    let pass = |data: &[f64], horizontal: bool| -> Vec<f64> {
        (0..width * height)
            .map(|i| {
                let (x, y) = ((i % width) as isize, (i / width) as isize);
                kernel
                    .iter()
                    .enumerate()
                    .map(|(k, w)| {
                        let offset = k as isize - radius;
                        let (sx, sy) = if horizontal {
                            (x + offset, y)
                        } else {
                            (x, y + offset)
                        };
                        let sx = sx.clamp(0, width as isize - 1) as usize;
                        let sy = sy.clamp(0, height as isize - 1) as usize;
                        w * data[sy * width + sx]
                    })
                    .sum()
            })
            .collect()
    };
    let numerator = pass(&pass(&weighted, true), false);
    let denominator = pass(&pass(&weights, true), false);
    numerator
        .iter()
        .zip(&denominator)
        .zip(values)
        .map(|((n, d), v)| if *d > 1e-12 { n / d } else { *v })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::render::{render_frame, CameraModel, RenderSettings};
    use crate::synth::scene::{Scene, SceneConfig};

    fn ground_truth(seed: u64, frame: usize) -> DepthMap {
        let camera = CameraModel::centred(96, 72, 0.8);
        let scene = Scene::random(seed, &SceneConfig::default(), camera.half_field_of_view());
        let settings = RenderSettings {
            samples_per_axis: 1,
            ..Default::default()
        };
        render_frame(&scene, &camera, &settings, frame, 0.0, false).depth
    }

    fn relative_errors(estimate: &DepthMap, truth: &DepthMap) -> Vec<f64> {
        let mut errors: Vec<f64> = estimate
            .data()
            .iter()
            .zip(truth.data())
            .filter(|(d, _)| is_valid_depth(**d))
            .map(|(&d, &g)| ((d - g) / g).abs() as f64)
            .collect();
        errors.sort_by(|a, b| a.total_cmp(b));
        errors
    }

    #[test]
    fn stereo_median_relative_error_lies_in_its_band_and_grows_with_depth() {
        let stereo = Estimator::preset("stereo").unwrap();
        for seed in 0..4 {
            let truth = ground_truth(seed, 0);
            let estimate = stereo.simulate(&truth, seed);
            let errors = relative_errors(&estimate, &truth);
            let median = errors[errors.len() / 2];
            let (low, high) = STEREO_MEDIAN_RELATIVE_ERROR_BAND;
            assert!(
                low <= median && median <= high,
                "seed {seed}: median relative error {median}"
            );
            // Holes: about the configured fraction of pixels is invalid.
            let holes = estimate.data().iter().filter(|&&d| d == 0.0).count() as f64
                / estimate.pixel_count() as f64;
            assert!((0.005..0.03).contains(&holes), "hole fraction {holes}");
        }
        // σ = k·z²: on flat synthetic depth, the absolute error at 4 m is ~16× the one at 1 m.
        let spread = |z: f32| {
            let flat = Image::filled(96, 72, 1, z);
            let d = stereo.simulate(&flat, 9);
            let errors: Vec<f64> = d
                .data()
                .iter()
                .filter(|v| **v > 0.0)
                .map(|v| (*v - z).abs() as f64)
                .collect();
            errors.iter().sum::<f64>() / errors.len() as f64
        };
        let ratio = spread(4.0) / spread(1.0);
        assert!((12.0..20.0).contains(&ratio), "error ratio {ratio}");
    }

    #[test]
    fn the_same_seed_gives_the_same_estimate_and_frames_flicker() {
        let truth = ground_truth(1, 0);
        for name in ["stereo", "mono"] {
            let estimator = Estimator::preset(name).unwrap();
            let a = estimator.simulate(&truth, 100);
            assert_eq!(a, estimator.simulate(&truth, 100));
            // The next frame's seed gives an independent error: the same static depth changes.
            let b = estimator.simulate(&truth, 101);
            let changes: Vec<f64> = a
                .data()
                .iter()
                .zip(b.data())
                .zip(truth.data())
                .filter(|((x, y), _)| **x > 0.0 && **y > 0.0)
                .map(|((x, y), g)| ((x - y) / g).abs() as f64)
                .collect();
            let mean = changes.iter().sum::<f64>() / changes.len() as f64;
            assert!(
                mean > 0.005,
                "{name}: consecutive frames differ by only {mean}"
            );
        }
    }

    #[test]
    fn stereo_error_is_mostly_low_frequency() {
        let flat = Image::filled(96, 72, 1, 3.0f32);
        let model = StereoModel {
            hole_fraction: 0.0,
            ..Default::default()
        };
        let d = model.simulate(&flat, 4);
        let error = |x: usize, y: usize| (d.get(x, y, 0) - 3.0) as f64;
        // Correlation of horizontally neighbouring errors ≈ the low-frequency share (0.8).
        let (mut cross, mut power) = (0.0, 0.0);
        for y in 0..72 {
            for x in 0..95 {
                cross += error(x, y) * error(x + 1, y);
                power += error(x, y) * error(x, y);
            }
        }
        let correlation = cross / power;
        assert!(
            (0.6..0.9).contains(&correlation),
            "neighbour correlation {correlation}"
        );
    }

    #[test]
    fn stereo_foreground_bleeds_over_the_background() {
        // A near square (1 m) on a far wall (4 m).
        let truth = Image::from_fn(64, 64, 1, |x, y, _| {
            if (20..40).contains(&x) && (20..40).contains(&y) {
                1.0f32
            } else {
                4.0
            }
        });
        let model = StereoModel {
            noise_k: 0.0,
            hole_fraction: 0.0,
            ..Default::default()
        };
        let d = model.simulate(&truth, 3);
        let near_outside = (0..64)
            .flat_map(|y| (0..64).map(move |x| (x, y)))
            .filter(|&(x, y)| truth.get(x, y, 0) == 4.0 && d.get(x, y, 0) == 1.0);
        let distances: Vec<usize> = near_outside
            .map(|(x, y)| {
                let dx = if x < 20 { 20 - x } else { x.saturating_sub(39) };
                let dy = if y < 20 { 20 - y } else { y.saturating_sub(39) };
                dx.max(dy)
            })
            .collect();
        assert!(distances.len() > 40, "only {} bled pixels", distances.len());
        assert!(distances.iter().all(|&d| d <= 3));
        // The square itself never takes the background depth.
        assert!((20..40).all(|y| (20..40).all(|x| d.get(x, y, 0) == 1.0)));
    }

    #[test]
    fn mono_is_mostly_an_affine_ambiguity_in_inverse_depth() {
        let truth = ground_truth(2, 0);
        let mono = Estimator::preset("mono").unwrap();
        for seed in [10, 11, 12] {
            let d = mono.simulate(&truth, seed);
            let pairs: Vec<(f64, f64)> = d
                .data()
                .iter()
                .zip(truth.data())
                .map(|(&d, &g)| (1.0 / d as f64, 1.0 / g as f64))
                .collect();
            // Least-squares fit g⁻¹ ≈ s·d⁻¹ + b, then compare.
            let n = pairs.len() as f64;
            let (sx, sy) = pairs
                .iter()
                .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
            let (sxx, sxy) = pairs
                .iter()
                .fold((0.0, 0.0), |(a, b), (x, y)| (a + x * x, b + x * y));
            let s = (n * sxy - sx * sy) / (n * sxx - sx * sx);
            let b = (sy - s * sx) / n;
            let aligned: Vec<f64> = pairs
                .iter()
                .map(|(x, y)| ((1.0 / (s * x + b)) * y - 1.0).abs())
                .collect();
            let raw: Vec<f64> = pairs.iter().map(|(x, y)| (y / x - 1.0).abs()).collect();
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            assert!(mean(&aligned) < 0.12, "aligned error {}", mean(&aligned));
            assert!(
                mean(&aligned) > 0.005,
                "no residual distortion left: {}",
                mean(&aligned)
            );
            assert!((s - 1.0).abs() > 1e-3, "scale {s}");
            assert!(mean(&raw) > mean(&aligned), "alignment does not help");
        }
    }
}
