//! Exactly known stereo pairs for tests and benchmarks: a textured background whose disparity
//! changes linearly from the top row to the bottom one (a tilted plane, so sub-pixel disparities
//! occur), optionally with a textured fronto-parallel rectangle in front. Each surface's texture
//! is a fixed function of left-image coordinates, so the right image is the same surfaces moved
//! left by their disparity, and the ground truth and the occluded strip are known exactly.

use crate::census::GrayImage;
use tcod_geometry::Image;

/// A fronto-parallel textured rectangle, in left-image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Foreground {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
    pub disparity: f32,
}

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairSpec {
    pub width: usize,
    pub height: usize,
    /// Background disparity at the top and at the bottom row, px.
    pub background: (f32, f32),
    pub foreground: Option<Foreground>,
    pub seed: u64,
}

/// A pair with its exact left disparity.
#[derive(Debug, Clone)]
pub struct SyntheticPair {
    pub left: GrayImage,
    pub right: GrayImage,
    /// Left-image disparity of every pixel, px.
    pub truth: Image<f32>,
    /// Left pixels whose surface point is hidden in the right image.
    pub occluded: Vec<bool>,
}

/// The benchmark's pair: 640×480-style, background 20–50 px, a rectangle at 90 px.
pub fn benchmark_spec(width: usize, height: usize) -> PairSpec {
    PairSpec {
        width,
        height,
        background: (20.0, 50.0),
        foreground: Some(Foreground {
            x0: width * 3 / 8,
            y0: height / 4,
            x1: width * 3 / 4,
            y1: height * 3 / 4,
            disparity: 90.0,
        }),
        seed: 7,
    }
}

fn hash(x: i64, y: i64, seed: u64) -> f32 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Smooth value noise at a cell size of `scale` px.
fn value_noise(x: f32, y: f32, scale: f32, seed: u64) -> f32 {
    let (u, v) = (x / scale, y / scale);
    let (cx, cy) = (u.floor(), v.floor());
    let smooth = |t: f32| t * t * (3.0 - 2.0 * t);
    let (fx, fy) = (smooth(u - cx), smooth(v - cy));
    let (ix, iy) = (cx as i64, cy as i64);
    let top = hash(ix, iy, seed) * (1.0 - fx) + hash(ix + 1, iy, seed) * fx;
    let bottom = hash(ix, iy + 1, seed) * (1.0 - fx) + hash(ix + 1, iy + 1, seed) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// A surface's gray level at surface coordinates (x, y): octaves from 1.5 to 12 px.
fn texture(x: f32, y: f32, seed: u64) -> u8 {
    let octaves = [(1.5, 0.4), (3.0, 0.3), (6.0, 0.2), (12.0, 0.1)];
    let value: f32 = octaves
        .iter()
        .enumerate()
        .map(|(i, &(scale, weight))| weight * value_noise(x, y, scale, seed + i as u64))
        .sum();
    (value * 255.0).round().clamp(0.0, 255.0) as u8
}

/// Draws the pair `spec` describes.
pub fn textured_pair(spec: &PairSpec) -> SyntheticPair {
    let PairSpec {
        width,
        height,
        background,
        foreground,
        seed,
    } = *spec;
    let background_disparity = |y: usize| {
        let t = if height > 1 {
            y as f32 / (height - 1) as f32
        } else {
            0.0
        };
        background.0 + (background.1 - background.0) * t
    };
    let in_front = |x: f32, y: usize| {
        foreground.is_some_and(|f| y >= f.y0 && y < f.y1 && x >= f.x0 as f32 && x < f.x1 as f32)
    };
    let foreground_seed = seed ^ 0xF0F0;
    let mut left = Vec::with_capacity(width * height);
    let mut right = Vec::with_capacity(width * height);
    let mut truth = Vec::with_capacity(width * height);
    let mut occluded = Vec::with_capacity(width * height);
    for y in 0..height {
        let back = background_disparity(y);
        for x in 0..width {
            let xf = x as f32;
            if in_front(xf, y) {
                left.push(texture(xf, y as f32, foreground_seed));
                truth.push(foreground.map_or(0.0, |f| f.disparity));
                occluded.push(false);
            } else {
                left.push(texture(xf, y as f32, seed));
                truth.push(back);
                // Hidden in the right image if the rectangle, moved by its larger disparity,
                // covers where this point lands there.
                let lands = xf - back;
                let covered =
                    foreground.is_some_and(|f| in_front(lands + f.disparity, y)) || lands < 0.0;
                occluded.push(covered);
            }
        }
        for x in 0..width {
            let xf = x as f32;
            let front = foreground.filter(|f| in_front(xf + f.disparity, y));
            right.push(match front {
                Some(f) => texture(xf + f.disparity, y as f32, foreground_seed),
                None => texture(xf + back, y as f32, seed),
            });
        }
    }
    let image = |data| Image::from_vec(width, height, 1, data).expect("sizes match");
    SyntheticPair {
        left: image(left),
        right: image(right),
        truth: Image::from_vec(width, height, 1, truth).expect("sizes match"),
        occluded,
    }
}

/// `image` with independent, uniformly distributed noise of up to ±`amplitude` gray levels per
/// pixel (a seeded LCG, so a test's noisy pair is the same on every machine): the two views of
/// a path-traced render differ like this.
pub fn with_noise(image: &GrayImage, amplitude: i32, seed: u64) -> GrayImage {
    let mut state = seed;
    let data = image
        .data()
        .iter()
        .map(|&value| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let jitter = ((state >> 33) % (2 * amplitude as u64 + 1)) as i32 - amplitude;
            (value as i32 + jitter).clamp(0, 255) as u8
        })
        .collect();
    Image::from_vec(image.width(), image.height(), 1, data).expect("one value per pixel")
}
