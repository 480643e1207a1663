//! `tcod train temporal|spatial`: train Θ or Φ from a recipe, on burn-train.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use tcod_train::recipe::Network;
use tcod_train::run::{train, TrainRequest, TrainSummary};
use tcod_train::sources::sequence::expand_sequence_paths;
use tcod_train::Recipe;

use crate::commands::args::device_arg;
use crate::commands::output::{create_folder, lock_output, refuse_aliasing};

#[derive(clap::Subcommand)]
pub enum TrainCommand {
    /// Train Θ, the temporal fusion network (L_Θ of docs/method.md §3 on d_f).
    Temporal(Args),
    /// Train Φ, the spatial fusion network (L_Φ on d_f of a trained Θ, Θ frozen).
    Spatial(Args),
}

#[derive(clap::Args)]
#[command(
    long_about = "Train a fusion network from a recipe (configs/*.toml).\n\n\
        The run folder holds config.toml (the resolved recipe, every default written out), \
        checkpoints/ (model, optimiser and scheduler every `checkpoint_every` steps, written \
        atomically and sealed by their checksums), record.json (the --init and --temporal \
        weights by SHA-256, the sequences, the devices), log.jsonl (one line per step and per \
        validation) and final/ (the weights as safetensors in the release key layout). \
        burn-train shows its dashboard in a terminal and plain progress lines otherwise. \
        Ctrl-C stops after the current step; --resume continues from the newest intact \
        checkpoint, reproduces the uninterrupted run, and refuses other inputs than the \
        record's. A finished run is trained again only with --force."
)]
pub struct Args {
    /// Training recipe (TOML), e.g. configs/quickstart-temporal.toml.
    #[arg(long)]
    config: PathBuf,
    /// Run folder (default: runs/<recipe file stem>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Initial weights for fine-tuning: a weights file (.pt, .safetensors, burn record) or a
    /// run folder (its final weights).
    #[arg(long)]
    init: Option<PathBuf>,
    /// Continue the run in --out from its newest intact checkpoint.
    #[arg(long)]
    resume: bool,
    /// Replace the run in --out (checkpoints, log, final weights) by a new one.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Device: flex (CPU, default), ndarray, wgpu or cuda (the last three need the cargo
    /// feature of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
    /// Data-parallel training on several devices (comma-separated, e.g. `cuda:0,cuda:1`)
    /// through burn-train's multi-device strategy: each step takes one batch per device.
    #[arg(long, value_delimiter = ',', conflicts_with = "device")]
    devices: Vec<String>,
    /// For `train spatial` on d_f: the trained Θ (weights file or run folder).
    #[arg(long)]
    temporal: Option<PathBuf>,
    /// Override the recipe's step budget.
    #[arg(long)]
    steps: Option<usize>,
}

pub fn run(command: TrainCommand) -> anyhow::Result<ExitCode> {
    let (network, args) = match command {
        TrainCommand::Temporal(args) => (Network::Temporal, args),
        TrainCommand::Spatial(args) => (Network::Spatial, args),
    };
    let mut recipe = Recipe::load(&args.config)?;
    if recipe.network != network {
        bail!(
            "{} is a recipe for the {} network; use `tcod train {}`",
            args.config.display(),
            if network == Network::Temporal {
                "spatial"
            } else {
                "temporal"
            },
            if network == Network::Temporal {
                "spatial"
            } else {
                "temporal"
            },
        );
    }
    if let Some(steps) = args.steps {
        anyhow::ensure!(steps > 0, "--steps must be at least 1");
        recipe.steps = Some(steps);
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args
            .config
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "train".into());
        PathBuf::from("runs").join(stem)
    });
    let inputs = inputs(&args, &recipe);
    let inputs: Vec<(&str, &Path)> = inputs
        .iter()
        .map(|(what, path)| (what.as_str(), path.as_path()))
        .collect();
    refuse_aliasing(&out, "--out", &inputs)?;
    // One run per folder: a second `tcod train` into it fails at once, naming the first.
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        create_folder(parent, "--out")?;
    }
    let _lock = lock_output(&out, "--out")?;
    let devices = args
        .devices
        .iter()
        .map(|d| device_arg(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let device = match devices.first() {
        Some(first) => first.clone(),
        None => device_arg(&args.device)?,
    };
    let summary = train(TrainRequest {
        recipe,
        out: out.clone(),
        init: args.init.clone(),
        resume: args.resume,
        force: args.force,
        device,
        devices,
        temporal: args.temporal.clone(),
    })
    .with_context(|| format!("training into {}", out.display()))?;
    // The training is done: a reader that closed the pipe early (`| head`) loses the summary,
    // not the run, so write errors end the printing quietly.
    let _ = print_summary(&summary, network, &args, &out);
    match summary.final_weights {
        Some(_) => Ok(ExitCode::SUCCESS),
        None => Ok(ExitCode::from(130)),
    }
}

/// Every path the run reads while it writes, which `--out` must neither be, lie in nor hold
/// (the recipe is read whole before, and copied into the run as config.toml).
fn inputs(args: &Args, recipe: &Recipe) -> Vec<(String, PathBuf)> {
    let mut inputs = Vec::new();
    for (what, path) in [("--init", &args.init), ("--temporal", &args.temporal)] {
        if let Some(path) = path {
            inputs.push((what.to_string(), path.clone()));
        }
    }
    if let Some(vgg) = &recipe.vgg_weights {
        inputs.push(("vgg_weights".to_string(), vgg.clone()));
    }
    for (key, patterns) in [
        ("data.sequences", &recipe.data.sequences),
        (
            "data.validation_sequences",
            &recipe.data.validation_sequences,
        ),
    ] {
        // A pattern that matches nothing is the training's own error, named there.
        let paths = expand_sequence_paths(patterns).unwrap_or_default();
        inputs.extend(paths.into_iter().map(|p| (key.to_string(), p)));
    }
    for source in &recipe.data.sources {
        inputs.push(("data.sources.root".to_string(), source.root.clone()));
        if let Some(estimated) = &source.estimated {
            inputs.push(("data.sources.estimated".to_string(), estimated.clone()));
        }
    }
    inputs
}

fn print_summary(
    summary: &TrainSummary,
    network: Network,
    args: &Args,
    out: &Path,
) -> std::io::Result<()> {
    let mut stdout = std::io::stdout().lock();
    // The logged losses: means over `log_every` steps, steadier than one batch's.
    let (first, last) = (summary.logged_losses.first(), summary.logged_losses.last());
    writeln!(
        stdout,
        "{} steps in {:.1} s{}; loss {} → {}",
        summary.steps,
        summary.seconds,
        if summary.resumed_from_step > 0 {
            format!(" (resumed at step {})", summary.resumed_from_step)
        } else {
            String::new()
        },
        first.map_or("-".into(), |v| format!("{v:.5}")),
        last.map_or("-".into(), |v| format!("{v:.5}")),
    )?;
    if let Some(validation) = &summary.validation {
        let fields: Vec<String> = validation
            .iter()
            .filter(|(k, _)| k.starts_with("val_"))
            .map(|(k, v)| {
                format!(
                    "{k} {}",
                    v.as_f64().map_or("-".into(), |v| format!("{v:.5}"))
                )
            })
            .collect();
        writeln!(stdout, "validation: {}", fields.join(", "))?;
    }
    match &summary.final_weights {
        Some(path) => writeln!(stdout, "weights: {}", path.display())?,
        None => writeln!(
            stdout,
            "interrupted: continue with `{}`",
            resume_command(network, args, out)
        )?,
    }
    stdout.flush()
}

/// The command that continues this run: every argument that shapes it (the step budget, the
/// devices, Φ's Θ), so that it works when pasted.
fn resume_command(network: Network, args: &Args, out: &Path) -> String {
    let mut words: Vec<String> = vec![
        "tcod".into(),
        "train".into(),
        match network {
            Network::Temporal => "temporal".into(),
            Network::Spatial => "spatial".into(),
        },
        "--config".into(),
        quoted(&args.config.display().to_string()),
        "--out".into(),
        quoted(&out.display().to_string()),
        "--resume".into(),
    ];
    if let Some(temporal) = &args.temporal {
        words.extend(["--temporal".into(), quoted(&temporal.display().to_string())]);
    }
    if let Some(steps) = args.steps {
        words.extend(["--steps".into(), steps.to_string()]);
    }
    if !args.devices.is_empty() {
        words.extend(["--devices".into(), quoted(&args.devices.join(","))]);
    } else if args.device != "flex" {
        words.extend(["--device".into(), quoted(&args.device)]);
    }
    words.join(" ")
}

/// A word as a POSIX shell reads it back: bare when it is plain, in single quotes otherwise.
fn quoted(word: &str) -> String {
    let plain = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-,:=+@%".contains(c));
    if plain {
        word.to_string()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}
