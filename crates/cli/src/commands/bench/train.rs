//! `tcod bench train`: time per optimiser step (forward, loss, backward, Adam) of Θ or Φ on a
//! random batch, through burn-train's `Learner` as `tcod train` drives it, the effective MAC
//! rate, and the peak memory where it can be read. The measurement is
//! [`tcod_train::bench::bench_train`].

use std::process::ExitCode;

use indicatif::{ProgressBar, ProgressStyle};
use tcod_nets::NetKind;
use tcod_train::bench::step_profile::{profile_train_step, StepProfile};
use tcod_train::bench::{
    bench_train_with_progress, check_sizes, TrainBenchError, TrainBenchOptions, TrainBenchReport,
};
use tcod_train::recipe::Network;

use crate::commands::args::{device_arg, parse_size_once_height_first, Size};

#[derive(clap::Args)]
pub struct Args {
    /// Network to train: temporal (Θ) or spatial (Φ).
    #[arg(long, default_value = "temporal")]
    net: NetKind,
    /// Samples per batch.
    #[arg(long, default_value_t = 4)]
    batch: usize,
    /// Crop size WIDTHxHEIGHT (any size: the steps pad to multiples of 16 internally). A portrait
    /// size is written width=W,height=H (this command read HEIGHTxWIDTH before).
    #[arg(long, default_value = "128x128", value_parser = parse_size_once_height_first)]
    size: Size,
    /// Device to train on (its autodiff version is used): flex, ndarray, wgpu, cuda[:N]
    /// (wgpu and cuda need the cargo features of the same name).
    #[arg(long, default_value = "flex")]
    device: String,
    /// Timed optimiser steps (after one untimed warm-up step); the median is reported.
    #[arg(long, default_value_t = 5)]
    steps: usize,
    /// Split the step instead: forward (with the loss), backward and Adam timed on the real
    /// step, then every layer's forward and backward timed by replaying it alone with the
    /// step's shapes and parameters (what the layers do not cover is shown as the rest).
    #[arg(long)]
    profile: bool,
    /// Print the result as JSON instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let Size { width, height } = args.size;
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

    if args.profile {
        return profile(&options, args.json);
    }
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

/// `--profile`: the step's passes and its layers.
fn profile(options: &TrainBenchOptions, json: bool) -> anyhow::Result<ExitCode> {
    let progress = ProgressBar::new_spinner();
    progress.set_message(format!(
        "profiling {} steps, then each layer",
        options.total_steps()
    ));
    let mut done = 0usize;
    let report = profile_train_step(options, |stage| {
        done += 1;
        progress.set_message(format!("{stage}: {done} done"));
        progress.tick();
    })
    .map_err(flag_error)?;
    progress.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_profile(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn print_profile(p: &StepProfile) {
    println!(
        "train step of {} on {}: batch {}, {}x{} (fastest of the timed steps)",
        p.net, p.device, p.batch, p.height, p.width
    );
    println!(
        "  step {:.1} ms = forward + loss {:.1} ms, backward {:.1} ms, Adam {:.1} ms",
        p.step_ms(),
        p.forward_ms,
        p.backward_ms,
        p.optimizer_ms
    );
    let (mut forward_sum, mut backward_sum) = (0.0, 0.0);
    println!("  by operator family (layers replayed alone, x calls):");
    println!(
        "    {:<12} {:>10} {:>10} {:>7}",
        "family", "fwd ms", "bwd ms", "share"
    );
    for family in p.families() {
        let (forward, backward) = p.family_ms(family);
        forward_sum += forward;
        backward_sum += backward;
        println!(
            "    {family:<12} {forward:>10.1} {backward:>10.1} {:>6.1}%",
            100.0 * (forward + backward) / p.step_ms()
        );
    }
    println!(
        "    {:<12} {:>10.1} {:>10.1} {:>6.1}%  (loss, glue, gradient sums; Adam {:.1} ms)",
        "rest",
        p.forward_ms - forward_sum,
        p.backward_ms - backward_sum,
        100.0 * (p.step_ms() - forward_sum - backward_sum) / p.step_ms(),
        p.optimizer_ms
    );
    println!("  by layer (per call; calls; step total):");
    println!(
        "    {:<44} {:>9} {:>9} {:>5} {:>9}",
        "layer", "fwd ms", "bwd ms", "calls", "total ms"
    );
    for layer in &p.layers {
        println!(
            "    {:<44} {:>9.2} {:>9.2} {:>5} {:>9.1}",
            layer.label,
            layer.forward_ms,
            layer.backward_ms,
            layer.calls,
            layer.total_ms()
        );
    }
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
            "--batch {batch} at {width}x{height} is too large (over 2^31 values in one tensor)"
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
