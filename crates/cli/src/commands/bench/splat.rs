//! `tcod bench splat`: milliseconds per call of the splat renderer (s = 1 and s = 2) and of
//! the association pass, on a random point cloud in front of the camera, as
//! `tcod_geometry::splat_bench` measures them.

use crate::commands::args::{parse_size, Size};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::process::ExitCode;
use tcod_geometry::splat_bench::{bench_splat, SplatBench, Timing};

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

/// The one-minute load average (Linux), to tell a busy machine's timings from a quiet one's.
fn load_average() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next()?.parse().ok()
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.points == 0 || args.repeats == 0 {
        bail!("--points and --repeats must be positive");
    }
    let Size { width, height } = args.size;
    let progress = if args.format == Format::Text {
        ProgressBar::new(3 * args.repeats as u64)
    } else {
        ProgressBar::hidden()
    };
    progress.set_style(
        ProgressStyle::with_template("{msg:>16} {bar:30} {pos}/{len}").expect("valid template"),
    );
    let bench = bench_splat(
        args.points,
        width,
        height,
        args.repeats,
        &|stage| progress.set_message(stage.to_string()),
        &|| progress.inc(1),
    )
    .context("benchmark camera")?;
    progress.finish_and_clear();
    let SplatBench {
        splat_s1,
        splat_s2,
        associate_s2,
        coverage_s1: coverage,
    } = bench;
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
