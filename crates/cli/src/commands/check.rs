//! `tcod check`: validates a native sequence and measures how well its static scene reprojects.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use tcod_data::check::units::CameraHypothesis;
use tcod_data::check::{
    check_sequence_with_progress, CheckOptions, CheckReport, Interpolation, PoseHypothesis,
};
use tcod_data::Sequence;

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum OutputFormat {
    /// A human-readable summary.
    Text,
    /// One JSON object with the keys frames, width, height, median_reprojection_error (null when
    /// nothing could be compared) and warnings, plus the details of the check.
    Json,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum InterpolationArg {
    /// Depth of the nearest pixel.
    Nearest,
    /// Bilinear depth over the 2×2 neighbours (all four valid).
    Bilinear,
}

const EXIT_STATUS: &str =
    "Exit status: 0 when the sequence is valid and there are no warnings, 3 when \
    it is valid but there are warnings (large reprojection error, likely wrong pose convention, \
    little overlap, sparse depth), 1 when it cannot be read (missing or malformed files, wrong \
    image sizes, invalid poses) or an argument is out of range, 2 on a usage error (unknown \
    option, missing argument).";

const METHOD: &str = "Method: reads SEQ/sequence.json, checks that every frame file exists and has \
    the size it states, then back-projects the static pixels of each frame (ground-truth depth when \
    gt/ exists, else the input depth; pixels marked in dynamic/ left out), moves them into a later \
    frame with the poses and reports the median relative depth error |z - d| / d there. Each frame \
    is paired with the farthest later frame (up to --max-gap) that still sees --min-overlap of its \
    points, so a wrong pose convention shows even when the camera moves slowly. The poses are also \
    tried inverted and in OpenGL axes, the depth as millimetres and centimetres, the focal length \
    doubled and halved; a warning names the reading that fits much better. Frame pairs far worse \
    than the rest are named. With gt/, the median ratio of input depth to ground truth is reported \
    per frame, and frames at another scale are named. When \
    flow/ exists and the poses pass, the stored flow is compared with the rigid flow of the static \
    scene (a backward or mis-scaled flow gets a warning).";

/// Arguments of `tcod check`.
#[derive(clap::Args)]
#[command(after_help = EXIT_STATUS, after_long_help = format!("{METHOD}\n\n{EXIT_STATUS}"))]
pub struct Args {
    /// The sequence folder (holding sequence.json, rgb/, depth/ and optionally gt/, flow/, dynamic/).
    pub seq: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: OutputFormat,
    /// Largest frame gap to compare over.
    #[arg(long, default_value_t = 30)]
    pub max_gap: usize,
    /// Fraction of a frame's points that must land in the later frame for a gap to be used.
    #[arg(long, default_value_t = 0.5)]
    pub min_overlap: f64,
    /// Most source frames to compare (spread evenly over the sequence).
    #[arg(long, default_value_t = 64)]
    pub max_pairs: usize,
    /// Median relative error above which to warn (default: 0.02 on ground truth, 0.05 on input depth).
    #[arg(long)]
    pub max_error: Option<f64>,
    /// How the later frame's depth is sampled at a projected point.
    #[arg(long, value_enum, default_value = "bilinear")]
    pub interpolation: InterpolationArg,
}

/// The smallest frame side `tcod infer` fuses (the fuser refuses smaller frames).
const MIN_FUSED_SIDE: usize = 2;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(limit) = args.max_error {
        anyhow::ensure!(
            limit.is_finite() && limit > 0.0,
            "--max-error must be a positive fraction (0.02 = 2 %), got {limit}"
        );
    }
    anyhow::ensure!(
        args.min_overlap.is_finite() && (0.0..=1.0).contains(&args.min_overlap),
        "--min-overlap must be a fraction between 0 and 1, got {}",
        args.min_overlap
    );
    anyhow::ensure!(args.max_gap >= 1, "--max-gap must be at least 1");
    anyhow::ensure!(args.max_pairs >= 1, "--max-pairs must be at least 1");
    let seq = Sequence::open(&args.seq)
        .with_context(|| format!("cannot open sequence {}", args.seq.display()))?;
    // The online fusion (`tcod infer`) needs two pixels per side; a sequence it cannot fuse is
    // not valid.
    anyhow::ensure!(
        seq.width() >= MIN_FUSED_SIDE && seq.height() >= MIN_FUSED_SIDE,
        "{}: frames of {}x{} pixels are too small: the fusion needs at least {MIN_FUSED_SIDE} \
         pixels per side",
        args.seq.display(),
        seq.width(),
        seq.height()
    );
    let options = CheckOptions {
        max_gap: args.max_gap,
        min_overlap: args.min_overlap,
        max_pairs: args.max_pairs,
        max_error: args.max_error,
        interpolation: match args.interpolation {
            InterpolationArg::Nearest => Interpolation::Nearest,
            InterpolationArg::Bilinear => Interpolation::Bilinear,
        },
        ..CheckOptions::default()
    };
    let progress = ProgressBar::new(0).with_message("checking frames, then frame pairs");
    progress.set_style(
        ProgressStyle::with_template("{msg} {bar:30} {pos}/{len}")
            .expect("the progress template is valid"),
    );
    let report = check_sequence_with_progress(&seq, &options, &progress)
        .with_context(|| format!("cannot check sequence {}", args.seq.display()))?;
    progress.finish_and_clear();
    match args.format {
        OutputFormat::Json => println!("{}", serde_json::to_string_pretty(&report)?),
        OutputFormat::Text => print_summary(&args.seq, &report),
    }
    Ok(if report.warnings.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(crate::EXIT_WARNINGS)
    })
}

fn percent(error: Option<f64>) -> String {
    error.map_or("n/a".to_string(), |e| format!("{:.3}%", e * 100.0))
}

fn print_summary(dir: &std::path::Path, report: &CheckReport) {
    let yes_no = |b: bool| if b { "yes" } else { "no" };
    println!("sequence    {}", dir.display());
    println!(
        "frames      {} of {}x{}, depth as .{}",
        report.frames, report.width, report.height, report.depth_format
    );
    println!(
        "optional    gt: {}, flow: {}, dynamic: {}",
        yes_no(report.has_gt),
        yes_no(report.has_flow),
        yes_no(report.has_dynamic)
    );
    let gaps: Vec<usize> = report.pairs.iter().map(|p| p.target - p.source).collect();
    let gap_range = match (gaps.iter().min(), gaps.iter().max()) {
        (Some(lo), Some(hi)) if lo == hi => format!("gap {lo}"),
        (Some(lo), Some(hi)) => format!("gaps {lo}-{hi}"),
        _ => "no pairs".to_string(),
    };
    println!(
        "compared    {} frame pairs ({gap_range}), {} points, depth source: {}",
        report.pairs_used, report.points_compared, report.depth_source
    );
    println!(
        "error       median relative reprojection error {}",
        percent(report.median_reprojection_error)
    );
    let others: Vec<String> = report.hypotheses[1..]
        .iter()
        .map(|h| {
            let name = match h.hypothesis {
                PoseHypothesis::AsStored => "as stored",
                PoseHypothesis::CameraToWorld => "inverted",
                PoseHypothesis::OpenGlWorldToCamera => "OpenGL axes",
                PoseHypothesis::OpenGlCameraToWorld => "inverted + OpenGL axes",
            };
            format!("{name} {}", percent(h.median_reprojection_error))
        })
        .collect();
    println!("            (poses read {})", others.join(", "));
    let cameras: Vec<String> = report
        .camera_hypotheses
        .iter()
        .map(|h| {
            let name = match h.hypothesis {
                CameraHypothesis::DepthInMillimetres => "depth in mm",
                CameraHypothesis::DepthInCentimetres => "depth in cm",
                CameraHypothesis::FocalTwice => "focal ×2",
                CameraHypothesis::FocalHalf => "focal ×0.5",
            };
            format!("{name} {}", percent(h.median_reprojection_error))
        })
        .collect();
    println!("            ({})", cameras.join(", "));
    if let Some(ratio) = &report.ground_truth_ratio {
        println!(
            "depth/gt    median ratio {} over {} frames{}",
            ratio
                .median_ratio
                .map_or("n/a".to_string(), |r| format!("{r:.4}")),
            ratio.frame_ratios.len(),
            if ratio.outlier_frames.is_empty() {
                String::new()
            } else {
                format!("; outlying frames: {}", ratio.outlier_frames.join(", "))
            }
        );
    }
    if let Some(flow) = &report.flow {
        let px = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.3} px"));
        println!(
            "flow        median endpoint error {} against the rigid motion ({} median) over {} frames",
            px(flow.median_endpoint_error),
            px(flow.median_rigid_motion),
            flow.frames_compared
        );
    }
    if report.warnings.is_empty() {
        println!("warnings    none");
    } else {
        for (i, warning) in report.warnings.iter().enumerate() {
            println!(
                "{}{warning}",
                if i == 0 {
                    "warnings    "
                } else {
                    "            "
                }
            );
        }
    }
}
