//! `tcod bench nets`: forward-pass time of Θ and Φ per device, and the effective MAC rate,
//! measured by `tcod_nets::profile::bench`; this command prints it.

use std::process::ExitCode;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use tcod_nets::profile::bench::{time_network, NetProfile};
use tcod_nets::{compiled_devices, NetKind};

use crate::commands::args::{device_arg, parse_size_once_height_first, Size};

#[derive(clap::Args)]
pub struct Args {
    /// Input size WIDTHxHEIGHT. A portrait size is written width=W,height=H (this command read
    /// HEIGHTxWIDTH before).
    #[arg(long, default_value = "512x512", value_parser = parse_size_once_height_first)]
    size: Size,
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

/// Prints a profile: the layers, then the totals per kind of operation.
fn print_profile(profile: &NetProfile, heading: &str) {
    println!("\n{heading}: profiled pass {:.1} ms", profile.total_ms);
    println!(
        "  {:<40} {:>5} {:>9} {:>6}",
        "layer", "calls", "ms", "share"
    );
    let share = |ms: f64| 100.0 * ms / profile.total_ms;
    for layer in &profile.layers {
        println!(
            "  {:<40} {:>5} {:>9.1} {:>5.1}%",
            layer.label,
            layer.calls,
            layer.ms,
            share(layer.ms)
        );
    }
    println!("  by kind:");
    for (kind, ms) in profile.by_kind() {
        println!("  {kind:<46} {ms:>9.1} {:>5.1}%", share(ms));
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.repeats > 0, "--repeats must be at least 1");
    let Size { width, height } = args.size;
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
            let timing = time_network(
                net,
                &device,
                device_name,
                [width, height],
                args.repeats,
                args.profile,
                &|| progress.inc(1),
            )
            .with_context(|| format!("timing {net} on {device_name}"))?;
            timings.push(timing);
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
                print_profile(
                    profile,
                    &format!("{} on {}, {}x{}", t.net, t.device, t.height, t.width),
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
