//! `tcod demo`: the main job end to end on built-in synthetic data.
//!
//! It runs the same subcommands a user would, printing each as a command line so the demo
//! doubles as a tutorial: synthesise → check → (export a bundle) → infer → eval.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::Parser;

#[derive(clap::Args)]
pub struct Args {
    /// Folder for everything the demo writes: data/ (synthetic sequences), bundle/, fused/,
    /// epi/. Running again with the same folder reuses the data already there.
    #[arg(long, default_value = "runs/demo")]
    out: PathBuf,
    /// A model bundle to fuse with (from `tcod model import-release` or `tcod export`).
    /// Without it the demo builds a bundle of untrained, randomly initialised networks, which
    /// exercises the whole pipeline but says nothing about the method's quality.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Number of synthetic sequences.
    #[arg(long, default_value_t = 2)]
    sequences: usize,
    /// Frames per sequence.
    #[arg(long, default_value_t = 24)]
    frames: usize,
    /// Image size as WIDTHxHEIGHT.
    #[arg(long, default_value = "160x128")]
    size: String,
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Which kind of depth estimator the input imitates (stereo or mono).
    #[arg(long, default_value = "stereo")]
    estimator: String,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let data = args.out.join("data");
    let fused = args.out.join("fused");
    let epi = args.out.join("epi");
    std::fs::create_dir_all(&epi).with_context(|| format!("creating {}", epi.display()))?;

    // 1. Synthetic sequences with exact ground truth (reused when already there).
    let sequence_dirs = existing_sequences(&data)?;
    let sequence_dirs = if sequence_dirs.len() >= args.sequences {
        println!(
            "reusing the {} synthetic sequences in {}",
            sequence_dirs.len(),
            data.display()
        );
        sequence_dirs
    } else {
        let sequences = args.sequences.to_string();
        let frames = args.frames.to_string();
        let seed = args.seed.to_string();
        step(&[
            "synth".as_ref(),
            "--out".as_ref(),
            data.as_os_str(),
            "--preset".as_ref(),
            "quickstart".as_ref(),
            "--sequences".as_ref(),
            sequences.as_ref(),
            "--frames".as_ref(),
            frames.as_ref(),
            "--size".as_ref(),
            args.size.as_ref(),
            "--seed".as_ref(),
            seed.as_ref(),
            "--estimator".as_ref(),
            args.estimator.as_ref(),
        ])?;
        existing_sequences(&data)?
    };
    if sequence_dirs.is_empty() {
        bail!("no sequences were written to {}", data.display());
    }

    // 2. Each sequence's static scene must reproject: this catches convention errors early.
    for dir in &sequence_dirs {
        step(&["check".as_ref(), dir.as_os_str()])?;
    }

    // 3. The networks.
    let bundle = match &args.model {
        Some(bundle) => bundle.clone(),
        None => {
            let bundle = args.out.join("bundle-untrained");
            if !bundle.join("manifest.json").exists() {
                println!("\nno --model given: using randomly initialised networks (the numbers below show the pipeline working, not the method's accuracy)");
                step(&[
                    "export".as_ref(),
                    "--random-init".as_ref(),
                    "--out".as_ref(),
                    bundle.as_os_str(),
                ])?;
            }
            bundle
        }
    };

    // 4. Online fusion, then 5. the paper's metrics, input estimate against fused output.
    for dir in &sequence_dirs {
        let name = dir.file_name().expect("sequence folders have names");
        let output = fused.join(name);
        step(&[
            "infer".as_ref(),
            "--input".as_ref(),
            dir.as_os_str(),
            "--model".as_ref(),
            bundle.as_os_str(),
            "--output".as_ref(),
            output.as_os_str(),
            "--save".as_ref(),
            "npy,ply,vis".as_ref(),
        ])?;
        let input_depth = dir.join("depth");
        let fused_depth = output.join("depth");
        let picture = epi.join(Path::new(name).with_extension("png"));
        let row = epi_row(&args.size).to_string();
        step(&[
            "eval".as_ref(),
            "--sequence".as_ref(),
            dir.as_os_str(),
            "--pred".as_ref(),
            input_depth.as_os_str(),
            "--compare".as_ref(),
            fused_depth.as_os_str(),
            "--epi-row".as_ref(),
            row.as_ref(),
            "--epi-out".as_ref(),
            picture.as_os_str(),
        ])?;
    }
    println!("\ndone: everything is under {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// Prints one subcommand as a command line and runs it in this process. A check that only
/// warns (exit 2) does not stop the demo; any other failure does.
fn step(args: &[&std::ffi::OsStr]) -> anyhow::Result<()> {
    let shown: Vec<String> = args
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    println!("\n$ tcod {}", shown.join(" "));
    let argv = std::iter::once(OsString::from("tcod")).chain(args.iter().map(|a| a.to_os_string()));
    let cli = crate::Cli::try_parse_from(argv).context("the demo built a bad command line")?;
    let code = crate::dispatch(cli.command)?;
    if code != ExitCode::SUCCESS && code != ExitCode::from(2) {
        bail!("`tcod {}` failed", shown.join(" "));
    }
    Ok(())
}

/// Sequence folders (holding sequence.json) directly under `data`, sorted by name.
fn existing_sequences(data: &Path) -> anyhow::Result<Vec<PathBuf>> {
    if !data.exists() {
        return Ok(Vec::new());
    }
    let mut dirs = Vec::new();
    for entry in std::fs::read_dir(data).with_context(|| format!("listing {}", data.display()))? {
        let path = entry
            .with_context(|| format!("listing {}", data.display()))?
            .path();
        if path.join("sequence.json").is_file() {
            dirs.push(path);
        }
    }
    dirs.sort();
    Ok(dirs)
}

/// The middle row of a WIDTHxHEIGHT size (0 when the size does not parse; synth reports that).
fn epi_row(size: &str) -> usize {
    size.split_once('x')
        .and_then(|(_, h)| h.parse::<usize>().ok())
        .map_or(0, |h| h / 2)
}
