//! `tcod bench`: timings of the hot paths, one module per subject.

use std::process::ExitCode;

mod splat;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// Splat renderer (s = 1, s = 2) and association pass on a random point cloud, ms per call.
    Splat(splat::Args),
}

pub fn run(command: BenchCommand) -> anyhow::Result<ExitCode> {
    match command {
        BenchCommand::Splat(args) => splat::run(args),
    }
}
