//! `tcod export`: package two network checkpoints and the fusion settings into the inference
//! bundle `tcod infer` loads.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use tcod_fusion::bundle::set_manifest_config;
use tcod_fusion::FusionConfig;
use tcod_nets::bundle::{SPATIAL_FILE, TEMPORAL_FILE};
use tcod_nets::weights::{detect_format, WeightFormat};
use tcod_nets::FusionNetWeights;
use tcod_nets::{
    BundleManifest, Device, ModelBundle, NetEntry, NormKind, Precision, SpatialFusionNet,
    TemporalFusionNet, WeightSource,
};
use tcod_train::recipe::Network;
use tcod_train::run::resolve_weights;

use crate::commands::output::{refuse_aliasing, StagedOutput};

#[derive(clap::Args)]
pub struct Args {
    /// Θ checkpoint: a `tcod train` run folder (its final weights), a burn record or
    /// safetensors, or a release .pt.
    #[arg(
        long,
        required_unless_present = "random_init",
        conflicts_with = "random_init"
    )]
    temporal: Option<PathBuf>,
    /// Φ checkpoint: a `tcod train` run folder (its final weights), a burn record or
    /// safetensors, or a release .pt.
    #[arg(
        long,
        required_unless_present = "random_init",
        conflicts_with = "random_init"
    )]
    spatial: Option<PathBuf>,
    /// Store the weights in half precision (f16) to halve the bundle's size.
    #[arg(long)]
    half: bool,
    /// Fusion settings to store in the bundle's manifest: TOML, every key optional (e.g.
    /// `no_global_pc = true`); the full list with its defaults is the `fusion` object this
    /// command writes into manifest.json. Default: the release's values.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Bundle directory to write (manifest.json, temporal.safetensors, spatial.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// For testing only: freshly initialised (random) networks instead of checkpoints — Θ with
    /// layer norm, Φ with tcod's instance norm. The output is meaningless depth.
    #[arg(long)]
    random_init: bool,
    /// Replace an existing --out bundle (only once the new one is completely written).
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    for (name, input) in [
        ("--temporal", &args.temporal),
        ("--spatial", &args.spatial),
        ("--config", &args.config),
    ] {
        if let Some(input) = input {
            refuse_aliasing(&args.out, "--out", &[(name, input)])?;
        }
    }
    let config = match &args.config {
        Some(path) => FusionConfig::load(path)?,
        None => FusionConfig::default(),
    };
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    // Weights are only passed through; the CPU device is enough.
    let device = Device::flex();
    let (temporal, spatial, source) = match (&args.temporal, &args.spatial) {
        (Some(temporal_arg), Some(spatial_arg)) => {
            // A run folder of `tcod train` stands for its final weights.
            let temporal_path = &resolve_weights(temporal_arg, Network::Temporal)?;
            let spatial_path = &resolve_weights(spatial_arg, Network::Spatial)?;
            let temporal = TemporalFusionNet::load(temporal_path, &device).with_context(|| {
                format!(
                    "loading the temporal network from {}",
                    temporal_path.display()
                )
            })?;
            let spatial = SpatialFusionNet::load(spatial_path, &device).with_context(|| {
                format!(
                    "loading the spatial network from {}",
                    spatial_path.display()
                )
            })?;
            let sources = [weight_source(temporal_path)?, weight_source(spatial_path)?];
            (temporal, spatial, sources)
        }
        _ => {
            let temporal = TemporalFusionNet::new(NormKind::Layer, &device);
            let spatial = SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &device);
            let source = WeightSource::TcodTrain {
                checkpoint: Some("random initialisation (--random-init, for testing)".to_string()),
            };
            (temporal, spatial, [source.clone(), source])
        }
    };
    let precision = if args.half {
        Precision::F16
    } else {
        Precision::F32
    };
    let [temporal_source, spatial_source] = source;
    let mut manifest = BundleManifest::new(
        NetEntry::new(TEMPORAL_FILE, temporal.norm(), temporal_source, precision),
        NetEntry::new(SPATIAL_FILE, spatial.norm(), spatial_source, precision),
    );
    set_manifest_config(&mut manifest, &config);
    ModelBundle::write(staged.dir(), &temporal, &spatial, &manifest)
        .with_context(|| format!("writing the bundle {}", args.out.display()))?;
    staged.commit()?;
    println!(
        "wrote {} (Θ {} norm, Φ {} norm, {}{})",
        args.out.display(),
        temporal.norm().name(),
        spatial.norm().name(),
        if args.half { "f16" } else { "f32" },
        if args.random_init {
            ", RANDOM weights for testing"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// A PyTorch checkpoint is the authors' release; anything else was written by tcod.
fn weight_source(path: &Path) -> anyhow::Result<WeightSource> {
    let format = detect_format(path).with_context(|| format!("reading {}", path.display()))?;
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    Ok(match format {
        WeightFormat::Pytorch => WeightSource::ReleaseImport { files: vec![name] },
        WeightFormat::Safetensors | WeightFormat::BurnRecord => WeightSource::TcodTrain {
            checkpoint: Some(path.display().to_string()),
        },
    })
}
