//! `tcod eval`: score depth predictions of a native sequence with the paper's metrics.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use tcod_metrics::align::{align_to_truth, Alignment};
use tcod_metrics::epi::EpiSlices;
use tcod_metrics::evaluate::{evaluate, EvalOptions};
use tcod_metrics::frames::FrameSource;
use tcod_metrics::masks::DepthLimits;
use tcod_metrics::source::{Prediction, SequenceFrames};
use tcod_metrics::table::{format_csv, format_json, format_table, NamedReport};
use tcod_pictures::epi::epi_picture;
use tcod_pictures::video::write_prediction_comparison;
use tcod_pictures::write_png;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Aligned columns for people.
    Table,
    /// The report object (a list of named reports with --compare).
    Json,
    /// One header line and one line per prediction.
    Csv,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlignArg {
    /// Score the depth as it is (stereo and fused output).
    None,
    /// Per-frame least-squares scale in inverse depth.
    Scale,
    /// Per-frame least-squares scale and shift in inverse depth (monocular predictions).
    ScaleShift,
}

impl From<AlignArg> for Alignment {
    fn from(arg: AlignArg) -> Self {
        match arg {
            AlignArg::None => Alignment::None,
            AlignArg::Scale => Alignment::Scale,
            AlignArg::ScaleShift => Alignment::ScaleShift,
        }
    }
}

/// Scores depth predictions against a sequence's ground truth: OPW, SC, RTC, TCM, TCC, SD(L1),
/// RAE, RMS, RMS(log) and δ1–3 (paper §4.4). OPW and RTC warp along the sequence's flow/ when
/// it has one, else along TV-L1 flow of the colour frames; TCM uses TV-L1 between depth maps.
#[derive(clap::Args)]
pub struct Args {
    /// Native sequence folder (sequence.json, rgb/, depth/, gt/, optional flow/).
    #[arg(long)]
    sequence: PathBuf,
    /// Prediction folder holding `<frame name>.exr|npy|png` (DIR or DIR/depth, as `tcod infer`
    /// writes it); a folder with several formats is scored in its most precise (npy, exr, then
    /// png), named in the report. Default: the sequence's own depth/, the input estimate.
    #[arg(long)]
    pred: Option<PathBuf>,
    /// Per-frame alignment of predictions to the ground truth before scoring.
    #[arg(long, value_enum, default_value_t = AlignArg::None)]
    align: AlignArg,
    /// Ignore pixels whose ground truth is deeper than this many metres (Sintel evaluations
    /// use 30); far predictions are still scored.
    #[arg(long)]
    max_depth: Option<f32>,
    /// The Sintel evaluation mask of the paper: ground truth no deeper than 30 m, and (as in
    /// every evaluation) correspondences no longer than 250 px. The same as --max-depth 30.
    #[arg(long, conflicts_with = "max_depth")]
    sintel: bool,
    /// Output format, written to standard output.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Further prediction folders, scored side by side after the first (--pred, or the input
    /// estimate) with each metric's percentage change against it.
    #[arg(long, num_args = 1..)]
    compare: Vec<PathBuf>,
    /// Image row of the EPI picture (x–t slices of input, output and ground truth).
    #[arg(long, requires = "epi_out")]
    epi_row: Option<usize>,
    /// Where to write the EPI picture (PNG). Its output panel is --pred (else the first
    /// --compare folder), after alignment.
    #[arg(long, requires = "epi_row")]
    epi_out: Option<PathBuf>,
    /// Also write the report as JSON to this file (whatever --format prints).
    #[arg(long)]
    json_out: Option<PathBuf>,
    /// Height in pixels of one frame in the EPI picture.
    #[arg(long, default_value_t = 4)]
    epi_rows_per_frame: usize,
    /// Write an animated side-by-side comparison here (animated PNG: open it in a web
    /// browser): RGB | input depth | the output of the EPI picture (--pred, else the first
    /// --compare folder, after alignment) | ground truth over the whole sequence, one depth
    /// colour scale, each frame captioned with its number and OPW. An MP4 is written beside it
    /// (same name, .mp4) when `ffmpeg` is on PATH.
    #[arg(long)]
    video: Option<PathBuf>,
}

/// The most picture rows one frame may take in the EPI picture.
const MAX_EPI_ROWS_PER_FRAME: usize = 64;

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        (1..=MAX_EPI_ROWS_PER_FRAME).contains(&args.epi_rows_per_frame),
        "--epi-rows-per-frame must be between 1 and {MAX_EPI_ROWS_PER_FRAME}, got {}",
        args.epi_rows_per_frame
    );
    // The animation is a PNG and its MP4 goes beside it: a path ending in .mp4 would be both.
    if let Some(video) = &args.video {
        anyhow::ensure!(
            video
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("png")),
            "--video {} must end in .png (an animated PNG; the MP4 is written beside it)",
            video.display()
        );
    }
    // Outputs are checked before the (long) scoring: never an input, and their folder exists.
    for (name, output) in [
        ("--json-out", &args.json_out),
        ("--epi-out", &args.epi_out),
        ("--video", &args.video),
    ] {
        if let Some(output) = output {
            let mut inputs = vec![("--sequence", args.sequence.as_path())];
            inputs.extend(args.pred.as_deref().map(|p| ("--pred", p)));
            inputs.extend(args.compare.iter().map(|p| ("--compare", p.as_path())));
            crate::commands::output::refuse_aliasing(output, name, &inputs)?;
            let parent = output
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(std::path::Path::new("."));
            anyhow::ensure!(
                parent.is_dir(),
                "{name} {}: the folder {} does not exist",
                output.display(),
                parent.display()
            );
            anyhow::ensure!(
                !output.is_dir(),
                "{name} {} is a folder; give a file name",
                output.display()
            );
        }
    }
    if let Some(row) = args.epi_row {
        let sequence = tcod_data::Sequence::open(&args.sequence)
            .with_context(|| format!("opening {}", args.sequence.display()))?;
        anyhow::ensure!(
            row < sequence.height(),
            "--epi-row {row} is outside the {}-row frames of {}",
            sequence.height(),
            args.sequence.display()
        );
    }
    if let Some(limit) = args.max_depth {
        anyhow::ensure!(
            limit.is_finite() && limit > 0.0,
            "--max-depth must be a positive number of metres, got {limit}"
        );
    }
    let options = EvalOptions {
        alignment: args.align.into(),
        limits: if args.sintel {
            DepthLimits::sintel()
        } else {
            DepthLimits::new(args.max_depth)
        },
        ..EvalOptions::default()
    };
    let first = args
        .pred
        .clone()
        .map_or(Prediction::Input, Prediction::Folder);
    let predictions: Vec<Prediction> = std::iter::once(first)
        .chain(args.compare.iter().cloned().map(Prediction::Folder))
        .collect();
    let mut reports = Vec::with_capacity(predictions.len());
    for prediction in &predictions {
        let source =
            SequenceFrames::open(&args.sequence, prediction.clone()).with_context(|| {
                format!(
                    "opening {} with prediction {}",
                    args.sequence.display(),
                    prediction.describe()
                )
            })?;
        // The source's name says which format a folder of several formats is scored in.
        let name = source.describe();
        let progress = progress_bar(source.frame_count() as u64, &name);
        let report = evaluate(&source, &options, &mut |done, _| {
            progress.set_position(done as u64)
        })
        .with_context(|| format!("scoring {name} on {}", args.sequence.display()))?;
        progress.finish_and_clear();
        if !report.skipped_frames.is_empty() {
            eprintln!(
                "warning: {name}: {} of {} frames have no valid predicted pixel where the ground \
                 truth is valid and are left out of the spatial metrics: {}",
                report.skipped_frames.len(),
                report.frames,
                report.skipped_frames.join(", ")
            );
        }
        reports.push(NamedReport { name, report });
    }
    if let (Some(row), Some(out)) = (args.epi_row, &args.epi_out) {
        // The output panel shows --pred, else the first --compare folder, else the input.
        let shown = predictions
            .get(1)
            .filter(|_| args.pred.is_none())
            .unwrap_or(&predictions[0]);
        write_epi(&args, shown, row, out, &options)?;
        eprintln!("EPI picture of row {row} written to {}", out.display());
    }
    if let Some(out) = &args.video {
        let shown = predictions
            .get(1)
            .filter(|_| args.pred.is_none())
            .unwrap_or(&predictions[0]);
        write_video(&args, shown, out, &options)?;
    }
    if let Some(path) = &args.json_out {
        let json = format_json(&reports).context("serialising the report")? + "\n";
        std::fs::write(path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    let text = match args.format {
        Format::Table => format_table(&reports),
        Format::Json => format_json(&reports).context("serialising the report")? + "\n",
        Format::Csv => format_csv(&reports),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}

fn progress_bar(frames: u64, what: &str) -> ProgressBar {
    let progress = ProgressBar::new(frames);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message(format!("eval {what}"));
    progress
}

/// The EPI picture of `row`: input depth, the (aligned) prediction and the ground truth.
fn write_epi(
    args: &Args,
    prediction: &Prediction,
    row: usize,
    out: &std::path::Path,
    options: &EvalOptions,
) -> anyhow::Result<()> {
    let source = SequenceFrames::open(&args.sequence, prediction.clone())
        .with_context(|| format!("opening {}", args.sequence.display()))?;
    let mut slices = EpiSlices::new(row);
    for index in 0..source.frame_count() {
        let input = source.read_input_depth(index)?;
        let truth = source.read_truth(index)?;
        let predicted = source.read_prediction(index)?;
        let (output, _) = align_to_truth(&predicted, &truth, options.alignment, &options.limits)
            .with_context(|| format!("aligning frame {index} for the EPI picture"))?;
        slices
            .push(&input, &output, &truth)
            .context("collecting the EPI slices")?;
    }
    let (picture, _) = epi_picture(
        &slices,
        args.epi_rows_per_frame,
        &output_label(prediction, options),
    )
    .context("rendering the EPI picture")?;
    write_png(out, &picture)?;
    Ok(())
}

/// The caption of a prediction's panel in the pictures: its folder's name (`fused/depth` for
/// what `tcod infer` writes), and whether it was aligned.
fn output_label(prediction: &Prediction, options: &EvalOptions) -> String {
    let name = match prediction {
        Prediction::Input => "input (depth/)".to_string(),
        Prediction::Folder(dir) => {
            let last = |p: &std::path::Path| {
                p.file_name().map_or_else(
                    || p.display().to_string(),
                    |n| n.to_string_lossy().into_owned(),
                )
            };
            match dir.parent().filter(|_| dir.ends_with("depth")) {
                Some(parent) => format!("{}/depth", last(parent)),
                None => last(dir),
            }
        }
    };
    match options.alignment {
        Alignment::None => format!("output: {name}"),
        mode => format!("output: {name} ({} aligned)", mode.name()),
    }
}

/// The animated comparison of `prediction` (see `--video`).
fn write_video(
    args: &Args,
    prediction: &Prediction,
    out: &std::path::Path,
    options: &EvalOptions,
) -> anyhow::Result<()> {
    let source = SequenceFrames::open(&args.sequence, prediction.clone())
        .with_context(|| format!("opening {}", args.sequence.display()))?;
    let progress = progress_bar(source.frame_count() as u64, "video");
    let files = write_prediction_comparison(
        out,
        &source,
        options.alignment,
        &options.limits,
        &output_label(prediction, options),
        &mut |done, _| progress.set_position(done as u64),
    )
    .with_context(|| format!("writing the comparison {}", out.display()))?;
    progress.finish_and_clear();
    eprintln!(
        "animated comparison (open in a web browser) written to {}",
        files.animation.display()
    );
    if let Some(mp4) = &files.mp4 {
        eprintln!("  and as MP4: {}", mp4.display());
    }
    Ok(())
}
