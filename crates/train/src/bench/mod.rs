//! The training-step benchmark behind `tcod bench train`: time per optimiser step (forward,
//! loss, backward, Adam) of Θ or Φ on a synthetic batch, through burn-train's `Learner` as
//! [`crate::run`] drives it, the effective MAC rate, and the peak memory where it can be read.

pub mod samples;
pub mod step_profile;

use std::time::Instant;

use burn::tensor::TensorData;
use burn::train::{Learner, LearnerModel, TrainStep};
use tcod_nets::complexity::complexity;
use tcod_nets::{Device, NetKind, NormKind, SpatialFusionNet, TemporalFusionNet, Tensor};

use crate::loader::{PhiBatch, ThetaBatch};
use crate::recipe::{Network, SpatialLossSpace, SpatialLossWeights, TemporalLossWeights};
use crate::run::steps::{PhiLearner, StepOutput, ThetaLearner};
use crate::Recipe;

/// Training MACs of one sample are taken as 3 × the forward MACs (forward, and a backward pass
/// of about twice the forward: gradients with respect to activations and to weights). The loss,
/// the padding and Adam are not counted.
pub const TRAIN_MACS_PER_FORWARD: f64 = 3.0;
/// How [`TrainBenchReport::train_gmacs_per_step`] is counted, as the report states it.
pub const MAC_CONVENTION: &str = "training MACs = 3 x forward MACs x batch";

/// What to measure.
#[derive(Clone, Debug)]
pub struct TrainBenchOptions {
    /// Θ or Φ.
    pub net: Network,
    /// Samples per batch (at least 1).
    pub batch: usize,
    /// Crop height and width (any size: the steps pad to multiples of 16 internally).
    pub height: usize,
    pub width: usize,
    /// Timed optimiser steps (at least 1), after one untimed warm-up step.
    pub steps: usize,
    /// The device to train on; its autodiff version is used.
    pub device: Device,
    /// The name `device` was chosen by (`flex`, `cuda:1`, …): reported as is, and a `wgpu` or
    /// `cuda` name marks a GPU device, whose memory is not measured.
    pub device_name: String,
}

impl TrainBenchOptions {
    /// The optimiser steps a run makes in all: the warm-up step and the timed ones.
    pub fn total_steps(&self) -> usize {
        self.steps + 1
    }
}

/// The measurement (the field names are those of `tcod bench train --json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainBenchReport {
    /// `temporal` or `spatial`.
    pub net: &'static str,
    pub device: String,
    pub batch: usize,
    pub height: usize,
    pub width: usize,
    /// Timed steps.
    pub steps: usize,
    /// Wall-clock time of the warm-up step.
    pub warmup_ms: f64,
    /// Median and fastest wall-clock time of the timed steps.
    pub median_ms: f64,
    pub min_ms: f64,
    /// `batch` over the median step time.
    pub samples_per_s: f64,
    /// Forward MACs of one sample at `height`×`width`, in units of 10⁹.
    pub forward_gmacs_per_sample: f64,
    /// Training MACs of one step as [`MAC_CONVENTION`] counts them, in units of 10⁹.
    pub train_gmacs_per_step: f64,
    /// `train_gmacs_per_step` over the median step time.
    pub gmac_per_s: f64,
    pub mac_convention: &'static str,
    /// The process's peak resident set (`VmHWM`) in MiB, where `peak_memory` says it was read.
    pub peak_rss_mib: Option<f64>,
    pub peak_memory: &'static str,
    /// The loss returned by the warm-up step and by the last timed step.
    pub loss_first: f64,
    pub loss_last: f64,
}

/// Why a benchmark could not be run or did not finish.
#[derive(Debug, thiserror::Error)]
pub enum TrainBenchError {
    #[error("steps must be at least 1")]
    NoSteps,
    #[error("batch must be at least 1")]
    NoBatch,
    #[error("batch {batch} at {width}x{height} is too large (over 2^31 values in one tensor)")]
    TooLarge {
        batch: usize,
        height: usize,
        width: usize,
    },
    #[error("profiling the step on {device}: {message}")]
    Profile { device: String, message: String },
    #[error("training {net} on {device}")]
    Training {
        net: NetKind,
        device: String,
        #[source]
        source: StepError,
    },
}

/// The optimiser step that failed.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("warm-up step")]
    Warmup(#[source] StepFailure),
    /// `index` counts the timed steps from 1.
    #[error("timed step {index}")]
    Timed {
        index: usize,
        #[source]
        source: StepFailure,
    },
}

/// What went wrong in a step (the backend's message).
#[derive(Debug, thiserror::Error)]
pub enum StepFailure {
    #[error("reading the loss: {0}")]
    ReadLoss(String),
    #[error("synchronising the device: {0}")]
    Sync(String),
}

/// Checks the sizes of a run before anything is built: at least one step and one sample, and
/// no tensor of the batch (the colours, `[batch, 3, height, width]`) over `i32::MAX` values.
pub fn check_sizes(
    batch: usize,
    height: usize,
    width: usize,
    steps: usize,
) -> Result<(), TrainBenchError> {
    if steps == 0 {
        return Err(TrainBenchError::NoSteps);
    }
    if batch == 0 {
        return Err(TrainBenchError::NoBatch);
    }
    let elements = [batch, 3, height, width]
        .into_iter()
        .try_fold(1usize, |acc, n| acc.checked_mul(n))
        .filter(|&n| n <= i32::MAX as usize);
    if elements.is_none() {
        return Err(TrainBenchError::TooLarge {
            batch,
            height,
            width,
        });
    }
    Ok(())
}

/// Runs the benchmark: one untimed warm-up step, then `options.steps` timed ones, with Adam
/// configured as `tcod train` configures it for the paper's recipe of the network.
pub fn bench_train(options: &TrainBenchOptions) -> Result<TrainBenchReport, TrainBenchError> {
    bench_train_with_progress(options, || {})
}

/// [`bench_train`], calling `on_step` after each step ([`TrainBenchOptions::total_steps`]
/// calls in all, the warm-up included).
pub fn bench_train_with_progress(
    options: &TrainBenchOptions,
    mut on_step: impl FnMut(),
) -> Result<TrainBenchReport, TrainBenchError> {
    let TrainBenchOptions {
        net,
        batch,
        height,
        width,
        steps,
        ref device,
        ref device_name,
    } = *options;
    check_sizes(batch, height, width, steps)?;
    let kind = net_kind(net);
    let train_device = device.clone().autodiff();
    let shape = Shape {
        batch,
        height,
        width,
    };
    let timed = match net {
        Network::Temporal => {
            let recipe = Recipe::paper_temporal();
            let model = ThetaLearner {
                net: TemporalFusionNet::new(NormKind::Layer, &train_device),
                // No VGG here: the perceptual term needs the VGG16 weights file.
                weights: TemporalLossWeights {
                    vgg: 0.0,
                    ..TemporalLossWeights::default()
                },
                vgg: None,
                log: None,
            };
            let batch = shape.theta_batch(&train_device);
            time_steps(model, batch, &recipe, steps, &train_device, &mut on_step)
        }
        Network::Spatial => {
            let recipe = Recipe::paper_spatial();
            let model = PhiLearner {
                net: SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &train_device),
                lambda_s: SpatialLossWeights::default().lambda_s,
                // As a default recipe trains it (inverse depth in; the loss where
                // `[spatial_loss] space` says, inverse depth by default).
                loss_from_inverse: recipe.inverse_depth
                    && SpatialLossWeights::default().space == SpatialLossSpace::Depth,
                log: None,
            };
            let batch = shape.phi_batch(&train_device);
            time_steps(model, batch, &recipe, steps, &train_device, &mut on_step)
        }
    }
    .map_err(|source| TrainBenchError::Training {
        net: kind,
        device: device_name.clone(),
        source,
    })?;

    let median_ms = median(&timed.times_ms).expect("at least one timed step");
    let min_ms = timed.times_ms.iter().copied().fold(f64::INFINITY, f64::min);
    let forward_gmacs = complexity(kind, height, width).macs as f64 / 1e9;
    let train_gmacs = TRAIN_MACS_PER_FORWARD * forward_gmacs * batch as f64;
    let (peak_rss_mib, peak_note) = peak_memory(is_gpu(device_name));
    Ok(TrainBenchReport {
        net: kind.name(),
        device: device_name.clone(),
        batch,
        height,
        width,
        steps,
        warmup_ms: timed.warmup_ms,
        median_ms,
        min_ms,
        samples_per_s: batch as f64 / (median_ms / 1e3),
        forward_gmacs_per_sample: forward_gmacs,
        train_gmacs_per_step: train_gmacs,
        gmac_per_s: train_gmacs / (median_ms / 1e3),
        mac_convention: MAC_CONVENTION,
        peak_rss_mib,
        peak_memory: peak_note,
        loss_first: timed.loss_first,
        loss_last: timed.loss_last,
    })
}

pub(crate) fn net_kind(net: Network) -> NetKind {
    match net {
        Network::Temporal => NetKind::Temporal,
        Network::Spatial => NetKind::Spatial,
    }
}

/// Wall-clock times of the steps and the losses they returned.
struct StepTimes {
    warmup_ms: f64,
    /// Timed steps, in order.
    times_ms: Vec<f64>,
    loss_first: f64,
    loss_last: f64,
}

/// The median of `values` (the mean of the middle two for an even count); `None` when empty.
fn median(values: &[f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let mid = sorted.len() / 2;
    Some(if sorted.len().is_multiple_of(2) {
        (sorted[mid - 1] + sorted[mid]) / 2.0
    } else {
        sorted[mid]
    })
}

/// `VmHWM` (peak resident set size) in KiB from the text of `/proc/<pid>/status`.
fn parse_vm_hwm_kib(status: &str) -> Option<u64> {
    let rest = status
        .lines()
        .find_map(|line| line.strip_prefix("VmHWM:"))?;
    let mut parts = rest.split_whitespace();
    let value = parts.next()?.parse::<u64>().ok()?;
    match parts.next() {
        Some(unit) if unit.eq_ignore_ascii_case("kb") => Some(value),
        _ => None,
    }
}

/// Peak memory of the run: the process's peak resident set on Linux for CPU devices; on GPU
/// devices device memory is not measured (the host RSS would not show it).
fn peak_memory(gpu: bool) -> (Option<f64>, &'static str) {
    if gpu {
        return (None, "not measured (GPU device)");
    }
    let kib = std::fs::read_to_string("/proc/self/status")
        .ok()
        .as_deref()
        .and_then(parse_vm_hwm_kib);
    match kib {
        Some(kib) => (
            Some(kib as f64 / 1024.0),
            "process peak resident set (VmHWM)",
        ),
        None => (None, "unknown"),
    }
}

/// Whether a device name is a GPU backend.
fn is_gpu(name: &str) -> bool {
    let lower = name.trim().to_ascii_lowercase();
    let base = lower.split(':').next().unwrap_or("");
    matches!(base, "wgpu" | "cuda")
}

/// A deterministic value in [0, 1) for element `i` of stream `stream` (SplitMix64's finaliser).
fn unit_value(stream: u64, i: usize) -> f32 {
    let mut z = (i as u64)
        .wrapping_add(stream.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    // The top 24 bits: exact in f32, and strictly below 1.
    (z >> 40) as f32 / (1u64 << 24) as f32
}

/// The shape of the random batch, `[B, C, H, W]` with `C` given per tensor.
#[derive(Clone, Copy)]
pub(crate) struct Shape {
    pub(crate) batch: usize,
    pub(crate) height: usize,
    pub(crate) width: usize,
}

impl Shape {
    fn tensor(self, channels: usize, data: Vec<f32>, device: &Device) -> Tensor<4> {
        Tensor::from_data(
            TensorData::new(data, [self.batch, channels, self.height, self.width]),
            device,
        )
    }

    fn len(self, channels: usize) -> usize {
        self.batch * channels * self.height * self.width
    }

    /// Inverse depths in [0.1, 1).
    fn inverse_depth(self, stream: u64) -> Vec<f32> {
        (0..self.len(1))
            .map(|i| 0.1 + 0.9 * unit_value(stream, i))
            .collect()
    }

    /// Colours in [0, 1).
    fn colour(self, stream: u64) -> Vec<f32> {
        (0..self.len(3)).map(|i| unit_value(stream, i)).collect()
    }

    /// `depth × (1 + u)` with `u` uniform in ±`spread`/2.
    fn perturbed(depth: &[f32], stream: u64, spread: f32) -> Vec<f32> {
        depth
            .iter()
            .enumerate()
            .map(|(i, &d)| d * (1.0 + spread * (unit_value(stream, i) - 0.5)))
            .collect()
    }

    fn ones(self) -> Vec<f32> {
        vec![1.0; self.len(1)]
    }

    pub(crate) fn theta_batch(self, device: &Device) -> ThetaBatch {
        let depth = self.inverse_depth(1);
        let prior = Self::perturbed(&depth, 2, 0.1);
        let gt = Self::perturbed(&depth, 3, 0.04);
        ThetaBatch {
            depth: self.tensor(1, depth, device),
            rgb: self.tensor(3, self.colour(4), device),
            prior_depth: self.tensor(1, prior, device),
            prior_rgb: self.tensor(3, self.colour(5), device),
            gt: self.tensor(1, gt, device),
            mask: self.tensor(1, self.ones(), device),
        }
    }

    pub(crate) fn phi_batch(self, device: &Device) -> PhiBatch {
        let depth = self.inverse_depth(1);
        let gt = Self::perturbed(&depth, 3, 0.04);
        PhiBatch {
            depth: self.tensor(1, depth, device),
            rgb: self.tensor(3, self.colour(4), device),
            gt: self.tensor(1, gt, device),
            mask: self.tensor(1, self.ones(), device),
        }
    }
}

/// One optimiser step as burn-train's training loop makes it, run to completion: the loss is
/// read back and the device synchronised, so asynchronous devices are timed in full.
fn step<M>(
    learner: &mut Learner<M>,
    batch: <M as TrainStep>::Input,
    device: &Device,
) -> Result<f64, StepFailure>
where
    M: LearnerModel + TrainStep<Output = StepOutput>,
{
    let output = learner.train_step(batch);
    learner.lr_step();
    learner.optimizer_step(output.grads);
    let loss = output
        .item
        .loss
        .try_into_scalar::<f64>()
        .map_err(|e| StepFailure::ReadLoss(e.to_string()))?;
    device
        .sync()
        .map_err(|e| StepFailure::Sync(e.to_string()))?;
    Ok(loss)
}

/// One untimed warm-up step, then `steps` timed ones, with Adam configured as `tcod train`
/// configures it for `recipe`.
fn time_steps<M>(
    model: M,
    batch: <M as TrainStep>::Input,
    recipe: &Recipe,
    steps: usize,
    device: &Device,
    on_step: &mut impl FnMut(),
) -> Result<StepTimes, StepError>
where
    M: LearnerModel + TrainStep<Output = StepOutput>,
    <M as TrainStep>::Input: Clone,
{
    let mut learner = Learner::new(model, recipe.adam().init(), recipe.learning_rate);
    let start = Instant::now();
    let loss_first = step(&mut learner, batch.clone(), device).map_err(StepError::Warmup)?;
    let warmup_ms = start.elapsed().as_secs_f64() * 1e3;
    on_step();
    let mut times_ms = Vec::with_capacity(steps);
    let mut loss_last = loss_first;
    for index in 0..steps {
        let start = Instant::now();
        loss_last =
            step(&mut learner, batch.clone(), device).map_err(|source| StepError::Timed {
                index: index + 1,
                source,
            })?;
        times_ms.push(start.elapsed().as_secs_f64() * 1e3);
        on_step();
    }
    Ok(StepTimes {
        warmup_ms,
        times_ms,
        loss_first,
        loss_last,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0]), Some(3.0));
        assert_eq!(median(&[5.0, 1.0, 3.0]), Some(3.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn vm_hwm_is_read_from_a_status_text() {
        let status =
            "Name:\ttcod\nVmPeak:\t  900000 kB\nVmHWM:\t  123456 kB\nVmRSS:\t  100000 kB\n";
        assert_eq!(parse_vm_hwm_kib(status), Some(123_456));
        assert_eq!(parse_vm_hwm_kib("VmRSS:\t 1 kB\n"), None);
        assert_eq!(parse_vm_hwm_kib("VmHWM:\t lots kB\n"), None);
        assert_eq!(parse_vm_hwm_kib("VmHWM:\t 12 MB\n"), None);
    }

    #[test]
    fn gpu_names_are_recognised() {
        assert!(is_gpu("cuda:1"));
        assert!(is_gpu("WGPU"));
        assert!(!is_gpu("flex"));
        assert!(!is_gpu("ndarray"));
    }

    #[test]
    fn sizes_are_checked() {
        assert!(check_sizes(1, 64, 64, 1).is_ok());
        assert!(matches!(
            check_sizes(1, 64, 64, 0),
            Err(TrainBenchError::NoSteps)
        ));
        assert!(matches!(
            check_sizes(0, 64, 64, 1),
            Err(TrainBenchError::NoBatch)
        ));
        assert!(matches!(
            check_sizes(2, 1 << 15, 1 << 15, 1),
            Err(TrainBenchError::TooLarge { batch: 2, .. })
        ));
        assert!(matches!(
            check_sizes(usize::MAX, 2, 2, 1),
            Err(TrainBenchError::TooLarge { .. })
        ));
    }

    #[test]
    fn a_small_run_reports_every_step() {
        let options = TrainBenchOptions {
            net: Network::Spatial,
            batch: 1,
            height: 32,
            width: 32,
            steps: 2,
            device: Device::flex(),
            device_name: "flex".into(),
        };
        let mut calls = 0;
        let report = bench_train_with_progress(&options, || calls += 1).unwrap();
        assert_eq!(calls, options.total_steps());
        assert_eq!((report.net, report.device.as_str()), ("spatial", "flex"));
        assert_eq!((report.batch, report.height, report.width), (1, 32, 32));
        assert_eq!(report.steps, 2);
        assert!(report.min_ms > 0.0 && report.min_ms <= report.median_ms);
        let forward = complexity(NetKind::Spatial, 32, 32).macs as f64 / 1e9;
        assert_eq!(report.forward_gmacs_per_sample, forward);
        assert_eq!(report.train_gmacs_per_step, 3.0 * forward);
        assert!(report.loss_first.is_finite() && report.loss_last.is_finite());
        assert!(matches!(
            bench_train(&TrainBenchOptions {
                steps: 0,
                ..options
            }),
            Err(TrainBenchError::NoSteps)
        ));
    }

    #[test]
    fn random_values_are_deterministic_and_in_range() {
        let shape = Shape {
            batch: 2,
            height: 5,
            width: 7,
        };
        let depth = shape.inverse_depth(1);
        assert_eq!(depth, shape.inverse_depth(1));
        assert_ne!(depth, shape.inverse_depth(2));
        assert!(depth.iter().all(|&d| (0.1..1.0).contains(&d)));
        assert!(shape.colour(4).iter().all(|&c| (0.0..1.0).contains(&c)));
        let prior = Shape::perturbed(&depth, 2, 0.1);
        assert!(prior
            .iter()
            .zip(&depth)
            .all(|(&p, &d)| (p / d - 1.0).abs() <= 0.05 + 1e-6));
    }
}
