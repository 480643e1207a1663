//! `tcod bench splat`: milliseconds per call of the splat renderer (s = 1 and s = 2) and of
//! the association pass, on a random point cloud in front of the camera.

use crate::commands::args::{parse_size, Size};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::process::ExitCode;
use std::time::Instant;
use tcod_geometry::nalgebra::{Point3, Vector3};
use tcod_geometry::{associate, splat, Intrinsics, Pose, SplatConfig, SplatPoints};

/// The stated target of the s = 1 render of 1,000,000 points into 512×512 (issue 2).
const TARGET_S1_MS: f64 = 10.0;

#[derive(clap::Args)]
pub struct Args {
    /// Number of random points (uniform over the image, depths uniform in 1–10 m).
    #[arg(long, default_value_t = 1_000_000)]
    points: usize,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: Size,
    /// Timed calls per measurement (after one untimed warm-up call); the median is reported.
    #[arg(long, default_value_t = 15)]
    repeats: usize,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Text)]
    format: Format,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    Text,
    Json,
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

/// The one-minute load average (Linux), to tell a busy machine's timings from a quiet one's.
fn load_average() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// Milliseconds per call over the timed calls: the median is the figure; the fastest call
/// shows what the code costs when nothing else disturbs the machine.
#[derive(Clone, Copy)]
struct Timing {
    median: f64,
    fastest: f64,
}

/// Times `repeats` calls of `f`, after one warm-up call.
fn time_ms<T>(repeats: usize, progress: &ProgressBar, mut f: impl FnMut() -> T) -> Timing {
    std::hint::black_box(f());
    let mut times: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            let elapsed = start.elapsed().as_secs_f64() * 1e3;
            progress.inc(1);
            elapsed
        })
        .collect();
    times.sort_by(f64::total_cmp);
    Timing {
        median: times[times.len() / 2],
        fastest: times[0],
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.points == 0 || args.repeats == 0 {
        bail!("--points and --repeats must be positive");
    }
    let Size { width, height } = args.size;
    let focal = width.max(height) as f64;
    let intrinsics = Intrinsics::new(
        focal,
        focal,
        (width as f64 - 1.0) / 2.0,
        (height as f64 - 1.0) / 2.0,
    )
    .context("benchmark camera")?;
    // A general pose, so that the full transform is exercised.
    let pose = Pose::look_at(
        Point3::new(0.3, -0.2, -1.0),
        Point3::new(0.0, 0.0, 4.0),
        Vector3::new(0.0, -1.0, 0.0),
    );
    let cloud = random_cloud(args.points, &intrinsics, &pose, width, height);
    let points = SplatPoints::new(&cloud.positions, &cloud.colours, &cloud.confidences)
        .context("benchmark points")?;

    let progress = if args.format == Format::Text {
        ProgressBar::new(3 * args.repeats as u64)
    } else {
        ProgressBar::hidden()
    };
    progress.set_style(
        ProgressStyle::with_template("{msg:>16} {bar:30} {pos}/{len}").expect("valid template"),
    );
    let config = |supersampling| SplatConfig {
        supersampling,
        ..SplatConfig::default()
    };
    let (s1, s2) = (config(1), config(2));
    progress.set_message("splat s=1");
    let splat_s1 = time_ms(args.repeats, &progress, || {
        splat(&points, &intrinsics, &pose, width, height, &s1)
    });
    progress.set_message("splat s=2");
    let splat_s2 = time_ms(args.repeats, &progress, || {
        splat(&points, &intrinsics, &pose, width, height, &s2)
    });
    progress.set_message("associate s=2");
    let associate_s2 = time_ms(args.repeats, &progress, || {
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
    progress.finish_and_clear();

    let coverage = {
        let out = splat(&points, &intrinsics, &pose, width, height, &s1);
        out.depth.data().iter().filter(|&&z| z > 0.0).count() as f64 / (width * height) as f64
    };
    let threads = rayon::current_num_threads();
    let load = load_average();
    match args.format {
        Format::Json => {
            let report = serde_json::json!({
                "points": args.points,
                "width": width,
                "height": height,
                "threads": threads,
                "repeats": args.repeats,
                "splat_s1_ms": splat_s1.median,
                "splat_s2_ms": splat_s2.median,
                "associate_s2_ms": associate_s2.median,
                "splat_s1_fastest_ms": splat_s1.fastest,
                "splat_s2_fastest_ms": splat_s2.fastest,
                "associate_s2_fastest_ms": associate_s2.fastest,
                "target_s1_ms": TARGET_S1_MS,
                "coverage_s1": coverage,
                "load_average_1min": load,
            });
            println!("{}", serde_json::to_string_pretty(&report)?);
        }
        Format::Text => {
            println!(
                "splat benchmark: {} points into {width}x{height}, rayon threads: {threads}, median of {} calls",
                args.points, args.repeats
            );
            let verdict = if splat_s1.median <= TARGET_S1_MS {
                "meets"
            } else {
                "misses"
            };
            let line = |name: &str, timing: Timing| {
                format!(
                    "  {name:<15} {:8.2} ms  (fastest {:.2})",
                    timing.median, timing.fastest
                )
            };
            println!(
                "{}  {verdict} the {TARGET_S1_MS} ms target",
                line("splat s=1", splat_s1)
            );
            println!("{}", line("splat s=2", splat_s2));
            println!("{}", line("associate s=2", associate_s2));
            println!("  s=1 coverage    {:8.1} %", 100.0 * coverage);
            if let Some(load) = load {
                println!(
                    "  load average    {load:8.2}   (other work on the machine slows every figure)"
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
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
            let (u, v, z) = tcod_geometry::projection::project_world(&world, &k, &pose).unwrap();
            assert!(
                (-0.5..63.5).contains(&u) && (-0.5..47.5).contains(&v),
                "({u}, {v})"
            );
            assert!((1.0 - 1e-4..=10.0 + 1e-4).contains(&z));
        }
    }
}
