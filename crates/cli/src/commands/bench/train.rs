//! `tcod bench train`: time per optimiser step (forward, loss, backward, Adam) of Θ or Φ on a
//! random batch, through burn-train's `Learner` as `tcod train` drives it, the effective MAC
//! rate, and the peak memory where it can be read. The measurement is
//! [`tcod_train::bench::bench_train`].

use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressStyle};
use tcod_nets::NetKind;
use tcod_train::bench::{
    bench_train_with_progress, check_sizes, TrainBenchError, TrainBenchOptions, TrainBenchReport,
};
use tcod_train::recipe::Network;

use crate::commands::model::{device_arg, parse_size};

#[derive(clap::Args)]
pub struct Args {
    /// Network to train: temporal (Θ) or spatial (Φ).
    #[arg(long, default_value = "temporal")]
    net: NetKind,
    /// Samples per batch.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Crop size HxW (any size: the steps pad to multiples of 16 internally).
    #[arg(long, default_value = "128x128", value_parser = parse_size)]
    size: (usize, usize),
    /// Device to train on (its autodiff version is used): flex, ndarray, wgpu, cuda[:N]
    /// (wgpu and cuda need the cargo features of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
    /// Timed optimiser steps (after one untimed warm-up step); the median is reported.
    #[arg(long, default_value_t = 5)]
    steps: usize,
    /// Print the result as JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (height, width) = args.size;
    // The sizes first, before the device is opened.
    check_sizes(args.batch, height, width, args.steps).map_err(flag_error)?;
    let options = TrainBenchOptions {
        net: match args.net {
            NetKind::Temporal => Network::Temporal,
            NetKind::Spatial => Network::Spatial,
        },
        batch: args.batch,
        height,
        width,
        steps: args.steps,
        device: device_arg(&args.device)?,
        device_name: args.device.clone(),
    };

    let progress = ProgressBar::new(options.total_steps() as u64);
    progress.set_style(
        ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} steps")
            .expect("valid template"),
    );
    progress.set_message(format!("{} on {}", args.net, args.device));
    let report = bench_train_with_progress(&options, || progress.inc(1)).map_err(flag_error)?;
    progress.finish_and_clear();

    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(ExitCode::SUCCESS)
}

/// A size error in the words of the flags it came from; other errors as they are.
fn flag_error(error: TrainBenchError) -> anyhow::Error {
    match error {
        TrainBenchError::NoSteps => anyhow::anyhow!("--steps must be at least 1"),
        TrainBenchError::NoBatch => anyhow::anyhow!("--batch must be at least 1"),
        TrainBenchError::TooLarge {
            batch,
            height,
            width,
        } => anyhow::anyhow!(
            "--batch {batch} at {height}x{width} is too large (over 2^31 values in one tensor)"
        ),
        other => other.into(),
    }
}

fn print_text(r: &TrainBenchReport) {
    let symbol = match r.net {
        "temporal" => "Θ",
        _ => "Φ",
    };
    println!(
        "train step of {} ({symbol}) on {}: batch {}, {}x{}",
        r.net, r.device, r.batch, r.height, r.width
    );
    println!(
        "  step (fwd+loss+bwd+Adam)  median {:.1} ms, fastest {:.1} ms over {} steps \
         (warm-up {:.1} ms)",
        r.median_ms, r.min_ms, r.steps, r.warmup_ms
    );
    println!(
        "  throughput                {:.1} samples/s",
        r.samples_per_s
    );
    println!(
        "  compute                   {:.2} GMAC/step, {:.1} GMAC/s ({})",
        r.train_gmacs_per_step, r.gmac_per_s, r.mac_convention
    );
    match r.peak_rss_mib {
        Some(mib) => println!(
            "  peak memory               {mib:.0} MiB, {}",
            r.peak_memory
        ),
        None => println!("  peak memory               {}", r.peak_memory),
    }
    println!(
        "  loss                      {:.4} (warm-up) -> {:.4} (last)",
        r.loss_first, r.loss_last
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_errors_name_the_flags() {
        let message = |batch, height, width, steps| {
            flag_error(check_sizes(batch, height, width, steps).unwrap_err()).to_string()
        };
        assert_eq!(message(1, 8, 8, 0), "--steps must be at least 1");
        assert_eq!(message(0, 8, 8, 1), "--batch must be at least 1");
        assert_eq!(
            message(2, 1 << 15, 1 << 15, 1),
            "--batch 2 at 32768x32768 is too large (over 2^31 values in one tensor)"
        );
    }
}
