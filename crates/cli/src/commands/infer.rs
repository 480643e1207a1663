//! `tcod infer`: the online fusion over one native sequence, writing the fused depth as it goes.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_data::formats::ply::{write_ply, PlyPoint};
use tcod_data::{DepthFormat, Sequence};
use tcod_fusion::bundle::load_bundle;
use tcod_fusion::{fuse_frames, FusionConfig, GlobalPointCloud, InputFrame, OnlineFuser};
use tcod_pictures::panels::{write_frame_pictures, FusedMaps};
use tcod_pictures::video::{mp4_beside, ComparisonVideo, COMPARISON_FILE, FUSED_LABEL};

use crate::commands::args::{device_arg, require_memory};
use crate::commands::output::{refuse_aliasing, StagedOutput};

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
    /// ply (the final global point cloud), vis (labelled pictures per frame in vis/: RGB | input
    /// depth | prior | fused depth (| ground truth), and α | β | γ, with colour bars; one depth
    /// scale per sequence), video (comparison.png: an animated PNG, open it in a web browser,
    /// of RGB | input depth | fused depth (| ground truth) over the whole sequence, each frame
    /// captioned with its number and OPW; also comparison.mp4 when `ffmpeg` is on PATH).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "exr,ply")]
    save: Vec<Save>,
    /// Fusion settings (TOML, every key optional, as for `tcod export --config`); replaces the
    /// settings stored in the bundle.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the mean time per frame of each stage (splat, Θ, Φ ×2, update, …) at the end.
    #[arg(long)]
    timings: bool,
    /// Replace an existing --output folder (it is only replaced once the run has succeeded).
    #[arg(long)]
    force: bool,
}

/// Float planes of the frame size that fusion holds at its peak: the networks' widest
/// activations (the estimate `tcod model summary` checks too) and the few frames the fuser keeps
/// (prior, previous output, α, β, γ, colour).
const FUSION_PLANES: u64 = 256 + 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Save {
    Exr,
    Npy,
    Png16,
    Ply,
    Vis,
    Video,
}

impl Save {
    fn depth_format(self) -> Option<DepthFormat> {
        match self {
            Save::Exr => Some(DepthFormat::Exr),
            Save::Npy => Some(DepthFormat::Npy),
            Save::Png16 => Some(DepthFormat::Png16),
            Save::Ply | Save::Vis | Save::Video => None,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // The output never lands in an input, and an earlier run is only replaced on request.
    refuse_aliasing(
        &args.output,
        "--output",
        &[("--input", &args.input), ("--model", &args.model)],
    )?;
    if let Some(config) = &args.config {
        refuse_aliasing(&args.output, "--output", &[("--config", config)])?;
    }
    let sequence = Sequence::open(&args.input)
        .with_context(|| format!("opening the sequence {}", args.input.display()))?;
    // The size sequence.json states sizes every allocation of the run: checked before any
    // frame is read.
    let (width, height) = sequence.size();
    require_memory(
        &format!(
            "fusing the {width}x{height} frames of {}",
            args.input.display()
        ),
        (width as u64)
            .saturating_mul(height as u64)
            .saturating_mul(4 * FUSION_PLANES),
    )?;
    // Every frame is checked before the first is fused: a bad frame 90 fails in seconds, not
    // after 89 frames of work.
    sequence
        .verify()
        .with_context(|| format!("checking the frames of {}", args.input.display()))?;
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
    let comparison = args.save.contains(&Save::Video);
    // Results go to a temporary folder beside --output, moved into place once all is written.
    let staged = StagedOutput::begin(&args.output, "--output", args.force)?;
    let output_dir = staged.dir().to_path_buf();
    let depth_dir = output_dir.join("depth");
    let vis_dir = output_dir.join("vis");
    for (dir, wanted) in [
        (&output_dir, true),
        (&depth_dir, !formats.is_empty()),
        (&vis_dir, pictures),
    ] {
        if wanted {
            fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    let range = if pictures || comparison {
        Some(tcod_pictures::video::sequence_depth_range(&sequence)?)
    } else {
        None
    };
    let mut video = match range.filter(|_| comparison) {
        Some(range) => Some(ComparisonVideo::for_sequence(
            &output_dir.join(COMPARISON_FILE),
            &sequence,
            range,
            FUSED_LABEL,
        )?),
        None => None,
    };

    let frames = sequence.frame_count();
    let progress = ProgressBar::new(frames as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message("fusing");
    let run = fuse_frames(
        &mut fuser,
        frames,
        |i| sequence_frame(&sequence, i),
        |i, frame, out, fuser| -> anyhow::Result<()> {
            check_finite_output(&out.fused, &frame.name, &args.input)?;
            for format in &formats {
                let path = depth_dir.join(format!("{}.{}", frame.name, format.extension()));
                format.write(&path, &out.fused)?;
            }
            if let Some(range) = range.filter(|_| pictures) {
                let truth = sequence.read_gt(i)?;
                let fused = FusedMaps {
                    prior: &out.prior_depth,
                    fused: &out.fused,
                    alpha: &out.alpha,
                    beta: &out.beta,
                    gamma: &out.gamma,
                };
                write_frame_pictures(
                    &vis_dir,
                    &frame.name,
                    (i, frames),
                    &frame.rgb,
                    &frame.depth,
                    fused,
                    truth.as_ref(),
                    range,
                    fuser.config().beta_bound(),
                )?;
            }
            if let Some(video) = &mut video {
                video.push_sequence_frame(&sequence, i, &frame.rgb, &frame.depth, &out.fused)?;
            }
            progress.inc(1);
            Ok(())
        },
    )
    .with_context(|| format!("fusing {}", args.input.display()))?;
    let timings = run.total();
    progress.finish_and_clear();
    let video = video.map(ComparisonVideo::finish).transpose()?;

    let points = fuser.point_cloud().len();
    if args.save.contains(&Save::Ply) {
        let path = output_dir.join("pointcloud.ply");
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
    let summary_path = output_dir.join("summary.json");
    fs::write(
        &summary_path,
        serde_json::to_string_pretty(&summary)? + "\n",
    )
    .with_context(|| format!("writing {}", summary_path.display()))?;
    staged.commit()?;

    println!(
        "fused {frames} frames of {} into {}",
        args.input.display(),
        args.output.display()
    );
    println!("point cloud: {points} points");
    if let Some(video) = &video {
        let shown = args.output.join(COMPARISON_FILE);
        println!(
            "animated comparison (open in a web browser): {}",
            shown.display()
        );
        if video.mp4.is_some() {
            println!("  and as MP4: {}", mp4_beside(&shown).display());
        }
    }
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

/// Frame `index` of a native sequence as the fuser takes it.
fn sequence_frame(sequence: &Sequence, index: usize) -> anyhow::Result<InputFrame> {
    Ok(InputFrame {
        name: sequence.frame_name(index).to_string(),
        rgb: sequence.read_rgb(index)?,
        depth: sequence.read_depth(index)?,
        pose: *sequence.pose(index),
        intrinsics: *sequence.intrinsics(),
    })
}

/// Refuses to write a fused frame holding NaN or infinity (a depth map must hold depths or 0
/// for "none"; inf would pass silently into every later consumer).
fn check_finite_output(
    fused: &tcod_geometry::DepthMap,
    name: &str,
    input: &Path,
) -> anyhow::Result<()> {
    let bad = fused.data().iter().filter(|v| !v.is_finite()).count();
    if bad > 0 {
        anyhow::bail!(
            "frame {name} of {}: the fused depth has {bad} non-finite pixels (NaN or infinity); \
             the input depth of this frame is likely out of range (depth is metres, 0 = invalid)",
            input.display()
        );
    }
    Ok(())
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
