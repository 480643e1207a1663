//! One training step of Θ and of Φ — forward, loss, backward, Adam — on wgpu against burn-flex
//! from the same weights and batch: the loss and every updated weight agree (issue 17). The
//! batch is 2 × 112×144, where Θ's full-resolution layer norms hold 387,072 values per group
//! (beyond the 2¹⁸ that burn-wgpu reduces right) and its batch norms reduce 2·56·72 per channel.
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use std::collections::BTreeMap;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Tensor, TensorData};
use common::wgpu_device;
use tcod_nets::losses::{aleatoric, temporal_loss_terms};
use tcod_nets::weights::{read_checkpoint, HostTensor, SafetensorsOptions};
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

const BATCH: usize = 2;
const SIZE: [usize; 2] = [112, 144];
/// Relative agreement of the loss and of each updated weight tensor.
const TOLERANCE: f64 = 1e-4;
/// Larger than the paper's rates so that one step moves the weights measurably.
const LEARNING_RATE: f64 = 1e-3;
/// Adam's ε. Its first step is `−lr·g/(|g| + ε)`: with the default 1e-8 that is `±lr` wherever
/// |g| ≫ ε, so a gradient that is zero in exact arithmetic (a conv bias just before an
/// instance or batch norm, whose per-channel shift the norm removes) is rounding noise whose
/// sign — and so a full `±lr` step — differs between backends. With ε = 1e-3 the step is a
/// smooth function of the gradient and noise-level gradients move nothing.
const ADAM_EPSILON: f32 = 1e-3;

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

/// The worst relative difference of the updates `new − old` over the tensors that moved on
/// flex: max |Δa − Δb| / max |Δb| per tensor; tensors whose flex update stays below 1e-3 of
/// the learning rate (no real gradient) are skipped.
fn worst_update_difference(
    old: &BTreeMap<String, HostTensor>,
    a: &BTreeMap<String, HostTensor>,
    b: &BTreeMap<String, HostTensor>,
) -> (f64, String) {
    let delta = |new: &HostTensor, key: &str| -> Vec<f32> {
        new.data
            .iter()
            .zip(&old[key].data)
            .map(|(n, o)| n - o)
            .collect()
    };
    a.iter()
        .filter_map(|(key, x)| {
            let (da, db) = (delta(x, key), delta(&b[key], key));
            let scale = db.iter().fold(0f32, |m, v| m.max(v.abs())) as f64;
            if scale < 1e-3 * LEARNING_RATE {
                return None;
            }
            let difference = da
                .iter()
                .zip(&db)
                .fold(0f32, |m, (p, q)| m.max((p - q).abs()));
            Some((difference as f64 / scale, key.clone()))
        })
        .fold((0.0, String::new()), |worst, this| {
            if this.0 > worst.0 {
                this
            } else {
                worst
            }
        })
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

/// One Adam step of Θ on `device`'s autodiff version: the loss and the updated weights.
fn theta_step(net: TemporalFusionNet, device: &Device) -> (f64, BTreeMap<String, HostTensor>) {
    let device = device.clone().autodiff();
    let net = net.to_device(&device).train();
    let [d, c, pd, pc, gt, mask] = batch().map(|(data, channels)| tensor(&data, channels, &device));
    let logits = net.forward_logits(d.clone(), c, pd.clone(), pc);
    let loss = temporal_loss_terms(logits, d, pd, gt, mask, None).weighted(1.0, 0.1, 1.0, 0.0);
    let value = loss.clone().try_into_scalar::<f64>().unwrap();
    let grads = GradientsParams::from_grads(loss.backward(), &net);
    let net = AdamConfig::new()
        .with_epsilon(ADAM_EPSILON)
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
    let net = AdamConfig::new()
        .with_epsilon(ADAM_EPSILON)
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
#[ignore = "Θ's step runs on wgpu now (loss 7.3e-8 relative) but the weights differ by up to \
            5.6e-3 and the updates by 1.6e-2 relative (cfeats.0, before a batch norm); \
            issue 17, open"]
fn a_theta_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = TemporalFusionNet::new(NormKind::Layer, &Device::flex());
    let initial = saved(|path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    });
    let (loss_flex, weights_flex) = theta_step(net.clone(), &Device::flex());
    let (loss_wgpu, weights_wgpu) = theta_step(net, &wgpu);
    let (update_difference, update_key) =
        worst_update_difference(&initial, &weights_wgpu, &weights_flex);
    let loss_difference = relative(loss_wgpu, loss_flex);
    let (weight_difference, key) = worst_tensor_difference(&weights_wgpu, &weights_flex);
    eprintln!(
        "Θ step: loss {loss_flex:.6} (flex) vs {loss_wgpu:.6} (wgpu), relative {loss_difference:.2e}; \
         worst weight tensor {key}: {weight_difference:.2e}; worst update {update_key}: \
         {update_difference:.2e}"
    );
    assert!(loss_difference <= TOLERANCE, "Θ loss: {loss_difference}");
    assert!(
        weight_difference <= TOLERANCE,
        "Θ {key}: {weight_difference}"
    );
    // The updates themselves (what one step changes) agree to 1e-3 of their size.
    assert!(
        update_difference <= 1e-3,
        "Θ update of {update_key}: {update_difference}"
    );
}

#[test]
#[ignore = "loss 8e-8 relative, but weights differ by up to 1.7e-2 and updates by 4.5e-2 \
            relative at the U-Net's inner levels; issue 17, open"]
fn a_phi_training_step_on_wgpu_matches_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let net = SpatialFusionNet::new(NormKind::Instance, &Device::flex());
    let initial = saved(|path| {
        net.save_safetensors(path, SafetensorsOptions::default())
            .unwrap()
    });
    let (loss_flex, weights_flex) = phi_step(net.clone(), &Device::flex());
    let (loss_wgpu, weights_wgpu) = phi_step(net, &wgpu);
    let (update_difference, update_key) =
        worst_update_difference(&initial, &weights_wgpu, &weights_flex);
    let loss_difference = relative(loss_wgpu, loss_flex);
    let (weight_difference, key) = worst_tensor_difference(&weights_wgpu, &weights_flex);
    eprintln!(
        "Φ step: loss {loss_flex:.6} (flex) vs {loss_wgpu:.6} (wgpu), relative {loss_difference:.2e}; \
         worst weight tensor {key}: {weight_difference:.2e}; worst update {update_key}: \
         {update_difference:.2e}"
    );
    assert!(loss_difference <= TOLERANCE, "Φ loss: {loss_difference}");
    assert!(
        weight_difference <= TOLERANCE,
        "Φ {key}: {weight_difference}"
    );
    // The updates themselves (what one step changes) agree to 1e-3 of their size.
    assert!(
        update_difference <= 1e-3,
        "Φ update of {update_key}: {update_difference}"
    );
}
