//! `tcod bench`: timings of the hot paths, one module per subject.

use std::process::ExitCode;

mod nets;
mod pipeline;
mod samples;
mod splat;
mod stereo;
mod train;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Forward-pass time of the fusion networks Θ and Φ, and their effective GMAC/s.
    Nets(nets::Args),
    /// Splat renderer (s = 1, s = 2) and association pass on a random point cloud, ms per call.
    Splat(splat::Args),
    /// Time per frame of the whole fusion pipeline (splat, Θ, Φ ×2, update) on a synthetic sequence.
    Pipeline(pipeline::Args),
    /// Θ training samples per second through the parallel loader, and the splat's share.
    Samples(samples::Args),
    /// Time per optimiser step (forward, loss, backward, Adam) of Θ or Φ on a random batch,
    /// GMAC/s and peak memory.
    Train(train::Args),
    /// Time per pair of the semi-global stereo matcher (generated 640x480 pair, 128
    /// disparities, or --left/--right) and its accuracy on the generated pair.
    Stereo(stereo::Args),
}

pub fn run(command: BenchCommand) -> anyhow::Result<ExitCode> {
    match command {
        BenchCommand::Nets(args) => nets::run(args),
        BenchCommand::Splat(args) => splat::run(args),
        BenchCommand::Pipeline(args) => pipeline::run(args),
        BenchCommand::Samples(args) => samples::run(args),
        BenchCommand::Train(args) => train::run(args),
        BenchCommand::Stereo(args) => stereo::run(args),
    }
}
