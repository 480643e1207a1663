//! `tcod bench train --profile`: where one optimiser step of Θ or Φ spends its time — the
//! forward (with the loss), the backward and Adam, measured on the real step, and each layer's
//! forward and backward measured by replaying it alone ([`tcod_nets::profile::step`]).

use std::time::Instant;

use burn::module::Module;
use burn::optim::GradientsParams;
use tcod_nets::losses::{aleatoric, temporal_loss_terms};
use tcod_nets::profile::step::{self, LayerReplay, LayerStepTime};
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet, Tensor};

use crate::bench::{check_sizes, net_kind, Shape, TrainBenchError, TrainBenchOptions};
use crate::recipe::{Network, SpatialLossWeights, TemporalLossWeights};
use crate::run::steps::{phi_log_uncertainty, theta_logits};
use crate::Recipe;

/// The measured step and its per-layer split (field names as `--json` writes them).
#[derive(Debug, Clone, serde::Serialize)]
pub struct StepProfile {
    pub net: &'static str,
    pub device: String,
    pub batch: usize,
    pub height: usize,
    pub width: usize,
    /// The fastest of the timed steps: forward and loss, backward, and Adam's update, in ms.
    pub forward_ms: f64,
    pub backward_ms: f64,
    pub optimizer_ms: f64,
    /// Every distinct layer, largest step total first.
    pub layers: Vec<LayerStepTime>,
}

impl StepProfile {
    pub fn step_ms(&self) -> f64 {
        self.forward_ms + self.backward_ms + self.optimizer_ms
    }

    /// Forward and backward of all the step's calls of a family, in ms.
    pub fn family_ms(&self, family: &str) -> (f64, f64) {
        self.layers
            .iter()
            .filter(|layer| layer.family == family)
            .fold((0.0, 0.0), |(forward, backward), layer| {
                let calls = layer.calls as f64;
                (
                    forward + calls * layer.forward_ms,
                    backward + calls * layer.backward_ms,
                )
            })
    }

    /// The families present, largest total first.
    pub fn families(&self) -> Vec<&'static str> {
        let mut families: Vec<&'static str> = self.layers.iter().map(|l| l.family).collect();
        families.sort_unstable();
        families.dedup();
        families.sort_by(|a, b| {
            let total = |f: &str| {
                let (forward, backward) = self.family_ms(f);
                forward + backward
            };
            total(b).total_cmp(&total(a))
        });
        families
    }
}

/// Times `options.steps` steps split into their passes (after one warm-up step), then replays
/// every layer the forward called. `on_progress` is called after each step and each layer.
pub fn profile_train_step(
    options: &TrainBenchOptions,
    mut on_progress: impl FnMut(&str),
) -> Result<StepProfile, TrainBenchError> {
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
    let train_device = device.clone().autodiff();
    let shape = Shape {
        batch,
        height,
        width,
    };
    let failure = |message: String| TrainBenchError::Profile {
        device: device_name.clone(),
        message,
    };
    let (passes, replays) = match net {
        Network::Temporal => {
            let recipe = Recipe::paper_temporal();
            let weights = TemporalLossWeights::default();
            let samples = shape.theta_batch(&train_device);
            let loss = move |net: &TemporalFusionNet| {
                let logits = theta_logits(net, &samples);
                temporal_loss_terms(
                    logits,
                    samples.depth.clone(),
                    samples.prior_depth.clone(),
                    samples.gt.clone(),
                    samples.mask.clone(),
                    None,
                )
                .weighted(weights.l1, weights.bce, weights.gradient, 0.0)
            };
            let net = TemporalFusionNet::new(NormKind::Layer, &train_device);
            time_passes(net, loss, &recipe, steps, &train_device, &mut on_progress)
        }
        Network::Spatial => {
            let recipe = Recipe::paper_spatial();
            let lambda_s = SpatialLossWeights::default().lambda_s;
            let samples = shape.phi_batch(&train_device);
            let loss = move |net: &SpatialFusionNet| {
                let s = phi_log_uncertainty(net, samples.depth.clone(), samples.rgb.clone());
                aleatoric(
                    s,
                    samples.depth.clone(),
                    samples.gt.clone(),
                    samples.mask.clone(),
                    lambda_s,
                )
            };
            let net =
                SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &train_device);
            time_passes(net, loss, &recipe, steps, &train_device, &mut on_progress)
        }
    }
    .map_err(failure)?;
    let layers = step::replay(&replays, &train_device, 2, || on_progress("layers"))
        .map_err(|e| failure(e.to_string()))?;
    Ok(StepProfile {
        net: net_kind(net).name(),
        device: device_name.clone(),
        batch,
        height,
        width,
        forward_ms: passes.forward_ms,
        backward_ms: passes.backward_ms,
        optimizer_ms: passes.optimizer_ms,
        layers,
    })
}

/// The fastest of each pass over the timed steps.
struct PassTimes {
    forward_ms: f64,
    backward_ms: f64,
    optimizer_ms: f64,
}

/// One warm-up step (whose forward is recorded for the replays), then `steps` timed ones, each
/// split into forward + loss, backward and Adam, the device synchronised between them.
fn time_passes<M>(
    mut net: M,
    loss: impl Fn(&M) -> Tensor<1>,
    recipe: &Recipe,
    steps: usize,
    device: &Device,
    on_progress: &mut impl FnMut(&str),
) -> Result<(PassTimes, Vec<LayerReplay>), String>
where
    M: Module,
{
    let mut adam = recipe.adam().init();
    let sync = || device.sync().map_err(|e| e.to_string());
    let mut best = PassTimes {
        forward_ms: f64::INFINITY,
        backward_ms: f64::INFINITY,
        optimizer_ms: f64::INFINITY,
    };
    let mut replays = Vec::new();
    for index in 0..=steps {
        sync()?;
        let start = Instant::now();
        let value = if index == 0 {
            let (value, recorded) = step::record(|| loss(&net));
            replays = recorded;
            value
        } else {
            loss(&net)
        };
        sync()?;
        let forward = start.elapsed();
        let start = Instant::now();
        let gradients = GradientsParams::from_grads(value.backward(), &net);
        sync()?;
        let backward = start.elapsed();
        let start = Instant::now();
        net = adam.step(recipe.learning_rate, net, gradients);
        sync()?;
        let optimizer = start.elapsed();
        if index > 0 {
            best.forward_ms = best.forward_ms.min(forward.as_secs_f64() * 1e3);
            best.backward_ms = best.backward_ms.min(backward.as_secs_f64() * 1e3);
            best.optimizer_ms = best.optimizer_ms.min(optimizer.as_secs_f64() * 1e3);
        }
        on_progress("steps");
    }
    Ok((best, replays))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_profile_covers_the_layers_of_phi() {
        let options = TrainBenchOptions {
            net: Network::Spatial,
            batch: 1,
            height: 32,
            width: 32,
            steps: 1,
            device: Device::flex(),
            device_name: "flex".into(),
        };
        let profile = profile_train_step(&options, |_| {}).unwrap();
        assert!(profile.forward_ms > 0.0 && profile.backward_ms > 0.0);
        // Φ at 32×32: convolutions, norms, pools, resizes, cats and ReLUs all appear, and every
        // layer was called at least once with positive times. No pad: on flex the reflection
        // is folded into tcod's training convolution (nets' ops/train_conv).
        for family in ["conv", "norm", "pool", "resize", "cat", "activation"] {
            assert!(profile.families().contains(&family), "{family} missing");
        }
        assert!(
            !profile.families().contains(&"pad"),
            "a separate pad on flex"
        );
        assert!(profile
            .layers
            .iter()
            .all(|l| l.calls >= 1 && l.forward_ms > 0.0 && l.backward_ms > 0.0));
        // Every convolution and norm of Φ is counted once per call.
        let count = |family: &str| -> usize {
            profile
                .layers
                .iter()
                .filter(|l| l.family == family)
                .map(|l| l.calls)
                .sum()
        };
        let list = tcod_nets::complexity::layers(tcod_nets::NetKind::Spatial);
        assert_eq!(count("conv"), list.convs.len());
        assert_eq!(count("norm"), list.norms.len());
    }
}
