//! Θ and Φ on wgpu against burn-flex (which matches the PyTorch reference, `parity.rs`) at
//! sizes that are multiples of 16, odd sizes that are padded, and 256×320, where Θ's and Φ's
//! outer layer norms hold far more than 2¹⁸ values per group (issue 17: they were wrong on
//! wgpu beyond that). The release-layout weights are layer-norm networks; an instance-norm Φ
//! (random weights, the same on both devices) covers the other norm.
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter or without
//! `../shared/reference/parity` the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use burn::module::Module;
use burn::tensor::{Tensor, TensorData};
use common::{parity_dir, to_vec, wgpu_device};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

/// `[height, width]`: exact multiples of 16, odd sizes padded to them, and a large one.
const SIZES: [[usize; 2]; 3] = [[64, 96], [70, 101], [256, 320]];

/// Largest |wgpu − flex| / max(|flex|, 1).
const TOLERANCE: f32 = 1e-4;

/// A smooth field with some texture in `[low, high]`, the same on every run.
fn field(
    channels: usize,
    [height, width]: [usize; 2],
    seed: usize,
    low: f32,
    high: f32,
) -> Vec<f32> {
    (0..channels * height * width)
        .map(|i| {
            let (c, y, x) = (i / (height * width), (i / width) % height, i % width);
            let t = (seed + c) as f32;
            let smooth = ((x as f32 * 0.05 + t).sin() * (y as f32 * 0.07 - t).cos() + 1.0) / 2.0;
            let texture = ((i * 2654435761 + seed * 97) % 1000) as f32 / 1000.0;
            low + (high - low) * (0.8 * smooth + 0.2 * texture)
        })
        .collect()
}

fn tensor(
    data: &[f32],
    channels: usize,
    [height, width]: [usize; 2],
    device: &Device,
) -> Tensor<4> {
    Tensor::from_data(
        TensorData::new(data.to_vec(), [1, channels, height, width]),
        device,
    )
}

fn max_relative(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f32::max)
}

fn theta_difference(flex: &TemporalFusionNet, wgpu: &TemporalFusionNet, size: [usize; 2]) -> f32 {
    let inputs = [
        (field(1, size, 1, 0.2, 1.0), 1),
        (field(3, size, 2, 0.0, 1.0), 3),
        (field(1, size, 3, 0.2, 1.0), 1),
        (field(3, size, 4, 0.0, 1.0), 3),
    ];
    let run = |net: &TemporalFusionNet, device: &Device| {
        let [d, c, pd, pc] = inputs
            .each_ref()
            .map(|(data, channels)| tensor(data, *channels, size, device));
        to_vec(net.forward_padded(d, c, pd, pc).unwrap())
    };
    max_relative(&run(wgpu, &wgpu.device()), &run(flex, &Device::flex()))
}

fn phi_difference(flex: &SpatialFusionNet, wgpu: &SpatialFusionNet, size: [usize; 2]) -> f32 {
    let mut input = field(1, size, 5, 0.2, 1.0);
    input.extend(field(3, size, 6, 0.0, 1.0));
    let run = |net: &SpatialFusionNet, device: &Device| {
        to_vec(net.forward_padded(tensor(&input, 4, size, device)).unwrap())
    };
    max_relative(&run(wgpu, &wgpu.device()), &run(flex, &Device::flex()))
}

#[test]
fn release_theta_on_wgpu_matches_flex_at_every_size() {
    let (Some(device), Some(dir)) = (wgpu_device(), parity_dir()) else {
        return;
    };
    let path = dir.join("temporal_release_layout.pt");
    let flex = TemporalFusionNet::load(&path, &Device::flex()).unwrap();
    let wgpu = TemporalFusionNet::load(&path, &device).unwrap();
    assert_eq!(wgpu.norm(), NormKind::Layer);
    for size in SIZES {
        let difference = theta_difference(&flex, &wgpu, size);
        eprintln!("Θ (layer norm) {size:?}: max relative difference {difference:.2e}");
        assert!(difference <= TOLERANCE, "Θ at {size:?}: {difference}");
    }
}

#[test]
fn release_phi_on_wgpu_matches_flex_at_every_size() {
    let (Some(device), Some(dir)) = (wgpu_device(), parity_dir()) else {
        return;
    };
    let path = dir.join("spatial_release_layout.pt");
    let flex = SpatialFusionNet::load(&path, &Device::flex()).unwrap();
    let wgpu = SpatialFusionNet::load(&path, &device).unwrap();
    assert_eq!(wgpu.norm(), NormKind::Layer);
    for size in SIZES {
        let difference = phi_difference(&flex, &wgpu, size);
        eprintln!("Φ (layer norm) {size:?}: max relative difference {difference:.2e}");
        assert!(difference <= TOLERANCE, "Φ at {size:?}: {difference}");
    }
}

#[test]
fn instance_norm_phi_on_wgpu_matches_flex() {
    let Some(device) = wgpu_device() else { return };
    let flex = SpatialFusionNet::new(NormKind::Instance, &Device::flex());
    let wgpu = flex.clone().to_device(&device);
    assert_eq!(wgpu.norm(), NormKind::Instance);
    for size in [[70, 101], [256, 320]] {
        let difference = phi_difference(&flex, &wgpu, size);
        eprintln!("Φ (instance norm) {size:?}: max relative difference {difference:.2e}");
        assert!(difference <= TOLERANCE, "Φ at {size:?}: {difference}");
    }
}
