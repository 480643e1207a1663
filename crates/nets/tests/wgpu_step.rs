//! One training step of Θ and of Φ — forward, loss, backward, a gradient step — on wgpu against
//! burn-flex from the same weights and batch (issue 17). The batch is one 112×144 sample, where
//! Θ's full-resolution layer norms hold 387,072 values per group (beyond the 2¹⁸ that burn-wgpu
//! reduces right).
//!
//! The step is plain SGD, so the update is the gradient itself and "agree" is well conditioned.
//! Adam's first step, `−lr·g/(|g| + ε)`, is not: it scales every gradient up to about `±lr`, so
//! rounding noise in a gradient near zero (a conv bias before a norm that removes its shift)
//! becomes a full step whose size depends on the backend's summation order. Judged on Adam's
//! update, Θ agreed within 1.2e-6 on one machine's lavapipe and missed by 5.9e-4 on CI's,
//! while flex and ndarray (both CPU) disagreed by 1.5e-4 — a measure of the optimiser's
//! conditioning, not of the backends. Adam itself is elementwise burn code, the same on every
//! backend.
//!
//! So the loss must agree within 1e-4, and the update (new − old weights, on the scale of the
//! largest update) within 1e-4 or, where the CPU backends themselves disagree more, within 3×
//! their disagreement (ndarray is compiled into the workspace's test build).
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use std::collections::BTreeMap;

use burn::module::Module;
use burn::optim::{GradientsParams, Optimizer, SgdConfig};
use burn::tensor::{Tensor, TensorData};
use common::wgpu_device;
use tcod_nets::losses::{aleatoric, temporal_loss_terms};
use tcod_nets::weights::{read_checkpoint, HostTensor, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

const BATCH: usize = 1;
const SIZE: [usize; 2] = [112, 144];
/// Relative agreement of the loss and of each updated weight tensor.
const TOLERANCE: f64 = 1e-4;
/// One: the update is then minus the gradient, far above the weights' own rounding.
const LEARNING_RATE: f64 = 1.0;
/// The networks' initialisation (burn-flex's generator), so that runs are reproducible.
const SEED: u64 = 17;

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

/// The CPU backends' own disagreement on the step: ndarray's update against flex's.
#[cfg(feature = "ndarray")]
#[allow(deprecated)] // burn-ndarray is deprecated, and it is the independent CPU backend we have
fn cpu_disagreement(
    old: &BTreeMap<String, HostTensor>,
    flex: &BTreeMap<String, HostTensor>,
    ndarray_step: impl FnOnce(&Device) -> (f64, BTreeMap<String, HostTensor>),
) -> f64 {
    let (_, ndarray) = ndarray_step(&Device::ndarray());
    update_difference(old, &ndarray, flex)
}

#[cfg(not(feature = "ndarray"))]
fn cpu_disagreement(
    _: &BTreeMap<String, HostTensor>,
    _: &BTreeMap<String, HostTensor>,
    _: impl FnOnce(&Device) -> (f64, BTreeMap<String, HostTensor>),
) -> f64 {
    eprintln!("note: ndarray not compiled in; the update must agree within 1e-4");
    0.0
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
    let (loss_wgpu, weights_wgpu) = step(net.clone(), wgpu);
    let loss_difference = relative(loss_wgpu, loss_flex);
    let update = update_difference(&initial, &weights_wgpu, &weights_flex);
    // The (slow) ndarray step only when the strict bound is missed.
    let floor = if update > TOLERANCE {
        cpu_disagreement(&initial, &weights_flex, |device| step(net, device))
    } else {
        0.0
    };
    let (weight_difference, key) = worst_tensor_difference(&weights_wgpu, &weights_flex);
    eprintln!(
        "{name} step: loss {loss_flex:.6} (flex) vs {loss_wgpu:.6} (wgpu), relative \
         {loss_difference:.2e}; update wgpu vs flex {update:.2e}, ndarray vs flex {floor:.2e} \
         (0: not needed); \
         worst weight tensor {key}: {weight_difference:.2e}"
    );
    assert!(
        loss_difference <= TOLERANCE,
        "{name} loss: {loss_difference}"
    );
    // Never looser than 5e-2 of the step, however far the CPU backends drift apart.
    let allowed = TOLERANCE.max(3.0 * floor).min(5e-2);
    assert!(
        update <= allowed,
        "{name} update differs by {update:.2e} (allowed {allowed:.2e})"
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
    Device::flex().seed(SEED);
    let net = TemporalFusionNet::new(NormKind::Layer, &Device::flex());
    let save = |net: &TemporalFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Θ", net, save, theta_step, &wgpu);
}

#[test]
fn a_phi_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    Device::flex().seed(SEED);
    let net = SpatialFusionNet::new(NormKind::Instance, &Device::flex());
    let save = |net: &SpatialFusionNet, path: &std::path::Path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    };
    check_step("Φ", net, save, phi_step, &wgpu);
}
