//! `tcod bench samples`: Θ training samples per second through the parallel loader, and where
//! one sample's time goes (the splat's share beside it).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_data::synth::generate::{generate, Preset, SynthOptions};
use tcod_data::synth::render::RenderSettings;
use tcod_train::bench::samples::bench_samples;
use tcod_train::samples::SampleGenerator;
use tcod_train::sources::sequence::{FrameCache, NativeSource, SequenceSource};
use tcod_train::Recipe;

use crate::commands::args::{parse_size_once_height_first, Size};

/// The stated target at 500×500 crops of 960×540 frames, with augmentation (issue 10).
const TARGET_SAMPLES_PER_S: f64 = 50.0;

#[derive(clap::Args)]
pub struct Args {
    /// Crop size WIDTHxHEIGHT. A portrait size is written width=W,height=H (this command read
    /// HEIGHTxWIDTH before).
    #[arg(long, default_value = "500x500", value_parser = parse_size_once_height_first)]
    size: Size,
    /// Frame size WIDTHxHEIGHT of the generated sequence (FlyingThings3D's is 960x540). A portrait
    /// size is written width=W,height=H (this command read HEIGHTxWIDTH before).
    #[arg(long, default_value = "960x540", value_parser = parse_size_once_height_first)]
    frame: Size,
    /// Frames of the generated sequence.
    #[arg(long, default_value_t = 12)]
    frames: usize,
    /// Time the loader on this native sequence (with gt/) instead of a generated one.
    #[arg(long)]
    sequence: Option<PathBuf>,
    /// Samples drawn through the loader.
    #[arg(long, default_value_t = 120)]
    samples: usize,
    /// Loader worker threads.
    #[arg(long, default_value_t = 2)]
    workers: usize,
    /// Decoded frames cached per sequence. 0 (the default) decodes both frames of every
    /// sample, as a shuffled epoch over a large data set mostly does.
    #[arg(long, default_value_t = 0)]
    cache_frames: usize,
    /// Print the results as JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.samples >= 1, "--samples must be at least 1");
    let (crop_height, crop_width) = (args.size.height, args.size.width);
    let scratch = tempfile::tempdir().context("cannot create a temporary folder")?;
    let sequence_dir = match &args.sequence {
        Some(dir) => dir.clone(),
        None => {
            let (height, width) = (args.frame.height, args.frame.width);
            let options = SynthOptions {
                sequences: 1,
                frames: args.frames.max(2),
                width,
                height,
                // One ray per pixel: the bench times the loader, not the renderer.
                render: RenderSettings {
                    samples_per_axis: 1,
                    ..RenderSettings::default()
                },
                ..SynthOptions::from_preset(Preset::Train)
            };
            let progress = ProgressBar::new(options.frames as u64).with_style(
                ProgressStyle::with_template("rendering the bench sequence {bar:30} {pos}/{len}")
                    .expect("valid"),
            );
            let written = generate(&options, scratch.path(), &progress)?;
            progress.finish_and_clear();
            written
                .into_iter()
                .next()
                .context("no sequence was written")?
        }
    };
    let source: Arc<dyn SequenceSource> = Arc::new(NativeSource::open(
        &sequence_dir,
        FrameCache::new(args.cache_frames),
    )?);
    let (frame_width, frame_height) = source.size();
    let mut recipe = Recipe::paper_temporal();
    recipe.crop = [crop_height, crop_width];
    let generator = Arc::new(SampleGenerator::new(
        vec![source],
        recipe.sample_settings(true),
    )?);

    let bench = bench_samples(&generator, args.samples, args.workers)?;
    let (drawn, elapsed, per_second, profiled) = (
        bench.drawn,
        bench.elapsed,
        bench.per_second(),
        bench.profiled,
    );
    let sum = bench.split;
    let ms = |d: Duration| bench.mean_ms(d);
    let total = ms(sum.total());
    let splat_share = ms(sum.splat) / total;

    if args.json {
        let report = serde_json::json!({
            "crop": [crop_height, crop_width],
            "frame": [frame_height, frame_width],
            "workers": args.workers,
            "rayon_threads": rayon::current_num_threads(),
            "cache_frames": args.cache_frames,
            "samples": drawn,
            "samples_per_s": per_second,
            "target_samples_per_s": TARGET_SAMPLES_PER_S,
            "per_sample_ms": {
                "load": ms(sum.load),
                "backproject": ms(sum.backproject),
                "splat": ms(sum.splat),
                "augment": ms(sum.augment),
                "total": total,
            },
            "splat_share": splat_share,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "Θ samples, {crop_height}×{crop_width} crops of {frame_height}×{frame_width} frames, \
             augmentation on, {} loader workers, {} rayon threads, {} cached frames",
            args.workers,
            rayon::current_num_threads(),
            args.cache_frames
        );
        println!(
            "  through the loader: {per_second:.1} samples/s ({drawn} samples in {:.2} s; target ≥ {TARGET_SAMPLES_PER_S})",
            elapsed.as_secs_f64()
        );
        println!("  one sample on one thread, mean of {profiled}: {total:.1} ms =");
        println!("    load and decode two frames  {:6.1} ms", ms(sum.load));
        println!(
            "    back-project g_(t-k)        {:6.1} ms",
            ms(sum.backproject)
        );
        println!(
            "    splat into the crop         {:6.1} ms  ({:.0} % of the sample)",
            ms(sum.splat),
            100.0 * splat_share
        );
        println!("    crop, colour, noise, scale  {:6.1} ms", ms(sum.augment));
    }
    Ok(ExitCode::SUCCESS)
}
