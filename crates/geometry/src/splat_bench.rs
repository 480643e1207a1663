//! The speed of the splat renderer and the association pass, for `tcod bench splat`: a random
//! point cloud in front of a general camera (uniform over the image, depths uniform in
//! 1–10 m, the same for every run), the s = 1 and s = 2 renders and the s = 2 association, each
//! the median of timed calls after a warm-up call.

use std::time::Instant;

use nalgebra::{Point3, Vector3};

use crate::association::associate;
use crate::camera::{CameraError, Intrinsics, Pose};
use crate::splat::{splat, SplatConfig, SplatPoints};

/// What [`bench_splat`] measured.
#[derive(Clone, Copy, Debug)]
pub struct SplatBench {
    /// The s = 1 render (the prior).
    pub splat_s1: Timing,
    /// The s = 2 render (matching).
    pub splat_s2: Timing,
    /// The s = 2 association of every point with its pixel.
    pub associate_s2: Timing,
    /// Share of the pixels the s = 1 render covers.
    pub coverage_s1: f64,
}

/// Times the renders and the association of `points` random points into `width × height`,
/// `repeats` calls each; `on_stage` is told each stage's name before it runs, `on_call` is
/// called after each timed call (a progress bar).
pub fn bench_splat(
    points: usize,
    width: usize,
    height: usize,
    repeats: usize,
    on_stage: &dyn Fn(&str),
    on_call: &dyn Fn(),
) -> Result<SplatBench, CameraError> {
    let focal = width.max(height) as f64;
    let intrinsics = Intrinsics::new(
        focal,
        focal,
        (width as f64 - 1.0) / 2.0,
        (height as f64 - 1.0) / 2.0,
    )?;
    // A general pose, so that the full transform is exercised.
    let pose = Pose::look_at(
        Point3::new(0.3, -0.2, -1.0),
        Point3::new(0.0, 0.0, 4.0),
        Vector3::new(0.0, -1.0, 0.0),
    );
    let cloud = random_cloud(points, &intrinsics, &pose, width, height);
    let points = SplatPoints::new(&cloud.positions, &cloud.colours, &cloud.confidences)
        .expect("the random cloud's three arrays have one length");
    let config = |supersampling| SplatConfig {
        supersampling,
        ..SplatConfig::default()
    };
    let (s1, s2) = (config(1), config(2));
    on_stage("splat s=1");
    let splat_s1 = time_ms(repeats, on_call, || {
        splat(&points, &intrinsics, &pose, width, height, &s1)
    });
    on_stage("splat s=2");
    let splat_s2 = time_ms(repeats, on_call, || {
        splat(&points, &intrinsics, &pose, width, height, &s2)
    });
    on_stage("associate s=2");
    let associate_s2 = time_ms(repeats, on_call, || {
        associate(
            &cloud.positions,
            &intrinsics,
            &pose,
            width,
            height,
            2,
            s2.z_near,
            s2.z_far,
        )
    });
    let out = splat(&points, &intrinsics, &pose, width, height, &s1);
    let covered = out.depth.data().iter().filter(|&&z| z > 0.0).count();
    Ok(SplatBench {
        splat_s1,
        splat_s2,
        associate_s2,
        coverage_s1: covered as f64 / (width * height) as f64,
    })
}

/// SplitMix64: a tiny deterministic generator, so the benchmark needs no extra dependency.
struct SplitMix(u64);

impl SplitMix {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Owned random points.
struct Cloud {
    positions: Vec<[f32; 3]>,
    colours: Vec<[f32; 3]>,
    confidences: Vec<f32>,
}

fn random_cloud(
    count: usize,
    intrinsics: &Intrinsics,
    pose: &Pose,
    width: usize,
    height: usize,
) -> Cloud {
    let mut rng = SplitMix(0x7C0D);
    let mut cloud = Cloud {
        positions: Vec::with_capacity(count),
        colours: Vec::with_capacity(count),
        confidences: Vec::with_capacity(count),
    };
    for _ in 0..count {
        let u = rng.next_f32() as f64 * width as f64 - 0.5;
        let v = rng.next_f32() as f64 * height as f64 - 0.5;
        let z = 1.0 + 9.0 * rng.next_f32() as f64;
        let world = pose.camera_to_world_point(&intrinsics.unproject(u, v, z));
        cloud
            .positions
            .push([world.x as f32, world.y as f32, world.z as f32]);
        cloud
            .colours
            .push([rng.next_f32(), rng.next_f32(), rng.next_f32()]);
        cloud.confidences.push(0.1 + 4.9 * rng.next_f32());
    }
    cloud
}

/// Milliseconds per call over the timed calls: the median is the figure; the fastest call
/// shows what the code costs when nothing else disturbs the machine.
#[derive(Clone, Copy, Debug)]
pub struct Timing {
    /// The median call, ms.
    pub median: f64,
    /// The fastest call, ms.
    pub fastest: f64,
}

/// Times `repeats` calls of `f`, after one warm-up call.
fn time_ms<T>(repeats: usize, on_call: &dyn Fn(), mut f: impl FnMut() -> T) -> Timing {
    std::hint::black_box(f());
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            let elapsed = start.elapsed().as_secs_f64() * 1e3;
            on_call();
            elapsed
        })
        .collect();
    times.sort_by(f64::total_cmp);
    Timing {
        median: times[times.len() / 2],
        fastest: times[0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_points_land_in_front_of_the_camera_and_inside_the_image() {
        let k = Intrinsics::new(64.0, 64.0, 31.5, 23.5).unwrap();
        let pose = Pose::look_at(
            Point3::new(0.0, 0.0, -1.0),
            Point3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let cloud = random_cloud(500, &k, &pose, 64, 48);
        for p in &cloud.positions {
            let world = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (u, v, z) = crate::projection::project_world(&world, &k, &pose).unwrap();
            assert!(
                (-0.5..63.5).contains(&u) && (-0.5..47.5).contains(&v),
                "({u}, {v})"
            );
            assert!((1.0 - 1e-4..=10.0 + 1e-4).contains(&z));
        }
    }
}
