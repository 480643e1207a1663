//! `tcod eval`: score depth predictions of a native sequence with the paper's metrics.

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use tcod_metrics::align::{align_to_truth, Alignment};
use tcod_metrics::epi::{write_png, EpiSlices};
use tcod_metrics::evaluate::{evaluate, EvalOptions, FrameSource};
use tcod_metrics::masks::DepthLimits;
use tcod_metrics::source::{Prediction, SequenceFrames};
use tcod_metrics::table::{format_csv, format_json, format_table, NamedReport};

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
    /// writes it). Default: the sequence's own depth/, the input estimate.
    #[arg(long)]
    pred: Option<PathBuf>,
    /// Per-frame alignment of predictions to the ground truth before scoring.
    #[arg(long, value_enum, default_value_t = AlignArg::None)]
    align: AlignArg,
    /// Ignore pixels whose ground truth is deeper than this many metres (Sintel evaluations
    /// use 30); far predictions are still scored.
    #[arg(long)]
    max_depth: Option<f32>,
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
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(limit) = args.max_depth {
        anyhow::ensure!(
            limit.is_finite() && limit > 0.0,
            "--max-depth must be a positive number of metres, got {limit}"
        );
    }
    let options = EvalOptions {
        alignment: args.align.into(),
        limits: DepthLimits::new(args.max_depth),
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
        let progress = progress_bar(source.frame_count() as u64, &prediction.describe());
        let report = evaluate(&source, &options, &mut |done, _| {
            progress.set_position(done as u64)
        })
        .with_context(|| {
            format!(
                "scoring {} on {}",
                prediction.describe(),
                args.sequence.display()
            )
        })?;
        progress.finish_and_clear();
        reports.push(NamedReport {
            name: prediction.describe(),
            report,
        });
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
    let picture = slices
        .render(args.epi_rows_per_frame)
        .context("rendering the EPI picture")?;
    write_png(out, &picture)?;
    Ok(())
}
