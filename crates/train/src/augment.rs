//! Training-sample augmentation of supplement A4 (docs/method.md §3 "Augmentation").
//!
//! * colour: random brightness, contrast, saturation and hue of the RGB images;
//! * camera shot noise: signal-dependent Gaussian noise plus a read-noise floor;
//! * random crops (the crop size comes from the recipe);
//! * the input depth maps scaled by a random `s ∈ [0.2, 2]` (depth-scale invariance);
//! * optionally (not in the paper) a horizontal flip of the whole sample.
//!
//! Everything random about one training sample is drawn once, in a fixed order, by
//! [`Augmentation::draw`] (plus [`draw_crop`] for the crop window); the drawn values are then
//! applied identically to every image of the sample, so e.g. the current and the previous colour
//! image (`c_t`, `c_p`) receive exactly the same colour transform and every map moves with the
//! same crop and flip. Only the shot noise is drawn per image ([`add_shot_noise`]), since a
//! camera's noise is independent from frame to frame.
//!
//! All functions take the caller's RNG, so a seeded RNG makes the augmentation deterministic.

use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use tcod_geometry::image::{is_valid_depth, Image};

/// Augmentation of supplement A4; every range is a field with its default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Augmentation {
    /// Random brightness, contrast, saturation and hue of the RGB images.
    pub colour_jitter: bool,
    /// Range of the multiplicative brightness factor.
    pub brightness: [f32; 2],
    /// Range of the contrast factor; the pivot is a fixed 0.5 (not the image mean), so the
    /// colour transform is a function of the pixel alone and is the same for every image.
    pub contrast: [f32; 2],
    /// Range of the saturation factor: the pixel is blended with its Rec.601 luma
    /// (0 gives grey, 1 leaves it unchanged).
    pub saturation: [f32; 2],
    /// Largest |hue shift|, in turns of the colour wheel (HSV hue); the shift is uniform in
    /// `[-hue, hue]`.
    pub hue: f32,
    /// Random camera shot noise.
    pub shot_noise: bool,
    /// Each image receives noise with this probability.
    pub shot_noise_probability: f32,
    /// Range of the shot-noise gain: the noise variance per unit intensity, `σ² = gain·x`.
    pub shot_noise_gain: [f32; 2],
    /// Range of the signal-independent read-noise σ, added in quadrature.
    pub read_noise: [f32; 2],
    /// Range of the factor the input depth maps are multiplied by (uniform).
    pub depth_scale: [f64; 2],
    /// Horizontal flip of the whole sample with probability 0.5 (not in the paper).
    pub flip: bool,
}

impl Default for Augmentation {
    fn default() -> Self {
        Self {
            colour_jitter: true,
            brightness: [0.8, 1.2],
            contrast: [0.8, 1.2],
            saturation: [0.8, 1.2],
            hue: 0.05,
            shot_noise: true,
            shot_noise_probability: 0.5,
            shot_noise_gain: [0.0, 0.004],
            read_noise: [0.0, 0.005],
            depth_scale: [0.2, 2.0],
            flip: false,
        }
    }
}

/// Checks `0 < low ≤ high` (or `0 ≤ low ≤ high` where `allow_zero`), all finite.
fn check_range(name: &str, range: [f64; 2], allow_zero: bool) -> Result<(), String> {
    let [low, high] = range;
    let low_ok = if allow_zero { low >= 0.0 } else { low > 0.0 };
    if low_ok && low <= high && high.is_finite() {
        Ok(())
    } else {
        let bound = if allow_zero { "0 ≤ low" } else { "0 < low" };
        Err(format!(
            "augmentation.{name} must be {bound} ≤ high (finite), got [{low}, {high}]"
        ))
    }
}

fn widen(range: [f32; 2]) -> [f64; 2] {
    [f64::from(range[0]), f64::from(range[1])]
}

/// A uniform draw from `[low, high]`; a single-value range gives that value.
fn uniform_f32(rng: &mut impl Rng, range: [f32; 2]) -> f32 {
    let u: f32 = rng.gen();
    (range[0] + (range[1] - range[0]) * u).clamp(range[0], range[1])
}

fn uniform_f64(rng: &mut impl Rng, range: [f64; 2]) -> f64 {
    let u: f64 = rng.gen();
    (range[0] + (range[1] - range[0]) * u).clamp(range[0], range[1])
}

impl Augmentation {
    /// No augmentation: identity colour, no noise, depth scale 1, no flip.
    pub fn none() -> Self {
        Self {
            colour_jitter: false,
            shot_noise: false,
            depth_scale: [1.0, 1.0],
            flip: false,
            ..Self::default()
        }
    }

    /// Checks each range (also of the parts that are switched off); the error string names the
    /// field, e.g. `augmentation.brightness must be 0 < low ≤ high (finite), got [..]`.
    pub fn validate(&self) -> Result<(), String> {
        check_range("brightness", widen(self.brightness), false)?;
        check_range("contrast", widen(self.contrast), false)?;
        check_range("saturation", widen(self.saturation), true)?;
        if !(self.hue >= 0.0 && self.hue <= 0.5) {
            return Err(format!(
                "augmentation.hue must be 0 ≤ hue ≤ 0.5 (turns of the colour wheel), got {}",
                self.hue
            ));
        }
        let p = self.shot_noise_probability;
        if !(0.0..=1.0).contains(&p) {
            return Err(format!(
                "augmentation.shot_noise_probability must be 0 ≤ p ≤ 1, got {p}"
            ));
        }
        check_range("shot_noise_gain", widen(self.shot_noise_gain), true)?;
        check_range("read_noise", widen(self.read_noise), true)?;
        check_range("depth_scale", self.depth_scale, false)?;
        Ok(())
    }

    /// All randomness of one sample (except the crop window and the per-image noise), drawn once
    /// from `rng` in a fixed order: brightness, contrast, saturation, hue, depth scale, flip.
    /// The same number of values is drawn whatever is switched off, so switching one part off
    /// does not change the values the others draw.
    pub fn draw(&self, rng: &mut impl Rng) -> SampleAugmentation {
        let brightness = uniform_f32(rng, self.brightness);
        let contrast = uniform_f32(rng, self.contrast);
        let saturation = uniform_f32(rng, self.saturation);
        let hue_shift = uniform_f32(rng, [-self.hue, self.hue]);
        let depth_scale = uniform_f64(rng, self.depth_scale) as f32;
        let flip = rng.gen::<bool>();
        SampleAugmentation {
            colour: if self.colour_jitter {
                ColourJitter {
                    brightness,
                    contrast,
                    saturation,
                    hue_shift,
                }
            } else {
                ColourJitter::identity()
            },
            depth_scale,
            flip: self.flip && flip,
        }
    }
}

/// One colour transform; applied in the order brightness, contrast, saturation, hue, and
/// clamped to `[0, 1]` at the end. It is a function of each pixel alone.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ColourJitter {
    /// `x ↦ b·x`.
    pub brightness: f32,
    /// `x ↦ (x − 0.5)·c + 0.5`.
    pub contrast: f32,
    /// `x ↦ l + s·(x − l)` with `l` the Rec.601 luma of the pixel.
    pub saturation: f32,
    /// Hue turn, in turns of the YIQ chroma plane (the luma stays).
    pub hue_shift: f32,
}

/// Rec.601 luma.
#[cfg(test)]
fn luma(rgb: [f32; 3]) -> f32 {
    0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]
}

/// RGB to YIQ (NTSC): luma Y (Rec.601) and the two chroma axes I, Q.
const RGB_TO_YIQ: [[f64; 3]; 3] = [
    [0.299, 0.587, 0.114],
    [0.596, -0.274, -0.322],
    [0.211, -0.523, 0.312],
];

/// The affine map `x ↦ M·x + o` of one colour transform (before the final clamp).
#[derive(Clone, Copy, Debug, PartialEq)]
struct ColourMap {
    matrix: [[f32; 3]; 3],
    offset: [f32; 3],
}

impl ColourMap {
    fn apply(&self, rgb: [f32; 3]) -> [f32; 3] {
        let m = &self.matrix;
        std::array::from_fn(|r| {
            (m[r][0] * rgb[0] + m[r][1] * rgb[1] + m[r][2] * rgb[2] + self.offset[r])
                .clamp(0.0, 1.0)
        })
    }
}

impl ColourJitter {
    /// The transform that changes nothing.
    pub fn identity() -> Self {
        Self {
            brightness: 1.0,
            contrast: 1.0,
            saturation: 1.0,
            hue_shift: 0.0,
        }
    }

    /// The transform of one RGB pixel.
    pub fn apply_pixel(&self, rgb: [f32; 3]) -> [f32; 3] {
        self.map().apply(rgb)
    }

    /// Brightness, contrast, saturation and hue are all linear in the colour, so one affine
    /// map does all four (the hue turns the chroma plane of YIQ, keeping the luma): a few
    /// multiply-adds per pixel, where an HSV round trip made the colour jitter the slowest
    /// step of a 500×500 sample.
    fn map(&self) -> ColourMap {
        use tcod_geometry::nalgebra::{Matrix3, Vector3};
        let identity = Matrix3::<f64>::identity();
        let brightness = identity * f64::from(self.brightness);
        let c = f64::from(self.contrast);
        let contrast = identity * c;
        let contrast_offset = Vector3::repeat(0.5 * (1.0 - c));
        let s = f64::from(self.saturation);
        let luma = Vector3::new(RGB_TO_YIQ[0][0], RGB_TO_YIQ[0][1], RGB_TO_YIQ[0][2]);
        let saturation = identity * s + Vector3::repeat(1.0 - s) * luma.transpose();
        let yiq = Matrix3::from_fn(|r, c| RGB_TO_YIQ[r][c]);
        let (sin, cos) = (std::f64::consts::TAU * f64::from(self.hue_shift)).sin_cos();
        let turn = Matrix3::new(1.0, 0.0, 0.0, 0.0, cos, -sin, 0.0, sin, cos);
        let hue = yiq.try_inverse().expect("the YIQ matrix is invertible") * turn * yiq;
        let linear = hue * saturation * contrast * brightness;
        let offset = hue * saturation * contrast_offset;
        ColourMap {
            matrix: std::array::from_fn(|r| std::array::from_fn(|c| linear[(r, c)] as f32)),
            offset: std::array::from_fn(|r| offset[r] as f32),
        }
    }

    /// Applies [`ColourJitter::apply_pixel`] to every pixel of a 3-channel image.
    ///
    /// # Panics
    /// If the image does not have 3 channels.
    pub fn apply(&self, rgb: &mut Image<f32>) {
        assert_eq!(
            rgb.channels(),
            3,
            "colour jitter needs a 3-channel RGB image"
        );
        if *self == Self::identity() {
            return;
        }
        let map = self.map();
        let rows = rgb.width() * 3 * ROWS_PER_TASK;
        rgb.data_mut()
            .par_chunks_mut(rows.max(3))
            .for_each(|chunk| {
                for px in chunk.chunks_exact_mut(3) {
                    let out = map.apply([px[0], px[1], px[2]]);
                    px.copy_from_slice(&out);
                }
            });
    }
}

/// The random values of one training sample, applied alike to all its images.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SampleAugmentation {
    pub colour: ColourJitter,
    /// Factor the input depth maps are multiplied by.
    pub depth_scale: f32,
    /// Whether every map of the sample is flipped horizontally.
    pub flip: bool,
}

impl SampleAugmentation {
    /// No augmentation: identity colour, depth scale 1, no flip.
    pub fn identity() -> Self {
        Self {
            colour: ColourJitter::identity(),
            depth_scale: 1.0,
            flip: false,
        }
    }

    /// Crops `image` to `window`, then flips it if this sample is flipped; use the same window
    /// for every map of the sample so they stay aligned.
    pub fn place<T: Clone>(&self, image: &Image<T>, window: CropWindow) -> Image<T> {
        let cropped = crop(image, window);
        if self.flip {
            flip_horizontal(&cropped)
        } else {
            cropped
        }
    }
}

/// Image rows per parallel task of the per-pixel augmentations.
const ROWS_PER_TASK: usize = 16;

/// SplitMix64: the per-block noise generator. A 500×500 RGB crop needs 750,000 normals per
/// image; ChaCha and f64 Box–Muller made the noise the costliest step of a sample. Each block
/// of rows gets its own stream from the sample's seed, so the noise does not depend on how the
/// blocks are scheduled over threads.
struct NoiseStream(u64);

impl NoiseStream {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A standard normal, as the Irwin–Hall sum of six uniforms of 10 bits from one 64-bit
    /// draw, centred and scaled to unit variance: a Gaussian to within a few per mille in the
    /// body (the two-sided 5 % tail is 4.8 %), bounded at ±3√2. Box–Muller's logarithm and
    /// sine per pair cost more than everything else in a sample.
    fn normal(&mut self) -> f32 {
        let bits = self.next_u64();
        let sum: u64 = (0..6).map(|i| (bits >> (10 * i)) & 0x3ff).sum();
        // Each term is (k + 0.5)/1024 for k in 0..1024: mean 1/2, variance ≈ 1/12.
        ((sum as f32 + 3.0) * (1.0 / 1024.0) - 3.0) * std::f32::consts::SQRT_2
    }
}

/// Camera shot noise on one image: with probability `config.shot_noise_probability` (and only
/// when `config.shot_noise`), draws a gain `g` and a read-noise σ_r from their ranges and adds
/// `N(0, g·x + σ_r²)` to every sample `x`, then clamps to `[0, 1]`. Leaves the image unchanged
/// when the drawn noise is zero.
pub fn add_shot_noise(rgb: &mut Image<f32>, config: &Augmentation, rng: &mut impl Rng) {
    if !config.shot_noise {
        return;
    }
    if rng.gen::<f32>() >= config.shot_noise_probability {
        return;
    }
    let gain = uniform_f32(rng, config.shot_noise_gain);
    let read = uniform_f32(rng, config.read_noise);
    if gain <= 0.0 && read <= 0.0 {
        return;
    }
    let read_variance = read * read;
    let noisy = |x: f32, n: f32| {
        let sigma = (gain * x.max(0.0) + read_variance).sqrt();
        (x + sigma * n).clamp(0.0, 1.0)
    };
    let seed: u64 = rng.gen();
    // Blocks of whole rows.
    let block = (rgb.width() * rgb.channels() * ROWS_PER_TASK).max(1);
    rgb.data_mut()
        .par_chunks_mut(block)
        .enumerate()
        .for_each(|(index, chunk)| {
            let mut stream = NoiseStream(seed ^ (index as u64).wrapping_mul(0xd1b5_4a32_d192_ed03));
            for x in chunk.iter_mut() {
                *x = noisy(*x, stream.normal());
            }
        });
}

/// A crop rectangle: top-left corner `(x, y)` and size, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct CropWindow {
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
}

impl CropWindow {
    /// The whole frame.
    pub fn full(width: usize, height: usize) -> Self {
        Self {
            x: 0,
            y: 0,
            width,
            height,
        }
    }

    /// `[x, y, width, height]`.
    pub fn as_array(&self) -> [usize; 4] {
        [self.x, self.y, self.width, self.height]
    }
}

/// Errors of the augmentation.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum AugmentError {
    #[error(
        "a {frame_width}x{frame_height} frame is smaller than the {crop_width}x{crop_height} \
         training crop; lower `crop` in the recipe (frames are not upscaled, which would change \
         the depth statistics the network learns)"
    )]
    FrameTooSmall {
        frame_width: usize,
        frame_height: usize,
        crop_width: usize,
        crop_height: usize,
    },
    #[error("the training crop must be at least 1x1, got {crop_width}x{crop_height}")]
    EmptyCrop {
        crop_width: usize,
        crop_height: usize,
    },
}

/// A crop window of the given size at a uniformly random position inside the frame.
///
/// A frame smaller than the crop in either dimension is an error: we do not upscale, since that
/// would change the depth statistics the network learns.
pub fn draw_crop(
    frame_width: usize,
    frame_height: usize,
    crop_width: usize,
    crop_height: usize,
    rng: &mut impl Rng,
) -> Result<CropWindow, AugmentError> {
    if crop_width == 0 || crop_height == 0 {
        return Err(AugmentError::EmptyCrop {
            crop_width,
            crop_height,
        });
    }
    if frame_width < crop_width || frame_height < crop_height {
        return Err(AugmentError::FrameTooSmall {
            frame_width,
            frame_height,
            crop_width,
            crop_height,
        });
    }
    let x = rng.gen_range(0..=frame_width - crop_width);
    let y = rng.gen_range(0..=frame_height - crop_height);
    Ok(CropWindow {
        x,
        y,
        width: crop_width,
        height: crop_height,
    })
}

/// The part of `image` inside `window`, all channels.
///
/// # Panics
/// If the window does not lie inside the image.
pub fn crop<T: Clone>(image: &Image<T>, window: CropWindow) -> Image<T> {
    assert!(
        window.x + window.width <= image.width() && window.y + window.height <= image.height(),
        "crop window {:?} outside a {}x{} image",
        window.as_array(),
        image.width(),
        image.height()
    );
    let c = image.channels();
    let mut data = Vec::with_capacity(window.width * window.height * c);
    for y in window.y..window.y + window.height {
        let row = image.row(y);
        data.extend_from_slice(&row[window.x * c..(window.x + window.width) * c]);
    }
    Image::from_vec(window.width, window.height, c, data).expect("crop keeps the sample count")
}

/// The image mirrored left to right (channels of a pixel keep their order).
pub fn flip_horizontal<T: Clone>(image: &Image<T>) -> Image<T> {
    let (w, h, c) = (image.width(), image.height(), image.channels());
    let mut data = Vec::with_capacity(w * h * c);
    for y in 0..h {
        for x in (0..w).rev() {
            data.extend_from_slice(image.pixel(x, y));
        }
    }
    Image::from_vec(w, h, c, data).expect("flip keeps the sample count")
}

/// Multiplies every valid depth by `scale`; invalid samples (0, negative or non-finite) are left
/// as they are, so they stay invalid.
///
/// # Panics
/// If `scale` is not finite and positive.
pub fn scale_depth(depth: &mut Image<f32>, scale: f32) {
    assert!(
        scale.is_finite() && scale > 0.0,
        "depth scale must be finite and positive, got {scale}"
    );
    for d in depth.data_mut() {
        if is_valid_depth(*d) {
            *d *= scale;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    /// A smooth colourful test image.
    fn test_rgb(w: usize, h: usize) -> Image<f32> {
        Image::from_fn(w, h, 3, |x, y, c| {
            let v = (x as f32 * 0.37 + y as f32 * 0.11 + c as f32 * 1.3).sin();
            0.5 + 0.45 * v
        })
    }

    fn mean_variance(values: &[f32]) -> (f64, f64) {
        let n = values.len() as f64;
        let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = values
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, var)
    }

    #[test]
    fn drawn_values_stay_in_ranges_and_cover_both_halves() {
        let config = Augmentation {
            flip: true,
            ..Augmentation::default()
        };
        let mut r = rng(1);
        // [low half, high half] hit counts per drawn quantity.
        let mut hits = [[0usize; 2]; 6];
        let mut half = |i: usize, v: f64, range: [f64; 2]| {
            assert!(
                v >= range[0] && v <= range[1],
                "value {i} = {v} outside {range:?}"
            );
            hits[i][usize::from(v > (range[0] + range[1]) / 2.0)] += 1;
        };
        for _ in 0..2000 {
            let s = config.draw(&mut r);
            half(0, s.colour.brightness.into(), widen(config.brightness));
            half(1, s.colour.contrast.into(), widen(config.contrast));
            half(2, s.colour.saturation.into(), widen(config.saturation));
            half(
                3,
                s.colour.hue_shift.into(),
                widen([-config.hue, config.hue]),
            );
            let range = config.depth_scale.map(|v| f64::from(v as f32));
            half(4, s.depth_scale.into(), range);
            half(5, if s.flip { 1.0 } else { 0.0 }, [0.0, 1.0]);
        }
        for (i, h) in hits.iter().enumerate() {
            assert!(h[0] > 700 && h[1] > 700, "quantity {i} halves: {h:?}");
        }
    }

    #[test]
    fn switched_off_parts_draw_identity() {
        let mut r = rng(2);
        let off = Augmentation {
            colour_jitter: false,
            ..Augmentation::default()
        };
        for _ in 0..50 {
            let s = off.draw(&mut r);
            assert_eq!(s.colour, ColourJitter::identity());
            assert!(!s.flip, "flip is off by default");
        }
        for _ in 0..50 {
            assert_eq!(
                Augmentation::none().draw(&mut r),
                SampleAugmentation::identity()
            );
        }
        // Switching colour off does not shift the other draws.
        let a = Augmentation::default().draw(&mut rng(3));
        let b = off.draw(&mut rng(3));
        assert_eq!(a.depth_scale, b.depth_scale);
    }

    #[test]
    fn validate_accepts_defaults_and_rejects_bad_ranges_naming_the_field() {
        assert_eq!(Augmentation::default().validate(), Ok(()));
        assert_eq!(Augmentation::none().validate(), Ok(()));
        type Break = fn(&mut Augmentation);
        let bad: [(&str, Break); 13] = [
            ("brightness", |a| a.brightness = [1.2, 0.8]),
            ("brightness", |a| a.brightness = [0.0, 1.0]),
            ("contrast", |a| a.contrast = [-0.1, 1.0]),
            ("contrast", |a| a.contrast = [0.5, f32::INFINITY]),
            ("saturation", |a| a.saturation = [-0.5, 1.0]),
            ("saturation", |a| a.saturation = [f32::NAN, 1.0]),
            ("hue", |a| a.hue = -0.1),
            ("hue", |a| a.hue = 0.7),
            ("shot_noise_probability", |a| a.shot_noise_probability = 1.5),
            ("shot_noise_gain", |a| a.shot_noise_gain = [0.01, 0.0]),
            ("read_noise", |a| a.read_noise = [-0.01, 0.0]),
            ("depth_scale", |a| a.depth_scale = [0.0, 2.0]),
            ("depth_scale", |a| a.depth_scale = [2.0, 0.2]),
        ];
        for (field, break_it) in bad {
            let mut config = Augmentation::default();
            break_it(&mut config);
            let err = config.validate().expect_err(field);
            assert!(
                err.contains(&format!("augmentation.{field} ")),
                "error for {field} does not name it: {err}"
            );
        }
        // Zero lower bounds are fine where zero is meaningful.
        let zero = Augmentation {
            saturation: [0.0, 0.0],
            hue: 0.0,
            shot_noise_gain: [0.0, 0.0],
            read_noise: [0.0, 0.0],
            shot_noise_probability: 0.0,
            ..Augmentation::default()
        };
        assert_eq!(zero.validate(), Ok(()));
    }

    #[test]
    fn config_reads_with_defaults_and_rejects_unknown_fields() {
        let config: Augmentation = toml::from_str("brightness = [0.9, 1.1]\nflip = true").unwrap();
        assert_eq!(
            config,
            Augmentation {
                brightness: [0.9, 1.1],
                flip: true,
                ..Augmentation::default()
            }
        );
        assert!(toml::from_str::<Augmentation>("brightnes = [0.9, 1.1]").is_err());
    }

    #[test]
    fn colour_transform_is_per_pixel_and_identical_for_two_images() {
        let jitter = ColourJitter {
            brightness: 1.15,
            contrast: 0.85,
            saturation: 1.2,
            hue_shift: -0.04,
        };
        let source = test_rgb(23, 17);
        let mut a = source.clone();
        let mut b = source.clone();
        jitter.apply(&mut a);
        jitter.apply(&mut b);
        assert_eq!(a, b);
        assert_ne!(a, source, "the transform changed nothing");
        for y in 0..source.height() {
            for x in 0..source.width() {
                let p = source.pixel(x, y);
                let expected = jitter.apply_pixel([p[0], p[1], p[2]]);
                assert_eq!(a.pixel(x, y), &expected[..], "pixel ({x}, {y})");
            }
        }
        // A different image sharing a pixel value gets the same output there.
        let mut other = Image::filled(4, 4, 3, 0.0);
        other.pixel_mut(2, 1).copy_from_slice(source.pixel(5, 6));
        jitter.apply(&mut other);
        assert_eq!(other.pixel(2, 1), a.pixel(5, 6));
    }

    #[test]
    fn identity_leaves_image_unchanged() {
        let source = test_rgb(31, 9);
        let mut image = source.clone();
        ColourJitter::identity().apply(&mut image);
        for (a, b) in image.data().iter().zip(source.data()) {
            assert!((a - b).abs() <= 1e-6, "{a} vs {b}");
        }
        // A full turn of hue is the identity as well.
        let full_turn = ColourJitter {
            hue_shift: 1.0,
            ..ColourJitter::identity()
        };
        let mut turned = source.clone();
        full_turn.apply(&mut turned);
        for (a, b) in turned.data().iter().zip(source.data()) {
            assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn hue_half_turn_maps_red_to_cyan_and_keeps_the_luma() {
        let half = ColourJitter {
            hue_shift: 0.5,
            ..ColourJitter::identity()
        };
        // Red turned half way round the chroma plane: a cyan (g = b, r clamped to 0).
        let [r, g, b] = half.apply_pixel([1.0, 0.0, 0.0]);
        assert!(r == 0.0 && (g - b).abs() < 1e-5 && g > 0.5, "{r} {g} {b}");
        // Where nothing clamps, any turn keeps the luma.
        let quarter = ColourJitter {
            hue_shift: 0.25,
            ..ColourJitter::identity()
        };
        let colour = [0.45, 0.55, 0.5];
        let turned = quarter.apply_pixel(colour);
        assert!(turned.iter().all(|v| *v > 0.0 && *v < 1.0), "{turned:?}");
        assert!((luma(turned) - luma(colour)).abs() < 1e-5);
        assert!((turned[0] - colour[0]).abs() > 1e-3, "the hue did not move");
        // Greys have no chroma and stay put.
        let grey = half.apply_pixel([0.3, 0.3, 0.3]);
        assert!(grey.iter().all(|v| (v - 0.3).abs() < 1e-6), "{grey:?}");
    }

    #[test]
    fn zero_saturation_gives_grey_at_the_luma() {
        let grey = ColourJitter {
            saturation: 0.0,
            ..ColourJitter::identity()
        };
        for rgb in [[1.0, 0.0, 0.0], [0.2, 0.7, 0.4], [0.9, 0.1, 0.6]] {
            let [r, g, b] = grey.apply_pixel(rgb);
            assert!(
                (r - g).abs() < 1e-6 && (g - b).abs() < 1e-6,
                "{rgb:?} -> {r} {g} {b}"
            );
            assert!((r - luma(rgb)).abs() < 1e-6);
        }
    }

    #[test]
    fn brightness_and_contrast_act_about_fixed_points_and_clamp() {
        let bright = ColourJitter {
            brightness: 1.2,
            ..ColourJitter::identity()
        };
        let out = bright.apply_pixel([0.5, 0.0, 0.9]);
        assert!(
            (out[0] - 0.6).abs() < 1e-6 && out[1] == 0.0 && out[2] == 1.0,
            "{out:?}"
        );
        let contrast = ColourJitter {
            contrast: 2.0,
            ..ColourJitter::identity()
        };
        let out = contrast.apply_pixel([0.5, 0.6, 0.1]);
        assert!(
            (out[0] - 0.5).abs() < 1e-6 && (out[1] - 0.7).abs() < 1e-6,
            "{out:?}"
        );
        assert_eq!(out[2], 0.0);
    }

    fn fixed_noise(gain: f32, read: f32) -> Augmentation {
        Augmentation {
            shot_noise: true,
            shot_noise_probability: 1.0,
            shot_noise_gain: [gain, gain],
            read_noise: [read, read],
            ..Augmentation::default()
        }
    }

    #[test]
    fn shot_noise_preserves_mean_and_has_signal_dependent_variance() {
        let cases = [
            (0.5, 0.004, 0.005),
            (0.25, 0.004, 0.0),
            (0.75, 0.004, 0.0),
            (0.5, 0.0, 0.03),
        ];
        for (i, &(level, gain, read)) in cases.iter().enumerate() {
            let mut image = Image::filled(256, 256, 3, level);
            add_shot_noise(
                &mut image,
                &fixed_noise(gain, read),
                &mut rng(10 + i as u64),
            );
            let (mean, var) = mean_variance(image.data());
            let expected = f64::from(gain * level + read * read);
            assert!(
                (mean - f64::from(level)).abs() < 1e-3,
                "case {i}: mean {mean}, level {level}"
            );
            assert!(
                (var / expected - 1.0).abs() < 0.03,
                "case {i}: variance {var}, expected {expected}"
            );
        }
    }

    #[test]
    fn zero_or_skipped_noise_leaves_image_unchanged() {
        let source = test_rgb(40, 30);
        let skipped = [
            fixed_noise(0.0, 0.0),
            Augmentation {
                shot_noise_probability: 0.0,
                ..fixed_noise(0.004, 0.005)
            },
            Augmentation {
                shot_noise: false,
                ..fixed_noise(0.004, 0.005)
            },
        ];
        for (i, config) in skipped.iter().enumerate() {
            let mut image = source.clone();
            add_shot_noise(&mut image, config, &mut rng(20));
            assert_eq!(image, source, "config {i}");
        }
    }

    #[test]
    fn shot_noise_applies_with_its_probability() {
        let config = fixed_noise(0.004, 0.005);
        let config = Augmentation {
            shot_noise_probability: 0.5,
            ..config
        };
        let source = Image::filled(4, 4, 3, 0.5);
        let mut r = rng(21);
        let noisy = (0..1000)
            .filter(|_| {
                let mut image = source.clone();
                add_shot_noise(&mut image, &config, &mut r);
                image != source
            })
            .count();
        assert!((420..=580).contains(&noisy), "{noisy} of 1000 noisy");
    }

    #[test]
    fn noise_normals_are_standard_normal() {
        let mut stream = NoiseStream(22);
        let values: Vec<f32> = (0..200_000).map(|_| stream.normal()).collect();
        let (mean, var) = mean_variance(&values);
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.02,
            "{mean} {var}"
        );
        let tail = values.iter().filter(|v| v.abs() > 1.96).count() as f64 / values.len() as f64;
        assert!((tail - 0.05).abs() < 0.003, "two-sided 5% tail: {tail}");
    }

    #[test]
    fn crop_windows_stay_inside_the_frame_and_reach_both_ends() {
        let mut r = rng(30);
        for _ in 0..500 {
            let fw = r.gen_range(1..60);
            let fh = r.gen_range(1..60);
            let cw = r.gen_range(1..=fw);
            let ch = r.gen_range(1..=fh);
            let w = draw_crop(fw, fh, cw, ch, &mut r).unwrap();
            assert_eq!((w.width, w.height), (cw, ch));
            assert!(
                w.x + w.width <= fw && w.y + w.height <= fh,
                "{w:?} in {fw}x{fh}"
            );
        }
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            let w = draw_crop(12, 9, 8, 7, &mut r).unwrap();
            xs.push(w.x);
            ys.push(w.y);
        }
        for v in 0..=4 {
            assert!(xs.contains(&v), "x = {v} never drawn");
        }
        for v in 0..=2 {
            assert!(ys.contains(&v), "y = {v} never drawn");
        }
        assert_eq!(
            draw_crop(5, 4, 5, 4, &mut r).unwrap(),
            CropWindow::full(5, 4)
        );
        assert_eq!(CropWindow::full(5, 4).as_array(), [0, 0, 5, 4]);
    }

    #[test]
    fn crop_content_equals_source_at_offset() {
        let source = test_rgb(30, 20);
        let depth = Image::from_fn(30, 20, 1, |x, y, _| (y * 30 + x) as f32);
        let mut r = rng(31);
        for _ in 0..20 {
            let w = draw_crop(30, 20, 11, 7, &mut r).unwrap();
            let rgb = crop(&source, w);
            let d = crop(&depth, w);
            assert_eq!((rgb.width(), rgb.height(), rgb.channels()), (11, 7, 3));
            assert_eq!((d.width(), d.height(), d.channels()), (11, 7, 1));
            for y in 0..7 {
                for x in 0..11 {
                    assert_eq!(rgb.pixel(x, y), source.pixel(w.x + x, w.y + y));
                    assert_eq!(d.get(x, y, 0), depth.get(w.x + x, w.y + y, 0));
                }
            }
        }
        assert_eq!(crop(&source, CropWindow::full(30, 20)), source);
    }

    #[test]
    fn marked_pixel_moves_together_through_crop_and_flip() {
        let (fw, fh) = (40, 30);
        let (mx, my) = (23, 11);
        let mut rgb = Image::filled(fw, fh, 3, 0.0f32);
        rgb.pixel_mut(mx, my).copy_from_slice(&[0.9, 0.5, 0.1]);
        let mut depth = Image::filled(fw, fh, 1, 1.0f32);
        depth.set(mx, my, 0, 7.0);
        let config = Augmentation {
            flip: true,
            ..Augmentation::default()
        };
        let mut r = rng(32);
        let mut seen_flip = [false; 2];
        for _ in 0..40 {
            let sample = config.draw(&mut r);
            let w = draw_crop(fw, fh, 16, 12, &mut r).unwrap();
            if !(w.x..w.x + w.width).contains(&mx) || !(w.y..w.y + w.height).contains(&my) {
                continue;
            }
            seen_flip[usize::from(sample.flip)] = true;
            let out_rgb = sample.place(&rgb, w);
            let out_depth = sample.place(&depth, w);
            let (mut ex, ey) = (mx - w.x, my - w.y);
            if sample.flip {
                ex = w.width - 1 - ex;
            }
            let find_rgb: Vec<_> = (0..w.height)
                .flat_map(|y| (0..w.width).map(move |x| (x, y)))
                .filter(|&(x, y)| out_rgb.get(x, y, 0) > 0.0)
                .collect();
            let find_depth: Vec<_> = (0..w.height)
                .flat_map(|y| (0..w.width).map(move |x| (x, y)))
                .filter(|&(x, y)| out_depth.get(x, y, 0) == 7.0)
                .collect();
            assert_eq!(
                find_rgb,
                vec![(ex, ey)],
                "rgb, window {w:?}, flip {}",
                sample.flip
            );
            assert_eq!(find_depth, vec![(ex, ey)], "depth, window {w:?}");
            assert_eq!(
                out_rgb.pixel(ex, ey),
                &[0.9, 0.5, 0.1],
                "channel order kept"
            );
        }
        assert_eq!(seen_flip, [true, true], "both flip cases exercised");
    }

    #[test]
    fn flip_mirrors_rows_and_twice_is_identity() {
        let image = Image::from_fn(3, 2, 2, |x, y, c| (y * 100 + x * 10 + c) as u32);
        let flipped = flip_horizontal(&image);
        assert_eq!(flipped.row(0), &[20, 21, 10, 11, 0, 1]);
        assert_eq!(flipped.row(1), &[120, 121, 110, 111, 100, 101]);
        assert_eq!(flip_horizontal(&flipped), image);
    }

    #[test]
    fn too_small_frame_is_an_error_naming_both_sizes() {
        let mut r = rng(33);
        for (fw, fh) in [(400, 600), (600, 400), (100, 100)] {
            let err = draw_crop(fw, fh, 500, 500, &mut r).unwrap_err();
            assert_eq!(
                err,
                AugmentError::FrameTooSmall {
                    frame_width: fw,
                    frame_height: fh,
                    crop_width: 500,
                    crop_height: 500,
                }
            );
            let message = err.to_string();
            assert!(message.contains(&format!("{fw}x{fh}")), "{message}");
            assert!(
                message.contains("500x500") && message.contains("`crop`"),
                "{message}"
            );
        }
        assert!(matches!(
            draw_crop(10, 10, 0, 5, &mut r),
            Err(AugmentError::EmptyCrop { .. })
        ));
    }

    #[test]
    fn scale_depth_scales_valid_and_keeps_invalid_invalid() {
        let mut depth =
            Image::from_vec(6, 1, 1, vec![0.0, f32::NAN, f32::INFINITY, 1.5, -1.0, 4.0]).unwrap();
        scale_depth(&mut depth, 0.5);
        let d = depth.data();
        assert_eq!(d[0], 0.0);
        assert!(d[1].is_nan());
        assert_eq!(d[2], f32::INFINITY);
        assert_eq!(d[3], 0.75);
        assert_eq!(d[4], -1.0);
        assert_eq!(d[5], 2.0);
        assert_eq!(
            d.iter().map(|&v| is_valid_depth(v)).collect::<Vec<_>>(),
            [false, false, false, true, false, true]
        );
    }

    #[test]
    fn same_seed_gives_identical_draws_and_noise() {
        let config = Augmentation {
            shot_noise_probability: 1.0,
            flip: true,
            ..Augmentation::default()
        };
        let run = |seed: u64| {
            let mut r = rng(seed);
            let sample = config.draw(&mut r);
            let window = draw_crop(64, 48, 32, 32, &mut r).unwrap();
            let mut image = sample.place(&test_rgb(64, 48), window);
            sample.colour.apply(&mut image);
            add_shot_noise(&mut image, &config, &mut r);
            let bits: Vec<u32> = image.data().iter().map(|v| v.to_bits()).collect();
            (sample, window, bits)
        };
        let a = run(42);
        let b = run(42);
        assert_eq!(a.0, b.0);
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        let c = run(43);
        assert_ne!(a.2, c.2, "a different seed gives different noise");
    }
}
