//! `tcod`: temporally consistent online depth estimation with point-based fusion.
//!
//! The binary is thin: each subcommand parses its arguments, calls one crate and reports.

// The doc comments of the argument structs are `--help` text that clap prints as written, not
// rustdoc: `[data]`, `<name>` and `[0,1]` are meant literally there.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

mod commands;
mod pipes;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "tcod",
    version,
    about = "Temporally consistent online depth estimation using point-based fusion (CVPR 2023)",
    long_about = "Temporally consistent online depth estimation using point-based fusion (CVPR 2023).\n\n\
        tcod turns per-frame depth estimates of a video (stereo or monocular) into temporally \
        consistent depth, online, by fusing them with a global point cloud through a temporal \
        and a spatial fusion network. Conventions everywhere: OpenCV camera axes, 4x4 \
        world-to-camera poses, z-depth in metres."
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Command,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// The main job on built-in synthetic data: synthesise, check, fuse, evaluate.
    Demo(commands::demo::Args),
    /// Validate a native sequence and measure the reprojection error of its static scene.
    Check(commands::check::Args),
    /// Convert FlyingThings3D, MPI Sintel, ScanNet or COLMAP data to a native sequence, and check it.
    Convert(commands::convert::Args),
    /// Generate synthetic sequences with exact ground truth (ray-cast scenes).
    Synth(commands::synth::Args),
    /// Score depth predictions with the paper's temporal and spatial metrics.
    Eval(commands::eval::Args),
    /// Inspect, run and import the fusion networks.
    #[command(subcommand)]
    Model(commands::model::ModelCommand),
    /// Run the online fusion over a sequence and write the fused depth.
    Infer(commands::infer::Args),
    /// Write Θ training samples (reprojected prior, augmentation) as files to inspect.
    Samples(commands::samples::Args),
    /// Train Θ or Φ from a recipe (burn-train: dashboard, checkpoints, resume).
    #[command(subcommand)]
    Train(commands::train::TrainCommand),
    /// Depth from rectified stereo pairs with the built-in semi-global matcher.
    Stereo(commands::stereo::Args),
    /// Package trained checkpoints into an inference bundle.
    Export(commands::export::Args),
    /// Measure the speed of the hot paths.
    #[command(subcommand)]
    Bench(commands::bench::BenchCommand),
}

/// Exit status of a command that failed on its input (a file, a value), with a message.
pub(crate) const EXIT_ERROR: u8 = 1;
/// Exit status of `tcod check` on a sequence that is valid but draws warnings (2 stays clap's
/// usage errors).
pub(crate) const EXIT_WARNINGS: u8 = 3;

fn main() -> ExitCode {
    // Every command under the one rule for closed pipes (see pipes.rs): `| head` exits 0.
    pipes::run(|| {
        let cli = Cli::parse();
        match dispatch(cli.command) {
            Ok(code) => code,
            Err(error) => {
                eprintln!("error: {}", error_message(&error));
                ExitCode::from(EXIT_ERROR)
            }
        }
    })
}

/// The error and its causes, joined by ": ", leaving out a cause whose text the message before
/// it already holds (many errors repeat their cause in their own message).
pub(crate) fn error_message(error: &anyhow::Error) -> String {
    let mut message = String::new();
    let mut previous = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if text.is_empty() || previous.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
        previous = text;
    }
    message
}

/// Runs one subcommand.
pub(crate) fn dispatch(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Demo(args) => commands::demo::run(args),
        Command::Check(args) => commands::check::run(args),
        Command::Convert(args) => commands::convert::run(args),
        Command::Synth(args) => commands::synth::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Model(command) => commands::model::run(command),
        Command::Infer(args) => commands::infer::run(args),
        Command::Export(args) => commands::export::run(args),
        Command::Stereo(args) => commands::stereo::run(args),
        Command::Samples(args) => commands::samples::run(args),
        Command::Train(command) => commands::train::run(command),
        Command::Bench(command) => commands::bench::run(command),
    }
}
