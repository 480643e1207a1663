//! `tcod bench nets`: forward-pass time of Θ and Φ per device, and the effective MAC rate.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_nets::complexity::complexity;
use tcod_nets::cpu_conv::profile::LayerTime;
use tcod_nets::input::tensor_to_vec;
use tcod_nets::layers::ConvNormPair;
use tcod_nets::unet::UNet;
use tcod_nets::weights::HostTensor;
use tcod_nets::{
    compiled_devices, Device, NetKind, NormKind, SpatialFusionNet, TemporalFusionNet, Tensor,
};

use crate::commands::model::{device_arg, parse_size};

#[derive(clap::Args)]
pub struct Args {
    /// Input size HxW.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    size: (usize, usize),
    /// Timed passes per network and device (after one untimed warm-up pass); the median is
    /// reported.
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Devices to time (repeatable). Default: flex, and ndarray when compiled in.
    #[arg(long)]
    device: Vec<String>,
    /// Time only this network (temporal or spatial).
    #[arg(long)]
    net: Option<NetKind>,
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// After the timed passes, run one more per network and device with every layer timed,
    /// and print the split: convolutions by kernel, channels and resolution, pads, pooling,
    /// resampling, the norms (timed alone at their shapes) and the rest (activations,
    /// concatenations, crops). Honest on CPU backends, which run eagerly.
    #[arg(long)]
    profile: bool,
}

/// One network on one device.
#[derive(serde::Serialize)]
struct Timing {
    net: &'static str,
    device: String,
    height: usize,
    width: usize,
    median_ms: f64,
    min_ms: f64,
    /// Median CPU time per pass of all threads (Linux); `null` elsewhere.
    cpu_ms: Option<f64>,
    gmacs: f64,
    gmac_per_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    profile: Option<Profile>,
}

/// The per-layer split of one profiled pass.
#[derive(serde::Serialize)]
struct Profile {
    /// Wall time of the profiled pass.
    total_ms: f64,
    layers: Vec<ProfiledLayer>,
    /// Every normalisation layer run alone on an input of its shape, summed.
    norms_alone_ms: f64,
    /// What the layers and norms leave of the total: activations, concatenations, crops.
    rest_ms: f64,
}

#[derive(serde::Serialize)]
struct ProfiledLayer {
    label: String,
    calls: usize,
    ms: f64,
}

impl Profile {
    fn new(total_ms: f64, layers: Vec<LayerTime>, norms_alone_ms: f64) -> Self {
        let layers: Vec<ProfiledLayer> = layers
            .into_iter()
            .map(|layer| ProfiledLayer {
                label: layer.label,
                calls: layer.calls,
                ms: layer.total.as_secs_f64() * 1e3,
            })
            .collect();
        let recorded: f64 = layers.iter().map(|layer| layer.ms).sum();
        Self {
            total_ms,
            layers,
            norms_alone_ms,
            rest_ms: total_ms - recorded - norms_alone_ms,
        }
    }

    /// The layers, then the totals per kind of operation.
    fn print(&self, heading: &str) {
        println!("\n{heading}: profiled pass {:.1} ms", self.total_ms);
        println!(
            "  {:<40} {:>5} {:>9} {:>6}",
            "layer", "calls", "ms", "share"
        );
        let share = |ms: f64| 100.0 * ms / self.total_ms;
        for layer in &self.layers {
            println!(
                "  {:<40} {:>5} {:>9.1} {:>5.1}%",
                layer.label,
                layer.calls,
                layer.ms,
                share(layer.ms)
            );
        }
        let mut kinds: Vec<(String, f64)> = Vec::new();
        for layer in &self.layers {
            let kind = layer_kind(&layer.label);
            match kinds.iter_mut().find(|(name, _)| *name == kind) {
                Some((_, ms)) => *ms += layer.ms,
                None => kinds.push((kind, layer.ms)),
            }
        }
        kinds.push(("norms (each timed alone)".into(), self.norms_alone_ms));
        kinds.push((
            "rest (activations, concatenations, crops)".into(),
            self.rest_ms,
        ));
        kinds.sort_by(|a, b| b.1.total_cmp(&a.1));
        println!("  by kind:");
        for (kind, ms) in kinds {
            println!("  {kind:<46} {ms:>9.1} {:>5.1}%", share(ms));
        }
    }
}

/// `conv 3x3 @256x256`, `max pool`, `reflect pad`…: a label without its channel counts.
fn layer_kind(label: &str) -> String {
    match label.split_once(" @") {
        Some((name, size)) if name.starts_with("conv ") => {
            let kernel = name.split_whitespace().nth(1).unwrap_or("?");
            format!("conv {kernel} @{size}")
        }
        _ => label
            .split_whitespace()
            .take_while(|word| !word.ends_with("ch") && !word.starts_with('@'))
            .collect::<Vec<_>>()
            .join(" "),
    }
}

/// A deterministic, smooth-ish input in [0.1, 1.1] (inverse depth and colour alike).
fn test_input(channels: usize, height: usize, width: usize, device: &Device) -> Tensor<4> {
    let data: Vec<f32> = (0..channels * height * width)
        .map(|i| 0.1 + ((i * 7919) % 1000) as f32 / 1000.0)
        .collect();
    HostTensor {
        shape: vec![1, channels, height, width],
        data,
    }
    .to_tensor(device)
    .expect("a 4-d shape")
}

/// What `repeats` timed passes took.
struct Times {
    median_ms: f64,
    min_ms: f64,
    /// Median CPU time of the process's threads per pass (Linux), which the other programs on
    /// a shared machine disturb less than the wall time.
    cpu_ms: Option<f64>,
}

/// CPU time of every thread of this process so far (Linux `schedstat`), in ms.
fn process_cpu_ms() -> Option<f64> {
    let tasks = std::fs::read_dir("/proc/self/task").ok()?;
    let mut total_ns = 0.0;
    for task in tasks {
        let stat = std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        total_ns += stat.split_whitespace().next()?.parse::<f64>().ok()?;
    }
    Some(total_ns / 1e6)
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Median and minimum of `repeats` timed runs of `pass` (which must read its result back, so
/// that asynchronous devices are timed to completion).
fn time_passes(
    repeats: usize,
    progress: &ProgressBar,
    mut pass: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<Times> {
    pass()?; // warm-up: first-touch allocations, kernel compilation on GPUs
    let mut times = Vec::with_capacity(repeats);
    let mut cpu_times = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let (start, cpu_start) = (Instant::now(), process_cpu_ms());
        pass()?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        if let (Some(start), Some(end)) = (cpu_start, process_cpu_ms()) {
            cpu_times.push(end - start);
        }
        progress.inc(1);
    }
    let min_ms = times.iter().copied().fold(f64::INFINITY, f64::min);
    Ok(Times {
        median_ms: median(&mut times),
        min_ms,
        cpu_ms: (cpu_times.len() == repeats).then(|| median(&mut cpu_times)),
    })
}

/// [`time_passes`], then with `profile` one more pass with every layer timed.
fn measure(
    repeats: usize,
    profile: bool,
    progress: &ProgressBar,
    mut pass: impl FnMut() -> anyhow::Result<()>,
    norms_ms: impl FnOnce() -> anyhow::Result<f64>,
) -> anyhow::Result<(Times, Option<Profile>)> {
    let times = time_passes(repeats, progress, &mut pass)?;
    if !profile {
        return Ok((times, None));
    }
    let start = Instant::now();
    let (result, layers) = tcod_nets::cpu_conv::profile::profile(&mut pass);
    let total_ms = start.elapsed().as_secs_f64() * 1e3;
    result?;
    Ok((times, Some(Profile::new(total_ms, layers, norms_ms()?))))
}

/// Wall time of `norm` on a deterministic input of `dims` (after one untimed run).
fn norm_alone_ms(
    forward: impl Fn(Tensor<4>) -> Tensor<4>,
    dims: [usize; 4],
    device: &Device,
) -> anyhow::Result<f64> {
    let [_, channels, height, width] = dims;
    let x = test_input(channels, height, width, device);
    tensor_to_vec(forward(x.clone()))?;
    let start = Instant::now();
    tensor_to_vec(forward(x))?;
    Ok(start.elapsed().as_secs_f64() * 1e3)
}

/// The two norms of a [`ConvNormPair`] running at `size`.
fn pair_norms_ms(pair: &ConvNormPair, size: [usize; 2], device: &Device) -> anyhow::Result<f64> {
    let [height, width] = size;
    let mut total = 0.0;
    for (conv, norm) in [(&pair.conv1, &pair.norm1), (&pair.conv2, &pair.norm2)] {
        let channels = conv.weight.dims()[0];
        total += norm_alone_ms(|x| norm.forward(x), [1, channels, height, width], device)?;
    }
    Ok(total)
}

/// The norms of a U-Net whose input is `size` (its level 0 runs at `size`).
fn unet_norms_ms(unet: &UNet, size: [usize; 2], device: &Device) -> anyhow::Result<f64> {
    // The networks' U-Nets run on `pool(f)`: half the input size.
    let [height, width] = [size[0] / 2, size[1] / 2];
    let mut total = 0.0;
    for (level, pairs) in unet.levels.iter().enumerate() {
        let at = [height >> level, width >> level];
        total += pair_norms_ms(&pairs.pre, at, device)? + pair_norms_ms(&pairs.post, at, device)?;
    }
    let depth = unet.levels.len();
    Ok(total + pair_norms_ms(&unet.bottom, [height >> depth, width >> depth], device)?)
}

/// Θ's norms: the towers' batch norms at ½, `pre`, the U-Net and the head's norm.
fn temporal_norms_ms(
    net: &TemporalFusionNet,
    size: [usize; 2],
    device: &Device,
) -> anyhow::Result<f64> {
    let [height, width] = size;
    let mut total =
        pair_norms_ms(&net.pre, size, device)? + unet_norms_ms(&net.unet, size, device)?;
    let head_channels = net.post_conv1.weight.dims()[0];
    total += norm_alone_ms(
        |x| net.post_norm.forward(x),
        [1, head_channels, height, width],
        device,
    )?;
    for block in net.dfeats.iter().chain(&net.cfeats) {
        let [channels_in, channels_out] =
            [block.conv1.weight.dims()[1], block.conv1.weight.dims()[0]];
        let half = [height / 2, width / 2];
        total += norm_alone_ms(
            |x| block.bn1.forward(x),
            [1, channels_in, half[0], half[1]],
            device,
        )?;
        total += norm_alone_ms(
            |x| block.bn2.forward(x),
            [1, channels_out, half[0], half[1]],
            device,
        )?;
    }
    Ok(total)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.repeats > 0, "--repeats must be at least 1");
    let (height, width) = args.size;
    let devices: Vec<String> = if args.device.is_empty() {
        compiled_devices()
            .into_iter()
            .filter(|name| matches!(*name, "flex" | "ndarray"))
            .map(String::from)
            .collect()
    } else {
        args.device.clone()
    };
    let nets: Vec<NetKind> = match args.net {
        Some(net) => vec![net],
        None => vec![NetKind::Temporal, NetKind::Spatial],
    };
    let progress = ProgressBar::new((devices.len() * nets.len() * args.repeats) as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} passes")
            .expect("valid template"),
    );
    let mut timings = Vec::new();
    for device_name in &devices {
        let device = device_arg(device_name)?;
        for &net in &nets {
            progress.set_message(format!("{net} on {device_name}"));
            let figures = complexity(net, height, width);
            let padded = [figures.padded_height, figures.padded_width];
            let measured: anyhow::Result<(Times, Option<Profile>)> = match net {
                NetKind::Temporal => {
                    let model = TemporalFusionNet::new(NormKind::Layer, &device);
                    let inputs = [(1, "d"), (3, "c"), (1, "dp"), (3, "cp")]
                        .map(|(channels, _)| test_input(channels, height, width, &device));
                    let mut pass = || {
                        let [d, c, dp, cp] = inputs.clone();
                        let alpha = model.forward_padded(d, c, dp, cp)?;
                        tensor_to_vec(alpha)?;
                        Ok(())
                    };
                    measure(args.repeats, args.profile, &progress, &mut pass, || {
                        temporal_norms_ms(&model, padded, &device)
                    })
                }
                NetKind::Spatial => {
                    let model = SpatialFusionNet::new(NormKind::Layer, &device);
                    let input = test_input(4, height, width, &device);
                    let mut pass = || {
                        let s = model.forward_padded(input.clone())?;
                        tensor_to_vec(s)?;
                        Ok(())
                    };
                    measure(args.repeats, args.profile, &progress, &mut pass, || {
                        unet_norms_ms(&model.unet, padded, &device)
                    })
                }
            };
            let (times, profile) =
                measured.with_context(|| format!("timing {net} on {device_name}"))?;
            let gmacs = figures.macs as f64 / 1e9;
            timings.push(Timing {
                net: net.name(),
                device: device_name.clone(),
                height,
                width,
                median_ms: times.median_ms,
                min_ms: times.min_ms,
                cpu_ms: times.cpu_ms,
                gmacs,
                gmac_per_s: gmacs / (times.median_ms / 1e3),
                profile,
            });
        }
    }
    progress.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&timings)?);
    } else {
        println!(
            "{:<9} {:<8} {:>9} {:>10} {:>9} {:>7} {:>8} {:>9}",
            "net", "device", "size", "median ms", "min ms", "GMACs", "GMAC/s", "cpu ms"
        );
        for t in &timings {
            println!(
                "{:<9} {:<8} {:>9} {:>10.1} {:>9.1} {:>7.2} {:>8.1} {:>9}",
                t.net,
                t.device,
                format!("{}x{}", t.height, t.width),
                t.median_ms,
                t.min_ms,
                t.gmacs,
                t.gmac_per_s,
                t.cpu_ms.map_or("-".into(), |ms| format!("{ms:.1}"))
            );
        }
        for t in &timings {
            if let Some(profile) = &t.profile {
                profile.print(&format!(
                    "{} on {}, {}x{}",
                    t.net, t.device, t.height, t.width
                ));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
