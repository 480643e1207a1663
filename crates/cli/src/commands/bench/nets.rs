//! `tcod bench nets`: forward-pass time of Θ and Φ per device, and the effective MAC rate.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_nets::complexity::complexity;
use tcod_nets::input::tensor_to_vec;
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
    gmacs: f64,
    gmac_per_s: f64,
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

/// Median and minimum of `repeats` timed runs of `pass` (which must read its result back, so
/// that asynchronous devices are timed to completion).
fn time_passes(
    repeats: usize,
    progress: &ProgressBar,
    mut pass: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<(f64, f64)> {
    pass()?; // warm-up: first-touch allocations, kernel compilation on GPUs
    let mut times = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let start = Instant::now();
        pass()?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        progress.inc(1);
    }
    times.sort_by(f64::total_cmp);
    Ok((times[times.len() / 2], times[0]))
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
            let (median_ms, min_ms) = match net {
                NetKind::Temporal => {
                    let model = TemporalFusionNet::new(NormKind::Layer, &device);
                    let inputs = [(1, "d"), (3, "c"), (1, "dp"), (3, "cp")]
                        .map(|(channels, _)| test_input(channels, height, width, &device));
                    time_passes(args.repeats, &progress, || {
                        let [d, c, dp, cp] = inputs.clone();
                        let alpha = model.forward_padded(d, c, dp, cp)?;
                        tensor_to_vec(alpha)?;
                        Ok(())
                    })
                }
                NetKind::Spatial => {
                    let model = SpatialFusionNet::new(NormKind::Layer, &device);
                    let input = test_input(4, height, width, &device);
                    time_passes(args.repeats, &progress, || {
                        let s = model.forward_padded(input.clone())?;
                        tensor_to_vec(s)?;
                        Ok(())
                    })
                }
            }
            .with_context(|| format!("timing {net} on {device_name}"))?;
            let gmacs = figures.macs as f64 / 1e9;
            timings.push(Timing {
                net: net.name(),
                device: device_name.clone(),
                height,
                width,
                median_ms,
                min_ms,
                gmacs,
                gmac_per_s: gmacs / (median_ms / 1e3),
            });
        }
    }
    progress.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&timings)?);
    } else {
        println!(
            "{:<9} {:<8} {:>9} {:>10} {:>9} {:>7} {:>8}",
            "net", "device", "size", "median ms", "min ms", "GMACs", "GMAC/s"
        );
        for t in &timings {
            println!(
                "{:<9} {:<8} {:>9} {:>10.1} {:>9.1} {:>7.2} {:>8.1}",
                t.net,
                t.device,
                format!("{}x{}", t.height, t.width),
                t.median_ms,
                t.min_ms,
                t.gmacs,
                t.gmac_per_s
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
