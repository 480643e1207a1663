//! `tcod infer`: the online fusion over one native sequence, writing the fused depth as it goes.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_data::formats::ply::{write_ply, PlyPoint};
use tcod_data::formats::rgb::write_rgb8;
use tcod_data::{DepthFormat, Sequence};
use tcod_fusion::bundle::load_bundle;
use tcod_fusion::pictures::{colourise, colourise_depth, rgb8, side_by_side, DepthRange};
use tcod_fusion::{FrameOutput, FusionConfig, GlobalPointCloud, OnlineFuser, StepTimings};

use crate::commands::model::device_arg;

#[derive(clap::Args)]
pub struct Args {
    /// Native sequence directory (sequence.json, rgb/, depth/ with the input depth estimate).
    #[arg(long)]
    input: PathBuf,
    /// Model bundle directory (manifest.json, temporal.safetensors, spatial.safetensors), from
    /// `tcod export` or `tcod model import-release`.
    #[arg(long)]
    model: PathBuf,
    /// Output directory: depth/<frame>.<ext> (a prediction folder for `tcod eval --pred`),
    /// vis/ pictures, pointcloud.ply and summary.json.
    #[arg(long)]
    output: PathBuf,
    /// Device of the networks: flex (CPU, always available), ndarray, wgpu or cuda (the last
    /// three need the cargo feature of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
    /// What to write, comma-separated: exr, npy, png16 (fused depth per frame in that format),
    /// ply (the final global point cloud), vis (pictures: RGB | input depth | output depth, and
    /// α | β | γ, one colour range per sequence).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "exr,ply")]
    save: Vec<Save>,
    /// Fusion settings (TOML, every key optional, as for `tcod export --config`); replaces the
    /// settings stored in the bundle.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the mean time per frame of each stage (splat, Θ, Φ ×2, update, …) at the end.
    #[arg(long)]
    timings: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Save {
    Exr,
    Npy,
    Png16,
    Ply,
    Vis,
}

impl Save {
    fn depth_format(self) -> Option<DepthFormat> {
        match self {
            Save::Exr => Some(DepthFormat::Exr),
            Save::Npy => Some(DepthFormat::Npy),
            Save::Png16 => Some(DepthFormat::Png16),
            Save::Ply | Save::Vis => None,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let sequence = Sequence::open(&args.input)
        .with_context(|| format!("opening the sequence {}", args.input.display()))?;
    let device = device_arg(&args.device)?;
    let bundle = load_bundle(&args.model, &device)
        .with_context(|| format!("loading the model bundle {}", args.model.display()))?;
    let config = match &args.config {
        Some(path) => FusionConfig::load(path)?,
        None => bundle.config.clone(),
    };
    let mut fuser = OnlineFuser::new(bundle.temporal, bundle.spatial, config)?;

    let formats: Vec<DepthFormat> =
        dedup(args.save.iter().filter_map(|s| s.depth_format()).collect());
    let pictures = args.save.contains(&Save::Vis);
    let depth_dir = args.output.join("depth");
    let vis_dir = args.output.join("vis");
    for (dir, wanted) in [
        (&args.output, true),
        (&depth_dir, !formats.is_empty()),
        (&vis_dir, pictures),
    ] {
        if wanted {
            fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    let range = if pictures {
        Some(sequence_depth_range(&sequence)?)
    } else {
        None
    };

    let frames = sequence.frame_count();
    let progress = ProgressBar::new(frames as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message("fusing");
    let mut timings = StepTimings::default();
    for i in 0..frames {
        let name = sequence.frame_name(i).to_string();
        let rgb = sequence.read_rgb(i)?;
        let depth = sequence.read_depth(i)?;
        let out = fuser
            .step(&rgb, &depth, sequence.pose(i), sequence.intrinsics())
            .with_context(|| format!("fusing frame {name} of {}", args.input.display()))?;
        if i > 0 {
            // The first frame renders no prior; leave it out of the per-frame means.
            timings.accumulate(&out.timings);
        }
        for format in &formats {
            let path = depth_dir.join(format!("{name}.{}", format.extension()));
            format.write(&path, &out.fused)?;
        }
        if let Some(range) = range {
            write_pictures(&vis_dir, &name, &rgb, &depth, &out, range, fuser.config())?;
        }
        progress.inc(1);
    }
    progress.finish_and_clear();

    let points = fuser.point_cloud().len();
    if args.save.contains(&Save::Ply) {
        let path = args.output.join("pointcloud.ply");
        write_ply(&path, &ply_points(fuser.point_cloud()))?;
    }
    let timed = frames.saturating_sub(1).max(1) as f64;
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3 / timed;
    let summary = serde_json::json!({
        "frames": frames,
        "point_count": points,
        "device": args.device,
        "config": fuser.config(),
        "mean_ms_per_frame": {
            "splat": ms(timings.splat), "refine": ms(timings.refine), "temporal": ms(timings.temporal),
            "spatial": ms(timings.spatial), "blend": ms(timings.blend), "update": ms(timings.update),
            "total": ms(timings.total),
        },
    });
    let summary_path = args.output.join("summary.json");
    fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .with_context(|| format!("writing {}", summary_path.display()))?;

    println!(
        "fused {frames} frames of {} into {}",
        args.input.display(),
        args.output.display()
    );
    println!("point cloud: {points} points");
    if args.timings {
        println!(
            "mean per frame (ms): splat {:.1}, refine {:.1}, temporal (Θ) {:.1}, spatial (Φ ×2) {:.1}, \
             blend {:.1}, update {:.1}, total {:.1}",
            ms(timings.splat),
            ms(timings.refine),
            ms(timings.temporal),
            ms(timings.spatial),
            ms(timings.blend),
            ms(timings.update),
            ms(timings.total)
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn dedup(mut formats: Vec<DepthFormat>) -> Vec<DepthFormat> {
    let mut seen = Vec::new();
    formats.retain(|f| {
        let new = !seen.contains(f);
        seen.push(*f);
        new
    });
    formats
}

/// One colour range for the whole sequence, from its input depths (read once more; only when
/// pictures are asked for).
fn sequence_depth_range(sequence: &Sequence) -> anyhow::Result<DepthRange> {
    let mut samples = Vec::new();
    for i in 0..sequence.frame_count() {
        samples.extend(DepthRange::sample(&sequence.read_depth(i)?, 7));
    }
    DepthRange::from_samples(samples).with_context(|| {
        format!(
            "{}: no valid input depth to picture",
            sequence.dir().display()
        )
    })
}

fn write_pictures(
    dir: &Path,
    name: &str,
    rgb: &tcod_geometry::Image<f32>,
    depth: &tcod_geometry::DepthMap,
    out: &FrameOutput,
    range: DepthRange,
    config: &FusionConfig,
) -> anyhow::Result<()> {
    let depths = side_by_side(&[
        rgb8(rgb),
        colourise_depth(depth, range),
        colourise_depth(&out.fused, range),
    ]);
    write_rgb8(dir.join(format!("{name}.png")), &depths)?;
    // β is bounded by max_w (w_p in units of ρ) or 1 (normalised); α and γ lie in [0, 1].
    let beta_max = if config.normalise_prior_confidence {
        1.0
    } else {
        config.max_confidence
    };
    let weights = side_by_side(&[
        colourise(&out.alpha, 0.0, 1.0),
        colourise(&out.beta, 0.0, beta_max),
        colourise(&out.gamma, 0.0, 1.0),
    ]);
    write_rgb8(dir.join(format!("{name}_weights.png")), &weights)?;
    Ok(())
}

fn ply_points(cloud: &GlobalPointCloud) -> Vec<PlyPoint> {
    let to_u8 = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    cloud
        .positions()
        .iter()
        .zip(cloud.colours())
        .zip(cloud.confidences())
        .map(|((&position, colour), &confidence)| PlyPoint {
            position,
            color: [to_u8(colour[0]), to_u8(colour[1]), to_u8(colour[2])],
            confidence,
        })
        .collect()
}
