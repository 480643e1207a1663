//! `tcod model` (not built yet).

use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum ModelCommand {}

pub fn run(command: ModelCommand) -> anyhow::Result<ExitCode> {
    match command {}
}
