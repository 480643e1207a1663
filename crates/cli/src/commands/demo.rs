//! `tcod demo`: the main job end to end on built-in synthetic data.
//!
//! It runs the same subcommands a user would, printing each as a command line so the demo
//! doubles as a tutorial: synthesise held-out sequences → check → train Θ on the quickstart
//! recipe (scenes rendered on the fly, other seeds than the held-out ones) → train Φ on Θ's
//! d_f → export the bundle → infer on the held-out sequences → eval input against fused.
//! Running it again on the same folder resumes an unfinished training and reuses what is done.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::Parser;

#[derive(clap::Args)]
pub struct Args {
    /// Folder for everything the demo writes: data/ (held-out synthetic sequences),
    /// temporal/ and spatial/ (training runs), bundle/, fused/, epi/, eval.json. Running again
    /// with the same folder resumes or reuses what is there.
    #[arg(long, default_value = "runs/demo")]
    out: PathBuf,
    /// A model bundle to fuse with (from `tcod model import-release` or `tcod export`): skips
    /// the training.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Training steps of Θ (default: the quickstart recipe's).
    #[arg(long)]
    temporal_steps: Option<usize>,
    /// Training steps of Φ (default: the quickstart recipe's).
    #[arg(long)]
    spatial_steps: Option<usize>,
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
    let eval_dir = args.out.join("eval");
    for dir in [&epi, &eval_dir] {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut reports = serde_json::Map::new();
    // What a newcomer should open at the end: the animated comparisons and EPI pictures.
    let mut pictures: Vec<PathBuf> = Vec::new();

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
            // Evaluation scenes: a seed space disjoint from the training scenes'.
            "--preset".as_ref(),
            "eval".as_ref(),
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

    // 3. The networks: trained here unless a bundle is given.
    let bundle = match &args.model {
        Some(bundle) => bundle.clone(),
        None => train_networks(&args)?,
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
            "npy,ply,vis,video".as_ref(),
        ])?;
        let fused_depth = output.join("depth");
        let picture = epi.join(Path::new(name).with_extension("png"));
        let row = epi_row(&args.size).to_string();
        let report = eval_dir.join(Path::new(name).with_extension("json"));
        step(&[
            "eval".as_ref(),
            "--sequence".as_ref(),
            dir.as_os_str(),
            // No --pred: the first row is the sequence's input estimate, and the EPI picture's
            // output panel shows the first --compare folder, the fused depth.
            "--compare".as_ref(),
            fused_depth.as_os_str(),
            "--epi-row".as_ref(),
            row.as_ref(),
            "--epi-out".as_ref(),
            picture.as_os_str(),
            "--json-out".as_ref(),
            report.as_os_str(),
        ])?;
        pictures.push(output.join(tcod_pictures::video::COMPARISON_FILE));
        pictures.push(picture.clone());
        let text = std::fs::read_to_string(&report)
            .with_context(|| format!("reading {}", report.display()))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("reading {}", report.display()))?;
        reports.insert(name.to_string_lossy().into_owned(), value);
    }
    let eval_path = args.out.join("eval.json");
    let all = serde_json::json!({ "sequences": reports });
    std::fs::write(&eval_path, serde_json::to_string_pretty(&all)? + "\n")
        .with_context(|| format!("writing {}", eval_path.display()))?;
    println!(
        "\ndone: everything is under {} (metrics in {})",
        args.out.display(),
        eval_path.display()
    );
    println!("\nopen these to see the result (animated PNGs play in a web browser):");
    for path in &pictures {
        let what = if path.ends_with(tcod_pictures::video::COMPARISON_FILE) {
            "animated comparison, RGB | input | fused | ground truth:"
        } else {
            "EPI picture (time runs down; stripes = flicker):"
        };
        println!("  {what:<56} {}", path.display());
    }
    for network in ["temporal", "spatial"] {
        let curves = args
            .out
            .join(network)
            .join(tcod_pictures::curves::CURVES_FILE);
        if curves.is_file() {
            let what = format!("training curves of the {network} network:");
            println!("  {what:<56} {}", curves.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The quickstart recipes, built in so the demo runs from any folder.
const QUICKSTART_TEMPORAL: &str = include_str!("../../../../configs/quickstart-temporal.toml");
const QUICKSTART_SPATIAL: &str = include_str!("../../../../configs/quickstart-spatial.toml");

/// Trains Θ, then Φ on Θ's d_f, and exports both: `DIR/temporal/`, `DIR/spatial/`, `DIR/bundle/`.
/// A finished run is reused, an unfinished one resumed.
fn train_networks(args: &Args) -> anyhow::Result<PathBuf> {
    let temporal = args.out.join("temporal");
    let spatial = args.out.join("spatial");
    let bundle = args.out.join("bundle");
    for (network, recipe_text, run, steps) in [
        (
            "temporal",
            QUICKSTART_TEMPORAL,
            &temporal,
            args.temporal_steps,
        ),
        ("spatial", QUICKSTART_SPATIAL, &spatial, args.spatial_steps),
    ] {
        if run
            .join("final")
            .join(format!("{network}.safetensors"))
            .is_file()
        {
            println!(
                "\nreusing the trained {network} network in {}",
                run.display()
            );
            continue;
        }
        let recipe = args.out.join(format!("quickstart-{network}.toml"));
        std::fs::write(&recipe, recipe_text)
            .with_context(|| format!("writing {}", recipe.display()))?;
        let mut command: Vec<std::ffi::OsString> = vec![
            "train".into(),
            network.into(),
            "--config".into(),
            recipe.clone().into(),
            "--out".into(),
            run.clone().into(),
        ];
        if let Some(steps) = steps {
            command.extend(["--steps".into(), steps.to_string().into()]);
        }
        if network == "spatial" {
            command.extend(["--temporal".into(), temporal.clone().into()]);
        }
        if run.join("checkpoints").is_dir() {
            command.push("--resume".into());
        }
        let refs: Vec<&std::ffi::OsStr> = command.iter().map(|a| a.as_os_str()).collect();
        step(&refs)?;
    }
    step(&[
        "export".as_ref(),
        "--temporal".as_ref(),
        temporal.as_os_str(),
        "--spatial".as_ref(),
        spatial.as_os_str(),
        "--out".as_ref(),
        bundle.as_os_str(),
    ])?;
    Ok(bundle)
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
    if code != ExitCode::SUCCESS && code != ExitCode::from(crate::EXIT_WARNINGS) {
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
