//! One SGD training step of Θ and of Φ from seeded weights on a fixed batch, and the distances
//! between two steps: what `wgpu_step.rs` (wgpu against flex) and `train_step.rs` (tcod's
//! training kernels against burn's) compare.

use std::collections::BTreeMap;

use burn::module::Module;
use burn::optim::{GradientsParams, SgdConfig};
use burn::tensor::{Tensor, TensorData};
use tcod_nets::losses::{aleatoric, temporal_loss_terms};
use tcod_nets::weights::{read_checkpoint, HostTensor, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, SpatialFusionNet, TemporalFusionNet};

pub const BATCH: usize = 1;
pub const SIZE: [usize; 2] = [112, 144];
/// One: the update is then minus the gradient, far above the weights' own rounding.
pub const LEARNING_RATE: f64 = 1.0;
/// The networks' initialisation (burn-flex's generator), so that runs are reproducible.
pub const SEED: u64 = 17;
/// The rounding-sized change of the colour input that measures a step's own sensitivity:
/// about five f32 ulps.
pub const PERTURBATION: f64 = 3e-7;
/// The smallest bound on the difference of two updates, on the scale of the step.
pub const UPDATE_FLOOR: f64 = 1e-2;

/// Seeds burn-flex's generator and builds a network from it, one test at a time: the
/// generator is global, so two tests initialising side by side would draw each other's
/// numbers and get a different network on every run.
pub fn seeded<N>(build: impl FnOnce() -> N) -> N {
    static GENERATOR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = GENERATOR
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    Device::flex().seed(SEED);
    build()
}

pub fn field(channels: usize, seed: usize, low: f32, high: f32) -> Vec<f32> {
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

pub fn tensor(data: &[f32], channels: usize, device: &Device) -> Tensor<4> {
    let [height, width] = SIZE;
    Tensor::from_data(
        TensorData::new(data.to_vec(), [BATCH, channels, height, width]),
        device,
    )
}

/// The batch, on the host: depth, rgb, prior depth, prior rgb, ground truth, mask.
pub fn batch() -> [(Vec<f32>, usize); 6] {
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
pub fn saved(save: impl FnOnce(&std::path::Path)) -> BTreeMap<String, HostTensor> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("net.safetensors");
    save(&path);
    read_checkpoint(&path).unwrap().tensors
}

/// max |Δa − Δb| over every weight, over max |Δb| over every weight (Δ = new − old): how far
/// apart two backends' steps are, on the scale of the step.
pub fn update_difference(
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
pub fn update_l2_difference(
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

/// The worst relative difference over the tensors: max |a − b| / max |b| per tensor.
pub fn worst_tensor_difference(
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

pub fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// One SGD step of Θ on `device`'s autodiff version: the loss and the updated weights.
pub fn theta_step(net: TemporalFusionNet, device: &Device) -> (f64, BTreeMap<String, HostTensor>) {
    theta_step_scaled(net, device, 1.0)
}

/// [`theta_step`] with the colour input scaled by `rgb_scale` (a rounding-sized change, to
/// measure how much the step itself moves).
pub fn theta_step_scaled(
    net: TemporalFusionNet,
    device: &Device,
    rgb_scale: f64,
) -> (f64, BTreeMap<String, HostTensor>) {
    let device = device.clone().autodiff();
    let net = net.to_device(&device).train();
    let [d, c, pd, pc, gt, mask] = batch().map(|(data, channels)| tensor(&data, channels, &device));
    let c = c.mul_scalar(rgb_scale);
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

pub fn phi_step(net: SpatialFusionNet, device: &Device) -> (f64, BTreeMap<String, HostTensor>) {
    phi_step_scaled(net, device, 1.0)
}

/// [`phi_step`] with the colour input scaled by `rgb_scale`.
pub fn phi_step_scaled(
    net: SpatialFusionNet,
    device: &Device,
    rgb_scale: f64,
) -> (f64, BTreeMap<String, HostTensor>) {
    let device = device.clone().autodiff();
    let net = net.to_device(&device).train();
    let [d, c, _, _, gt, mask] = batch().map(|(data, channels)| tensor(&data, channels, &device));
    let c = c.mul_scalar(rgb_scale);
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

/// The bounds (largest difference, L2) on how far a step may be from `reference` on the scale
/// of the step: twice how far `reference` itself moves when its colour input is scaled by
/// 1 + [`PERTURBATION`] (`perturbed`), and at least [`UPDATE_FLOOR`]. Φ's step moved by 7e-3 to
/// 1.7e-2 that way in the runs measured (its instance norms over the 7×9 values of the deepest
/// level amplify rounding), Θ's by 1.5e-5.
pub fn update_bounds(
    initial: &BTreeMap<String, HostTensor>,
    reference: &BTreeMap<String, HostTensor>,
    perturbed: &BTreeMap<String, HostTensor>,
) -> (f64, f64) {
    (
        (2.0 * update_difference(initial, perturbed, reference)).max(UPDATE_FLOOR),
        (2.0 * update_l2_difference(initial, perturbed, reference)).max(UPDATE_FLOOR),
    )
}
