//! `tcod bench stereo`: the semi-global matcher's time per pair (median of repeats) on a
//! generated textured pair with exact disparity (640×480, 128 disparities by default) or on a
//! given pair, with the accuracy on the generated one.

use crate::commands::stereo::{match_files, MatcherArgs};
use anyhow::{bail, Context};
use std::path::PathBuf;
use std::process::ExitCode;
use tcod_data::formats::npy::write_npy;
use tcod_data::formats::rgb::{read_rgb8, write_rgb8};
use tcod_stereo::synthetic::{benchmark_spec, textured_pair};
use tcod_stereo::timing::time_runs;
use tcod_stereo::{Isa, Matcher};

#[derive(clap::Args)]
pub struct Args {
    /// Left image of a pair to time instead of the generated one (with --right).
    #[arg(long, requires = "right")]
    left: Option<PathBuf>,
    /// Right image of that pair.
    #[arg(long, requires = "left")]
    right: Option<PathBuf>,
    /// Size of the generated pair, WIDTHxHEIGHT.
    #[arg(long, default_value = "640x480", value_parser = crate::commands::args::parse_size)]
    size: crate::commands::args::Size,
    #[command(flatten)]
    matcher: MatcherArgs,
    /// Timed runs after one untimed warm-up; the median is reported.
    #[arg(long, default_value_t = 7)]
    repeats: usize,
    /// Print only {"ms": <median>} as JSON.
    #[arg(long)]
    json: bool,
    /// Also write the generated pair to DIR (left.png, right.png as gray, truth.npy in pixels)
    /// for other matchers to run on (crates/stereo/bench/opencv_sgbm.py).
    #[arg(long, value_name = "DIR")]
    save_pair: Option<PathBuf>,
}

/// Disparities of the generated pair unless --max-disparity says otherwise.
const DEFAULT_DISPARITIES: usize = 128;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    let config = args.matcher.config(DEFAULT_DISPARITIES)?;
    let (left_path, right_path, left, right, truth) = match (&args.left, &args.right) {
        (Some(l), Some(r)) => {
            let left = read_rgb8(l).with_context(|| format!("--left {}", l.display()))?;
            let right = read_rgb8(r).with_context(|| format!("--right {}", r.display()))?;
            (l.clone(), r.clone(), left, right, None)
        }
        _ => {
            let pair = textured_pair(&benchmark_spec(args.size.width, args.size.height));
            let gray_to_rgb = |gray: &tcod_geometry::Image<u8>| {
                tcod_geometry::Image::from_fn(gray.width(), gray.height(), 3, |x, y, _| {
                    gray.get(x, y, 0)
                })
            };
            let (left, right) = (gray_to_rgb(&pair.left), gray_to_rgb(&pair.right));
            if let Some(dir) = &args.save_pair {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("--save-pair {}", dir.display()))?;
                write_rgb8(dir.join("left.png"), &left)?;
                write_rgb8(dir.join("right.png"), &right)?;
                write_npy(dir.join("truth.npy"), &pair.truth)?;
            }
            let name = PathBuf::from("generated");
            (name.clone(), name, left, right, Some(pair))
        }
    };
    let mut matcher = Matcher::new(config.clone());
    let (disparity, times) = time_runs(args.repeats, || {
        match_files(&mut matcher, &left_path, &right_path, &left, &right)
    })?;
    let median = times.median_ms();
    if args.json {
        println!("{}", serde_json::json!({ "ms": median }));
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "stereo {}x{}, {} disparities, {:?} paths, census {:?}, {} threads, {}: median {:.1} ms \
         (min {:.1}, max {:.1}, {} runs)",
        left.width(),
        left.height(),
        config.max_disparity,
        config.paths,
        config.census,
        rayon::current_num_threads(),
        Isa::detect().name(),
        median,
        times.min_ms(),
        times.max_ms(),
        times.sorted_ms.len()
    );
    if let Some(pair) = truth {
        let width = pair.truth.width();
        let visible: Vec<bool> = pair
            .occluded
            .iter()
            .enumerate()
            .map(|(i, &hidden)| !hidden && (i % width) as f32 >= pair.truth.data()[i])
            .collect();
        let all = tcod_stereo::score(&disparity, &pair.truth, 2.0, None);
        let shown = tcod_stereo::score(&disparity, &pair.truth, 2.0, Some(&visible));
        println!(
            "  accuracy: bad-2 {:.2} % of all pixels, {:.2} % of pixels visible in both views; \
             mean |error| {:.3} px; {:.1} % valid",
            100.0 * all.bad,
            100.0 * shown.bad,
            all.mean_abs_error,
            100.0 * all.density
        );
    }
    Ok(ExitCode::SUCCESS)
}
