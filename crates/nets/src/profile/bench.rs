//! Forward-pass time of Θ and Φ on a device, for `tcod bench nets`: the median of timed
//! passes after a warm-up, the CPU time of all threads per pass (steadier than wall time on a
//! shared machine), the effective MAC rate, and with a profile the per-layer split of one more
//! pass ([`super::forward`]) with every normalisation layer timed alone at its shape.

use std::time::Instant;

use burn::tensor::{Device, Tensor};

use crate::complexity::complexity;
use crate::error::NetError;
use crate::input::tensor_to_vec;
use crate::kind::NetKind;
use crate::layers::{ConvNormPair, NormKind};
use crate::profile::forward::LayerTime;
use crate::spatial::SpatialFusionNet;
use crate::temporal::TemporalFusionNet;
use crate::unet::UNet;
use crate::weights::HostTensor;

/// One network timed on one device.
#[derive(serde::Serialize)]
pub struct NetTiming {
    /// The network's name (`temporal` or `spatial`).
    pub net: &'static str,
    /// The device's name as given on the command line.
    pub device: String,
    /// Input height in pixels.
    pub height: usize,
    /// Input width in pixels.
    pub width: usize,
    /// Median wall time per pass, in ms.
    pub median_ms: f64,
    /// Fastest pass, in ms.
    pub min_ms: f64,
    /// Median CPU time per pass of all threads (Linux); `null` elsewhere.
    pub cpu_ms: Option<f64>,
    /// Kernel multiply-accumulates of one pass at the padded size, in 10⁹.
    pub gmacs: f64,
    /// The effective MAC rate: [`gmacs`](Self::gmacs) per second of the median pass.
    pub gmac_per_s: f64,
    /// The per-layer split of one more pass, when profiled.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub profile: Option<NetProfile>,
}

/// The per-layer split of one profiled pass.
#[derive(serde::Serialize)]
pub struct NetProfile {
    /// Wall time of the profiled pass.
    pub total_ms: f64,
    /// Time per layer label, largest first.
    pub layers: Vec<ProfiledLayer>,
    /// Every normalisation layer run alone on an input of its shape, summed.
    pub norms_alone_ms: f64,
    /// What the layers and norms leave of the total: activations, concatenations, crops.
    pub rest_ms: f64,
}

/// One layer label's calls and time in a profiled pass.
#[derive(serde::Serialize)]
pub struct ProfiledLayer {
    /// The layer's label (e.g. `conv 3x3 52→24 @512x512`).
    pub label: String,
    /// How many times the pass ran it.
    pub calls: usize,
    /// Wall time of all its calls, in ms.
    pub ms: f64,
}

impl NetProfile {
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

    /// Milliseconds per kind of operation (convolutions by kernel and resolution, pads, pools,
    /// resizes, the norms timed alone, the rest), largest first.
    pub fn by_kind(&self) -> Vec<(String, f64)> {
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
        kinds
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
    on_pass: &dyn Fn(),
    mut pass: impl FnMut() -> Result<(), NetError>,
) -> Result<Times, NetError> {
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
        on_pass();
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
    on_pass: &dyn Fn(),
    mut pass: impl FnMut() -> Result<(), NetError>,
    norms_ms: impl FnOnce() -> Result<f64, NetError>,
) -> Result<(Times, Option<NetProfile>), NetError> {
    let times = time_passes(repeats, on_pass, &mut pass)?;
    if !profile {
        return Ok((times, None));
    }
    let start = Instant::now();
    let (result, layers) = super::forward::profile(&mut pass);
    let total_ms = start.elapsed().as_secs_f64() * 1e3;
    result?;
    Ok((times, Some(NetProfile::new(total_ms, layers, norms_ms()?))))
}

/// Wall time of `norm` on a deterministic input of `dims` (after one untimed run).
fn norm_alone_ms(
    forward: impl Fn(Tensor<4>) -> Tensor<4>,
    dims: [usize; 4],
    device: &Device,
) -> Result<f64, NetError> {
    let [_, channels, height, width] = dims;
    let x = test_input(channels, height, width, device);
    tensor_to_vec(forward(x.clone()))?;
    let start = Instant::now();
    tensor_to_vec(forward(x))?;
    Ok(start.elapsed().as_secs_f64() * 1e3)
}

/// The two norms of a [`ConvNormPair`] running at `size`.
fn pair_norms_ms(pair: &ConvNormPair, size: [usize; 2], device: &Device) -> Result<f64, NetError> {
    let [height, width] = size;
    let mut total = 0.0;
    for (conv, norm) in [(&pair.conv1, &pair.norm1), (&pair.conv2, &pair.norm2)] {
        let channels = conv.weight.dims()[0];
        total += norm_alone_ms(|x| norm.forward(x), [1, channels, height, width], device)?;
    }
    Ok(total)
}

/// The norms of a U-Net whose input is `size` (its level 0 runs at `size`).
fn unet_norms_ms(unet: &UNet, size: [usize; 2], device: &Device) -> Result<f64, NetError> {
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
) -> Result<f64, NetError> {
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

/// Times `repeats` forward passes of `net` (randomly initialised, layer norm: the cost is
/// the same for any weights) at `height × width` on `device`, after one warm-up pass;
/// `on_pass` is called after each timed pass (a progress bar). With `profile`, one more pass
/// with every layer timed.
pub fn time_network(
    net: NetKind,
    device: &Device,
    device_name: &str,
    [width, height]: [usize; 2],
    repeats: usize,
    profile: bool,
    on_pass: &dyn Fn(),
) -> Result<NetTiming, NetError> {
    let figures = complexity(net, height, width);
    let padded = [figures.padded_height, figures.padded_width];
    let measured: Result<(Times, Option<NetProfile>), NetError> = match net {
        NetKind::Temporal => {
            let model = TemporalFusionNet::new(NormKind::Layer, device);
            let inputs = [(1, "d"), (3, "c"), (1, "dp"), (3, "cp")]
                .map(|(channels, _)| test_input(channels, height, width, device));
            let mut pass = || {
                let [d, c, dp, cp] = inputs.clone();
                let alpha = model.forward_padded(d, c, dp, cp)?;
                tensor_to_vec(alpha)?;
                Ok(())
            };
            measure(repeats, profile, on_pass, &mut pass, || {
                temporal_norms_ms(&model, padded, device)
            })
        }
        NetKind::Spatial => {
            let model = SpatialFusionNet::new(NormKind::Layer, device);
            let input = test_input(4, height, width, device);
            let mut pass = || {
                let s = model.forward_padded(input.clone())?;
                tensor_to_vec(s)?;
                Ok(())
            };
            measure(repeats, profile, on_pass, &mut pass, || {
                unet_norms_ms(&model.unet, padded, device)
            })
        }
    };
    let (times, profile) = measured?;
    let gmacs = figures.macs as f64 / 1e9;
    Ok(NetTiming {
        net: net.name(),
        device: device_name.to_string(),
        height,
        width,
        median_ms: times.median_ms,
        min_ms: times.min_ms,
        cpu_ms: times.cpu_ms,
        gmacs,
        gmac_per_s: gmacs / (times.median_ms / 1e3),
        profile,
    })
}
