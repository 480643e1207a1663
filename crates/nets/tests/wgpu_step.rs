//! One training step of Θ and of Φ — forward, loss, backward, a gradient step — on wgpu against
//! burn-flex from the same weights and batch (issue 17). The batch is one 112×144 sample, where
//! Θ's full-resolution layer norms hold 387,072 values per group (beyond the 2¹⁸ that burn-wgpu
//! reduces right).
//!
//! The step is plain SGD, so the update is the gradient itself. Adam's first step,
//! `−lr·g/(|g| + ε)`, scales every gradient up to about `±lr`, so rounding noise in a gradient
//! near zero (a conv bias before a norm that removes its shift) becomes a full step: judged on
//! Adam's update, Θ missed a bound of 3× the CPU backends' own disagreement on CI's lavapipe
//! (5.9e-4 against flex, ndarray 1.5e-4). Adam itself is elementwise burn code, the same on
//! every backend.
//!
//! What "agree" can mean was measured on this step: f32 rounding alone moves it by up to
//! 5e-3 of the step, by an amount that changes with the initialisation (Φ: flex against
//! ndarray, two CPU backends, 4.8e-3; wgpu against flex 6e-4 to 2.5e-3, and up to 2.9e-3 in
//! L2, over the initialisations tried; Θ 2e-6 to 1.1e-4). The initialisation is seeded and
//! drawn one test at a time, so a run is reproducible. The backend defects this test exists for are far larger (issue 17: burn's
//! GroupNorm on wgpu 0.56 off, the N·H·W bias sum 6 % off), and every layer form alone is held
//! to 8e-6 in `wgpu_backward.rs`. So the loss must agree within 1e-4 and the update, by its
//! largest difference and in L2, within 1e-2 of the step.
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use std::collections::BTreeMap;

use burn::module::Module;
use burn::optim::{GradientsParams, SgdConfig};
use burn::tensor::{Tensor, TensorData};
use common::wgpu_device;
use tcod_nets::losses::{aleatoric, temporal_loss_terms};
use tcod_nets::weights::{read_checkpoint, HostTensor, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

const BATCH: usize = 1;
const SIZE: [usize; 2] = [112, 144];
/// Relative agreement of the loss.
const LOSS_TOLERANCE: f64 = 1e-4;
/// Agreement of the update, on the scale of the step (the module doc says why).
const UPDATE_TOLERANCE: f64 = 1e-2;
/// One: the update is then minus the gradient, far above the weights' own rounding.
const LEARNING_RATE: f64 = 1.0;
/// The networks' initialisation (burn-flex's generator), so that runs are reproducible.
const SEED: u64 = 17;

/// Seeds burn-flex's generator and builds a network from it, one test at a time: the
/// generator is global, so two tests initialising side by side would draw each other's
/// numbers and get a different network on every run.
fn seeded<N>(build: impl FnOnce() -> N) -> N {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = GENERATOR
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    Device::flex().seed(SEED);
    build()
}

fn field(channels: usize, seed: usize, low: f32, high: f32) -> Vec<f32> {
    let [height, width] = SIZE;
    (0..BATCH * channels * height * width)
        .map(|i| {
            let (y, x) = ((i / width) % height, i % width);
            let t = (seed + i / (height * width)) as f32;
            let smooth = ((x as f32 * 0.05 + t).sin() * (y as f32 * 0.07 - t).cos() + 1.0) / 2.0;
            let texture = ((i * 2654435761 + seed * 97) % 1000) as f32 / 1000.0;
            low + (high - low) * (0.8 * smooth + 0.2 * texture)
        })
        .collect()
}

fn tensor(data: &[f32], channels: usize, device: &Device) -> Tensor<4> {
    let [height, width] = SIZE;
    Tensor::from_data(
        TensorData::new(data.to_vec(), [BATCH, channels, height, width]),
        device,
    )
}

/// The batch, on the host: depth, rgb, prior depth, prior rgb, ground truth, mask.
fn batch() -> [(Vec<f32>, usize); 6] {
    let depth = field(1, 1, 0.2, 1.0);
    let gt: Vec<f32> = depth
        .iter()
        .zip(field(1, 7, 0.9, 1.1))
        .map(|(d, f)| d * f)
        .collect();
    let mask = field(1, 8, 0.0, 1.0)
        .iter()
        .map(|v| if *v > 0.1 { 1.0 } else { 0.0 })
        .collect();
    [
        (depth, 1),
        (field(3, 2, 0.0, 1.0), 3),
        (field(1, 3, 0.2, 1.0), 1),
        (field(3, 4, 0.0, 1.0), 3),
        (gt, 1),
        (mask, 1),
    ]
}

/// Every tensor of a saved network by its release key.
fn saved(save: impl FnOnce(&std::path::Path)) -> BTreeMap<String, HostTensor> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("net.safetensors");
    save(&path);
    read_checkpoint(&path).unwrap().tensors
}

/// max |Δa − Δb| over every weight, over max |Δb| over every weight (Δ = new − old): how far
/// apart two backends' steps are, on the scale of the step.
fn update_difference(
    old: &BTreeMap<String, HostTensor>,
    a: &BTreeMap<String, HostTensor>,
    b: &BTreeMap<String, HostTensor>,
) -> f64 {
    let (mut difference, mut scale) = (0f32, 0f32);
    for (key, x) in a {
        for ((p, q), o) in x.data.iter().zip(&b[key].data).zip(&old[key].data) {
            difference = difference.max((p - q).abs());
            scale = scale.max((q - o).abs());
        }
    }
    difference as f64 / scale.max(1e-30) as f64
}

/// ‖Δa − Δb‖₂ / ‖Δb‖₂ over every weight: the two steps' distance relative to the step's length.
fn update_l2_difference(
    old: &BTreeMap<String, HostTensor>,
    a: &BTreeMap<String, HostTensor>,
    b: &BTreeMap<String, HostTensor>,
) -> f64 {
    let (mut difference, mut length) = (0f64, 0f64);
    for (key, x) in a {
        for ((p, q), o) in x.data.iter().zip(&b[key].data).zip(&old[key].data) {
            difference += ((p - q) as f64).powi(2);
            length += ((q - o) as f64).powi(2);
        }
    }
    (difference / length.max(1e-300)).sqrt()
}

/// Checks one network's step on wgpu against flex and prints the figures.
fn check_step<N: Clone>(
    name: &str,
    net: N,
    save: impl Fn(&N, &std::path::Path),
    step: impl Fn(N, &Device) -> (f64, BTreeMap<String, HostTensor>),
    wgpu: &Device,
) {
    let initial = saved(|path| save(&net, path));
    let (loss_flex, weights_flex) = step(net.clone(), &Device::flex());
    let (loss_wgpu, weights_wgpu) = step(net, wgpu);
    let loss_difference = relative(loss_wgpu, loss_flex);
    let update = update_difference(&initial, &weights_wgpu, &weights_flex);
    let update_l2 = update_l2_difference(&initial, &weights_wgpu, &weights_flex);
    let (weight_difference, key) = worst_tensor_difference(&weights_wgpu, &weights_flex);
    eprintln!(
        "{name} step: loss {loss_flex:.6} (flex) vs {loss_wgpu:.6} (wgpu), relative \
         {loss_difference:.2e}; update wgpu vs flex {update:.2e} (largest), {update_l2:.2e} \
         (L2); worst weight tensor {key}: {weight_difference:.2e}"
    );
    assert!(
        loss_difference <= LOSS_TOLERANCE,
        "{name} loss: {loss_difference}"
    );
    assert!(
        update <= UPDATE_TOLERANCE && update_l2 <= UPDATE_TOLERANCE,
        "{name} update differs by {update:.2e} (largest) and {update_l2:.2e} (L2); allowed \
         {UPDATE_TOLERANCE:.0e}"
    );
}

/// The worst relative difference over the tensors: max |a − b| / max |b| per tensor.
fn worst_tensor_difference(
    a: &BTreeMap<String, HostTensor>,
    b: &BTreeMap<String, HostTensor>,
) -> (f64, String) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    a.iter()
        .map(|(key, x)| {
            let y = &b[key];
            let scale = y.data.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12) as f64;
            let difference = x
                .data
                .iter()
                .zip(&y.data)
                .fold(0f32, |m, (p, q)| m.max((p - q).abs())) as f64;
            (difference / scale, key.clone())
        })
        .fold((0.0, String::new()), |worst, this| {
            if this.0 > worst.0 {
                this
            } else {
                worst
            }
        })
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// One SGD step of Θ on `device`'s autodiff version: the loss and the updated weights.
fn theta_step(net: TemporalFusionNet, device: &Device) -> (f64, BTreeMap<String, HostTensor>) {
    let device = device.clone().autodiff();
    let net = net.to_device(&device).train();
    let [d, c, pd, pc, gt, mask] = batch().map(|(data, channels)| tensor(&data, channels, &device));
    let logits = net.forward_logits(d.clone(), c, pd.clone(), pc);
    let loss = temporal_loss_terms(logits, d, pd, gt, mask, None).weighted(1.0, 0.1, 1.0, 0.0);
    let value = loss.clone().try_into_scalar::<f64>().unwrap();
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    let net = SgdConfig::new()
        .init()
        .step(LEARNING_RATE, net, grads)
        .valid();
    let updated = saved(|path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    });
    (value, updated)
}

fn phi_step(net: SpatialFusionNet, device: &Device) -> (f64, BTreeMap<String, HostTensor>) {
    let device = device.clone().autodiff();
    let net = net.to_device(&device).train();
    let [d, c, _, _, gt, mask] = batch().map(|(data, channels)| tensor(&data, channels, &device));
    let s = net.forward(Tensor::cat(vec![d.clone(), c], 1));
    let loss = aleatoric(s, d, gt, mask, 0.03);
    let value = loss.clone().try_into_scalar::<f64>().unwrap();
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    let net = SgdConfig::new()
        .init()
        .step(LEARNING_RATE, net, grads)
        .valid();
    let updated = saved(|path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    });
    (value, updated)
}

#[test]
fn a_theta_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = seeded(|| TemporalFusionNet::new(NormKind::Layer, &Device::flex()));
    let save = |net: &TemporalFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Θ", net, save, theta_step, &wgpu);
}

#[test]
fn a_phi_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = seeded(|| SpatialFusionNet::new(NormKind::Instance, &Device::flex()));
    let save = |net: &SpatialFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Φ", net, save, phi_step, &wgpu);
}
