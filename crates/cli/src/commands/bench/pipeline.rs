//! `tcod bench pipeline`: time per frame of the whole online fusion, stage by stage (splat,
//! refinements, Θ, Φ ×2, Eqs. 1–4, point-cloud update), on a synthetic sequence.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_fusion::bundle::load_bundle;
use tcod_fusion::{fuse_frames, FusionConfig, InputFrame, OnlineFuser, StepTimings};
use tcod_nets::{NormKind, SpatialFusionNet, TemporalFusionNet};

use crate::commands::args::{device_arg, parse_size_once_height_first, Size};

#[derive(clap::Args)]
pub struct Args {
    /// Frame size WIDTHxHEIGHT (the release evaluates ScanNet at 648x484). A portrait size is
    /// written width=W,height=H (this command read HEIGHTxWIDTH before).
    #[arg(long, default_value = "648x484", value_parser = parse_size_once_height_first)]
    size: Size,
    /// Frames to fuse; the first (no prior to render) is not timed.
    #[arg(long, default_value_t = 4)]
    frames: usize,
    /// Device of the networks: flex, ndarray, wgpu or cuda (the last three need the cargo
    /// feature of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
    /// A model bundle to time; default: randomly initialised networks (same cost).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Print the results as JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Reads one stage's time out of a step's timings.
type Stage = fn(&StepTimings) -> Duration;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        args.frames >= 2,
        "--frames must be at least 2 (the first frame is not timed)"
    );
    let Size { width, height } = args.size;
    let device = device_arg(&args.device)?;

    // The input: one synthetic sequence (evaluation scenes), rendered before any timing.
    let options = SynthOptions {
        frames: args.frames,
        width,
        height,
        sequences: 1,
        ..SynthOptions::from_preset(Preset::Eval)
    };
    let plan = plan_sequences(&options).remove(0);
    let progress = ProgressBar::new(args.frames as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message("rendering the input");
    let frames: Vec<_> = (0..args.frames)
        .map(|i| {
            let frame = synthesize_frame(&plan, &options, i);
            progress.inc(1);
            frame
        })
        .collect();
    progress.finish_and_clear();

    let (temporal, spatial, config) = match &args.model {
        Some(dir) => {
            let bundle = load_bundle(dir, &device)
                .with_context(|| format!("loading the model bundle {}", dir.display()))?;
            (bundle.temporal, bundle.spatial, bundle.config)
        }
        None => (
            TemporalFusionNet::new(NormKind::Layer, &device),
            SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &device),
            FusionConfig::default(),
        ),
    };
    let mut fuser = OnlineFuser::new(temporal, spatial, config)?;
    let intrinsics = plan.camera.intrinsics;
    let progress = ProgressBar::new(args.frames as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message("fusing");
    let run = fuse_frames(
        &mut fuser,
        frames.len(),
        |i| -> anyhow::Result<InputFrame> {
            let frame = &frames[i];
            Ok(InputFrame {
                name: frame.name.clone(),
                rgb: frame.render.rgb.map(|&v| v as f32 / 255.0),
                depth: frame.estimate.clone(),
                pose: frame.render.pose,
                intrinsics,
            })
        },
        |_, _, _, _| {
            progress.inc(1);
            Ok(())
        },
    )?;
    let (per_frame, points) = (run.timed, run.point_count);
    progress.finish_and_clear();

    let stages: [(&str, Stage); 7] = [
        ("splat", |t| t.splat),
        ("refine", |t| t.refine),
        ("temporal", |t| t.temporal),
        ("spatial_x2", |t| t.spatial),
        ("blend", |t| t.blend),
        ("update", |t| t.update),
        ("total", |t| t.total),
    ];
    let median_ms = |get: Stage| {
        let mut values: Vec<f64> = per_frame
            .iter()
            .map(|t| get(t).as_secs_f64() * 1e3)
            .collect();
        values.sort_by(f64::total_cmp);
        values[values.len() / 2]
    };
    if args.json {
        let mut stages_json = serde_json::Map::new();
        for (name, get) in stages {
            stages_json.insert(name.to_string(), median_ms(get).into());
        }
        let report = serde_json::json!({
            "height": height, "width": width, "device": args.device,
            "timed_frames": per_frame.len(), "points": points, "median_ms": stages_json,
        });
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "pipeline at {width}x{height} on {} ({} timed frames, {points} points at the end), median ms per frame:",
            args.device,
            per_frame.len()
        );
        for (name, get) in stages {
            println!("  {name:<11} {:>9.1}", median_ms(get));
        }
    }
    Ok(ExitCode::SUCCESS)
}
