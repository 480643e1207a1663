//! `tcod train temporal|spatial`: train Θ or Φ from a recipe, on burn-train.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use tcod_train::recipe::Network;
use tcod_train::run::{train, TrainRequest};
use tcod_train::Recipe;

use crate::commands::args::device_arg;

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
        atomically), log.jsonl (one line per step and per validation) and final/ (the weights \
        as safetensors in the release key layout). burn-train shows its dashboard in a \
        terminal and plain progress lines otherwise. Ctrl-C stops after the current step; \
        --resume continues from the last checkpoint and reproduces the uninterrupted run."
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
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    resume: bool,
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
        init: args.init,
        resume: args.resume,
        device,
        devices,
        temporal: args.temporal,
    })
    .with_context(|| format!("training into {}", out.display()))?;
    // The logged losses: means over `log_every` steps, steadier than one batch's.
    let (first, last) = (summary.logged_losses.first(), summary.logged_losses.last());
    println!(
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
    );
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
        println!("validation: {}", fields.join(", "));
    }
    match summary.final_weights {
        Some(path) => println!("weights: {}", path.display()),
        None => {
            println!(
                "interrupted: continue with `tcod train {} --config {} --out {} --resume`",
                if network == Network::Temporal {
                    "temporal"
                } else {
                    "spatial"
                },
                args.config.display(),
                out.display()
            );
            return Ok(ExitCode::from(130));
        }
    }
    Ok(ExitCode::SUCCESS)
}
