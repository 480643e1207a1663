//! `tcod model`: inspect the networks, run one forward pass on given tensors, import the
//! release checkpoints into a bundle.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};

use crate::commands::args::{device_arg, parse_size_once_height_first, require_memory, Size};
use crate::commands::output::{refuse_aliasing, StagedOutput};
use tcod_nets::complexity::complexity;
use tcod_nets::weights::{read_tensor_file, write_tensor_file, HostTensor};
use tcod_nets::FusionNetWeights;
use tcod_nets::{
    Device, ModelBundle, NetKind, NormKind, Precision, SpatialFusionNet, TemporalFusionNet, Tensor,
};

#[derive(clap::Subcommand)]
pub enum ModelCommand {
    /// Parameter count and multiply-accumulates (convolution kernels) of one forward pass.
    Summary(SummaryArgs),
    /// Run one forward pass on tensors from a safetensors file (to check a port against
    /// PyTorch).
    Forward(ForwardArgs),
    /// Import the authors' release checkpoints (.pt) into a tcod model bundle.
    ImportRelease(ImportArgs),
}

#[derive(clap::Args)]
pub struct SummaryArgs {
    /// Which network: temporal (Θ) or spatial (Φ).
    #[arg(long)]
    net: NetKind,
    /// Input size WIDTHxHEIGHT (e.g. 512x512); sizes that are not multiples of 16 count at the
    /// padded size the network runs at. A portrait size is written width=W,height=H (this command
    /// read HEIGHTxWIDTH before).
    #[arg(long, default_value = "512x512", value_parser = parse_size_once_height_first)]
    size: Size,
    /// Output format: text or json (keys `parameters`, `macs`, ...).
    #[arg(long, default_value = "text")]
    format: OutputFormat,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum OutputFormat {
    Text,
    Json,
}

#[derive(clap::Args)]
pub struct ForwardArgs {
    /// Which network: temporal (Θ) or spatial (Φ).
    #[arg(long)]
    net: NetKind,
    /// Weights: a release .pt, a safetensors file with the release key names, or a burn
    /// record.
    #[arg(long)]
    weights: PathBuf,
    /// Input tensors (safetensors, N×C×H×W, inverse depth and RGB in [0,1]): `obv_depth`,
    /// `obv_rgb`, `prior_depth`, `prior_rgb` for temporal; `input` (inverse depth, r, g, b)
    /// for spatial. Any H×W (padded by edge replication and cropped back).
    #[arg(long)]
    input: PathBuf,
    /// Output safetensors: `alpha` (paper convention, weight of the current depth) for
    /// temporal, `uncertainty` (log-uncertainty s ≥ 0) for spatial.
    #[arg(long)]
    output: PathBuf,
    /// Device: flex (CPU, always available), ndarray, wgpu or cuda (the last three need the
    /// cargo feature of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
}

#[derive(clap::Args)]
pub struct ImportArgs {
    /// The release's temporal fusion checkpoint (tcod_temporal_fusion_net.pt).
    #[arg(long)]
    temporal: PathBuf,
    /// The release's spatial fusion checkpoint (tcod_spatial_fusion_net.pt).
    #[arg(long)]
    spatial: PathBuf,
    /// Bundle directory to write (manifest.json, temporal.safetensors, spatial.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Precision of the written weights: f32 or f16.
    #[arg(long, default_value = "f32")]
    precision: PrecisionArg,
    /// Replace an existing --out bundle (only once the new one is completely written).
    #[arg(long)]
    force: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum PrecisionArg {
    F32,
    F16,
}

pub fn run(command: ModelCommand) -> anyhow::Result<ExitCode> {
    match command {
        ModelCommand::Summary(args) => summary(args),
        ModelCommand::Forward(args) => forward(args),
        ModelCommand::ImportRelease(args) => import_release(args),
    }
}

fn summary(args: SummaryArgs) -> anyhow::Result<ExitCode> {
    let Size { width, height } = args.size;
    // The networks' activations: a few hundred float planes of the input size at most.
    require_memory(
        &format!("--size {}", args.size),
        (width * height * 4 * 256) as u64,
    )?;
    let figures = complexity(args.net, height, width);
    // The count of the real module, so the summary cannot drift from the network.
    let device = Device::flex();
    let parameters = match args.net {
        NetKind::Temporal => TemporalFusionNet::new(NormKind::Layer, &device).parameter_count(),
        NetKind::Spatial => SpatialFusionNet::new(NormKind::Layer, &device).parameter_count(),
    };
    if parameters != figures.parameters {
        bail!(
            "internal inconsistency: module has {parameters} parameters, layer list {}",
            figures.parameters
        );
    }
    match args.format {
        OutputFormat::Json => {
            let json = serde_json::json!({
                "net": args.net.name(),
                "height": height,
                "width": width,
                "padded_height": figures.padded_height,
                "padded_width": figures.padded_width,
                "parameters": parameters,
                "macs": figures.macs,
            });
            println!("{}", serde_json::to_string_pretty(&json)?);
        }
        OutputFormat::Text => {
            println!("network     {}", args.net);
            println!("parameters  {parameters}");
            println!(
                "size        {width}x{height} (runs at {}x{})",
                figures.padded_width, figures.padded_height
            );
            println!(
                "MACs        {} ({:.2} GMACs, convolution kernels only)",
                figures.macs,
                figures.macs as f64 / 1e9
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn take_input(
    tensors: &BTreeMap<String, HostTensor>,
    name: &str,
    path: &Path,
    device: &Device,
) -> anyhow::Result<Tensor<4>> {
    let host = tensors.get(name).with_context(|| {
        format!(
            "{}: no tensor `{name}` (it has: {})",
            path.display(),
            tensors.keys().cloned().collect::<Vec<_>>().join(", ")
        )
    })?;
    host.to_tensor::<4>(device)
        .with_context(|| format!("{}: `{name}` must be N×C×H×W", path.display()))
}

fn forward(args: ForwardArgs) -> anyhow::Result<ExitCode> {
    refuse_aliasing(
        &args.output,
        "--output",
        &[("--input", &args.input), ("--weights", &args.weights)],
    )?;
    let device = device_arg(&args.device)?;
    let inputs = read_tensor_file(&args.input)
        .with_context(|| format!("reading the inputs {}", args.input.display()))?;
    let input = |name: &str| take_input(&inputs, name, &args.input, &device);
    let load_context = || {
        format!(
            "loading the {} network from {}",
            args.net,
            args.weights.display()
        )
    };
    let (name, output) = match args.net {
        NetKind::Temporal => {
            let net = TemporalFusionNet::load(&args.weights, &device).with_context(load_context)?;
            let alpha = net
                .forward_padded(
                    input("obv_depth")?,
                    input("obv_rgb")?,
                    input("prior_depth")?,
                    input("prior_rgb")?,
                )
                .with_context(|| format!("running on {}", args.input.display()))?;
            ("alpha", alpha)
        }
        NetKind::Spatial => {
            let net = SpatialFusionNet::load(&args.weights, &device).with_context(load_context)?;
            let s = net
                .forward_padded(input("input")?)
                .with_context(|| format!("running on {}", args.input.display()))?;
            ("uncertainty", s)
        }
    };
    let output = HostTensor::from_tensor(output)?;
    // When the input file carries a reference output under the same name, say how close we are.
    if let Some(reference) = inputs.get(name).filter(|r| r.shape == output.shape) {
        let error = output
            .data
            .iter()
            .zip(&reference.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        eprintln!("max abs difference to the input file's `{name}`: {error:.3e}");
    }
    let outputs = BTreeMap::from([(name.to_string(), output)]);
    write_tensor_file(&args.output, &outputs)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!("wrote `{name}` to {}", args.output.display());
    Ok(ExitCode::SUCCESS)
}

fn import_release(args: ImportArgs) -> anyhow::Result<ExitCode> {
    let precision = match args.precision {
        PrecisionArg::F32 => Precision::F32,
        PrecisionArg::F16 => Precision::F16,
    };
    refuse_aliasing(
        &args.out,
        "--out",
        &[("--temporal", &args.temporal), ("--spatial", &args.spatial)],
    )?;
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let manifest = ModelBundle::import_release(
        &args.temporal,
        &args.spatial,
        staged.dir(),
        precision,
        &Device::flex(),
    )
    .with_context(|| {
        format!(
            "importing the release checkpoints into {}",
            args.out.display()
        )
    })?;
    staged.commit()?;
    eprintln!(
        "wrote the bundle {} (temporal: {} norm, spatial: {} norm, α in the paper's convention)",
        args.out.display(),
        manifest.temporal.norm.name(),
        manifest.spatial.norm.name()
    );
    Ok(ExitCode::SUCCESS)
}
