//! A small analytic test scene for the pipeline tests: a slanted back wall, a box face and an
//! optional moving square, seen by a camera sliding sideways; exact depth and colour by ray
//! casting, and a noisy, flickering "estimated" depth.

#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

pub const WIDTH: usize = 64;
pub const HEIGHT: usize = 48;

pub fn intrinsics() -> Intrinsics {
    Intrinsics::new(60.0, 60.0, 31.5, 23.5).unwrap()
}

/// The camera centre of frame t: a slow sideways oscillation (about half a pixel per frame at
/// the wall), so the view stays bounded over long runs.
pub fn camera_centre(t: usize) -> [f64; 3] {
    let phase = t as f64 * std::f64::consts::TAU / 40.0;
    [0.15 * phase.sin(), 0.03 * (0.5 * phase).sin(), 0.0]
}

/// World-to-camera pose of frame t (no rotation, so z is the same in world and camera).
pub fn pose(t: usize) -> Pose {
    let c = camera_centre(t);
    #[rustfmt::skip]
    let world_to_camera = [
        1.0, 0.0, 0.0, -c[0],
        0.0, 1.0, 0.0, -c[1],
        0.0, 0.0, 1.0, -c[2],
        0.0, 0.0, 0.0, 1.0,
    ];
    Pose::from_row_major(&world_to_camera).unwrap()
}

/// One rendered frame: exact depth, colour, and the mask of the moving square.
pub struct Frame {
    pub truth: DepthMap,
    pub rgb: Image<f32>,
    pub dynamic: Image<f32>,
}

/// Where the moving square's centre is at frame t (x, y in world metres, at z = 1.8).
fn square_centre(t: usize) -> (f64, f64) {
    (-0.5 + 0.04 * t as f64, 0.1)
}

/// Ray casts frame t. `moving` adds the square that slides 4 cm per frame.
pub fn render(t: usize, moving: bool) -> Frame {
    let k = intrinsics();
    let c = camera_centre(t);
    let mut truth = Image::new(WIDTH, HEIGHT, 1);
    let mut rgb = Image::new(WIDTH, HEIGHT, 3);
    let mut dynamic = Image::new(WIDTH, HEIGHT, 1);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            // Ray with z-component 1: the hit parameter is the z-depth.
            let dx = (x as f64 - k.cx) / k.fx;
            let dy = (y as f64 - k.cy) / k.fy;
            // Back wall z = 3 + 0.25·X, mildly slanted: z = 3 + 0.25(c.x + z·dx).
            let wall = (3.0 + 0.25 * c[0]) / (1.0 - 0.25 * dx);
            let mut best = (wall, 0u8);
            // A box face at z = 2.2 over X ∈ [0.05, 0.6], Y ∈ [-0.45, 0.25].
            let (bx, by) = (c[0] + 2.2 * dx, c[1] + 2.2 * dy);
            if (0.05..=0.6).contains(&bx) && (-0.45..=0.25).contains(&by) && 2.2 < best.0 {
                best = (2.2, 1);
            }
            if moving {
                let (sx, sy) = square_centre(t);
                let (px, py) = (c[0] + 1.8 * dx, c[1] + 1.8 * dy);
                if (px - sx).abs() <= 0.2 && (py - sy).abs() <= 0.2 && 1.8 < best.0 {
                    best = (1.8, 2);
                }
            }
            let z = best.0;
            let (wx, wy) = (c[0] + z * dx, c[1] + z * dy);
            let colour = texture(wx, wy, best.1);
            truth.set(x, y, 0, z as f32);
            rgb.pixel_mut(x, y).copy_from_slice(&colour);
            dynamic.set(x, y, 0, if best.1 == 2 { 1.0 } else { 0.0 });
        }
    }
    Frame {
        truth,
        rgb,
        dynamic,
    }
}

/// A smooth procedural texture per surface (view independent, like a Lambertian surface).
fn texture(x: f64, y: f64, surface: u8) -> [f32; 3] {
    let base = [
        0.35 + 0.2 * surface as f64,
        0.5,
        0.65 - 0.2 * surface as f64,
    ];
    let wave = 0.15 * (7.0 * x).sin() * (5.0 * y).cos();
    [
        (base[0] + wave).clamp(0.0, 1.0) as f32,
        (base[1] - wave).clamp(0.0, 1.0) as f32,
        (base[2] + 0.5 * wave).clamp(0.0, 1.0) as f32,
    ]
}

/// A simulated depth estimate of frame t: 3 % per-pixel noise and a per-frame low-frequency
/// error (2 % scale and a 2 % horizontal gradient) that flickers from frame to frame.
pub fn noisy(truth: &DepthMap, t: usize, seed: u64) -> DepthMap {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1_000_003).wrapping_add(t as u64));
    let scale = 0.02 * gaussian(&mut rng);
    let slope = 0.02 * gaussian(&mut rng);
    Image::from_fn(truth.width(), truth.height(), 1, |x, y, _| {
        let g = truth.get(x, y, 0) as f64;
        let low = scale + slope * (x as f64 / truth.width() as f64 - 0.5);
        let _ = y;
        (g * (1.0 + low + 0.03 * gaussian(&mut rng))) as f32
    })
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(1e-12..1.0);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// OPW of a depth video of the static scene: mean over pairs of the masked mean
/// `|d_w^{t+1} − d_t|`, warping along the exact flow of the static scene.
pub fn opw(depths: &[DepthMap], frames: &[Frame], first: usize) -> f64 {
    use tcod_metrics::masks::DepthLimits;
    use tcod_metrics::temporal::{pose_induced_flow, warp_consistency};
    let k = intrinsics();
    let limits = DepthLimits::new(None);
    let mut sum = 0.0;
    let mut pairs = 0;
    for t in 0..depths.len() - 1 {
        let flow = pose_induced_flow(&frames[t].truth, &k, &pose(first + t), &pose(first + t + 1));
        if let Some(stats) = warp_consistency(
            &depths[t],
            &depths[t + 1],
            &frames[t].rgb,
            &frames[t + 1].rgb,
            &flow,
            Some(&frames[t].truth),
            &limits,
        ) {
            sum += stats.mean_abs_change;
            pairs += 1;
        }
    }
    sum / pairs as f64
}

/// RAE pooled over the frames.
pub fn rae(depths: &[DepthMap], frames: &[Frame]) -> f64 {
    use tcod_metrics::masks::DepthLimits;
    use tcod_metrics::spatial::SpatialAccumulator;
    let mut acc = SpatialAccumulator::new();
    for (d, f) in depths.iter().zip(frames) {
        acc.add_frame(d, &f.truth, &DepthLimits::new(None));
    }
    acc.finish().unwrap().rae
}

/// Mean relative error over the pixels where `mask` is 1.
pub fn masked_relative_error(depth: &DepthMap, truth: &DepthMap, mask: &Image<f32>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for ((&d, &g), &m) in depth.data().iter().zip(truth.data()).zip(mask.data()) {
        if m > 0.5 {
            sum += ((d - g) / g).abs() as f64;
            n += 1;
        }
    }
    assert!(n > 0, "empty mask");
    sum / n as f64
}

/// A simulated monocular estimate of frame t: a per-frame affine change of inverse depth
/// (scale ±15 %, shift ±0.02 /m) that flickers, plus 2 % per-pixel noise.
pub fn monocular(truth: &DepthMap, t: usize, seed: u64) -> DepthMap {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(7_777_777).wrapping_add(t as u64));
    let scale = 1.0 + 0.15 * gaussian(&mut rng).clamp(-2.0, 2.0);
    let shift = 0.02 * gaussian(&mut rng).clamp(-2.0, 2.0);
    truth.map(|&g| {
        let inverse = scale / g as f64 + shift;
        ((1.0 / inverse) * (1.0 + 0.02 * gaussian(&mut rng))) as f32
    })
}
