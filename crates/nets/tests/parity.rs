//! Parity with the PyTorch reference (`../shared/reference/parity`): both networks, loaded from
//! the release-layout `.pt` directly and through tcod's own formats, on every compiled CPU
//! backend (and wgpu when compiled).

mod common;

use std::path::Path;

use common::{max_abs_diff, parity_dir, read_io, to_tensor, to_vec};
use tcod_nets::weights::{AlphaConvention, Precision, SafetensorsOptions};
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

const TOLERANCE: f32 = 1e-4;

fn temporal_error(net: &TemporalFusionNet, dir: &Path, device: &Device) -> f32 {
    let io = read_io(&dir.join("temporal_io.safetensors"));
    let alpha = net.forward(
        to_tensor(&io["obv_depth"], device),
        to_tensor(&io["obv_rgb"], device),
        to_tensor(&io["prior_depth"], device),
        to_tensor(&io["prior_rgb"], device),
    );
    assert_eq!(alpha.dims(), [1, 1, 64, 96]);
    max_abs_diff(&to_vec(alpha), &io["alpha"].data)
}

fn spatial_error(net: &SpatialFusionNet, dir: &Path, device: &Device) -> f32 {
    let io = read_io(&dir.join("spatial_io.safetensors"));
    let s = net.forward(to_tensor(&io["input"], device));
    assert_eq!(s.dims(), [1, 1, 64, 96]);
    max_abs_diff(&to_vec(s), &io["uncertainty"].data)
}

fn parity_from_release_files(device: &Device) {
    let Some(dir) = parity_dir() else { return };
    let temporal = TemporalFusionNet::load(dir.join("temporal_release_layout.pt"), device).unwrap();
    assert_eq!(temporal.norm(), NormKind::Layer);
    let error = temporal_error(&temporal, &dir, device);
    assert!(error <= TOLERANCE, "Θ max abs error {error}");

    let spatial = SpatialFusionNet::load(dir.join("spatial_release_layout.pt"), device).unwrap();
    assert_eq!(spatial.norm(), NormKind::Layer);
    let error = spatial_error(&spatial, &dir, device);
    assert!(error <= TOLERANCE, "Φ max abs error {error}");
}

#[test]
fn parity_flex() {
    parity_from_release_files(&Device::flex());
}

#[cfg(feature = "ndarray")]
#[test]
fn parity_ndarray() {
    parity_from_release_files(&tcod_nets::device_by_name("ndarray").unwrap());
}

/// Small on purpose: in CI wgpu runs on Mesa's software Vulkan (lavapipe), on the CPU:
///
/// ```text
/// apt-get install -y mesa-vulkan-drivers libvulkan1
/// export XDG_RUNTIME_DIR=/tmp/xdg; mkdir -p $XDG_RUNTIME_DIR
/// CARGO_TARGET_DIR=target/wgpu cargo test -p tcod-nets --features wgpu --test parity parity_wgpu
/// ```
#[cfg(feature = "wgpu")]
#[test]
fn parity_wgpu() {
    parity_from_release_files(&tcod_nets::device_by_name("wgpu").unwrap());
}

/// The release convention is `1 − α`: the reference's `alpha_release` is what Θ computes
/// before tcod negates the last convolution.
#[test]
fn release_convention_is_the_complement() {
    let Some(dir) = parity_dir() else { return };
    let io = read_io(&dir.join("temporal_io.safetensors"));
    let complement: Vec<f32> = io["alpha_release"].data.iter().map(|a| 1.0 - a).collect();
    assert!(max_abs_diff(&complement, &io["alpha"].data) < 1e-6);
}

#[test]
fn safetensors_and_burn_record_round_trips_keep_parity() {
    let Some(dir) = parity_dir() else { return };
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let temporal =
        TemporalFusionNet::load(dir.join("temporal_release_layout.pt"), &device).unwrap();
    let spatial = SpatialFusionNet::load(dir.join("spatial_release_layout.pt"), &device).unwrap();

    for convention in [AlphaConvention::Paper, AlphaConvention::Release] {
        let options = SafetensorsOptions {
            precision: Precision::F32,
            convention,
        };
        let path = out
            .path()
            .join(format!("temporal-{}.safetensors", convention.name()));
        temporal.save_safetensors(&path, options).unwrap();
        let reloaded = TemporalFusionNet::load(&path, &device).unwrap();
        let error = temporal_error(&reloaded, &dir, &device);
        assert!(
            error <= TOLERANCE,
            "Θ via safetensors ({convention:?}): {error}"
        );
    }
    let path = out.path().join("spatial.safetensors");
    spatial
        .save_safetensors(&path, SafetensorsOptions::default())
        .unwrap();
    let reloaded = SpatialFusionNet::load(&path, &device).unwrap();
    assert!(spatial_error(&reloaded, &dir, &device) <= TOLERANCE);

    // burn records.
    let path = out.path().join("temporal.bpk");
    temporal.save_record(&path).unwrap();
    let reloaded = TemporalFusionNet::load(&path, &device).unwrap();
    assert!(temporal_error(&reloaded, &dir, &device) <= TOLERANCE);
    let path = out.path().join("spatial.bpk");
    spatial.save_record(&path).unwrap();
    let reloaded = SpatialFusionNet::load(&path, &device).unwrap();
    assert!(spatial_error(&reloaded, &dir, &device) <= TOLERANCE);

    // Half precision loses ~3 decimal digits of every weight; the outputs stay close.
    let path = out.path().join("temporal-f16.safetensors");
    temporal
        .save_safetensors(
            &path,
            SafetensorsOptions {
                precision: Precision::F16,
                convention: AlphaConvention::Paper,
            },
        )
        .unwrap();
    assert!(std::fs::metadata(&path).unwrap().len() < 10_000_000);
    let reloaded = TemporalFusionNet::load(&path, &device).unwrap();
    let error = temporal_error(&reloaded, &dir, &device);
    assert!(error < 2e-2, "Θ via f16: {error}");
}

/// The norm is stored with the weights: an instance-norm Φ comes back as one.
#[test]
fn norm_setting_round_trips() {
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let spatial = SpatialFusionNet::new(NormKind::Instance, &device);
    let path = out.path().join("phi.safetensors");
    spatial
        .save_safetensors(&path, SafetensorsOptions::default())
        .unwrap();
    assert_eq!(
        SpatialFusionNet::load(&path, &device).unwrap().norm(),
        NormKind::Instance
    );
    let path = out.path().join("phi.bpk");
    spatial.save_record(&path).unwrap();
    assert_eq!(
        SpatialFusionNet::load(&path, &device).unwrap().norm(),
        NormKind::Instance
    );
}

/// The convenience API (metres and interleaved colour in) agrees with the tensor forward on the
/// fixture's inputs. The fixture's prior has some negative inverse depths, which no depth in
/// metres maps to; they are zeroed (invalid) on both sides.
#[test]
fn predict_api_matches_the_tensor_forward() {
    let Some(dir) = parity_dir() else { return };
    let device = Device::flex();
    let (width, height) = (96, 64);
    let pixels = width * height;
    let valid = |inverse: &[f32]| -> Vec<f32> { inverse.iter().map(|&v| v.max(0.0)).collect() };
    let metres = |inverse: &[f32]| -> Vec<f32> {
        inverse
            .iter()
            .map(|&v| if v > 0.0 { 1.0 / v } else { 0.0 })
            .collect()
    };
    let interleave = |planar: &[f32]| -> Vec<f32> {
        (0..pixels * 3)
            .map(|i| planar[(i % 3) * pixels + i / 3])
            .collect()
    };
    let planar = |data: Vec<f32>, channels: usize| {
        burn::tensor::Tensor::<4>::from_data(
            burn::tensor::TensorData::new(data, [1, channels, height, width]),
            &device,
        )
    };

    let io = read_io(&dir.join("temporal_io.safetensors"));
    let depth = valid(&io["obv_depth"].data);
    let prior = valid(&io["prior_depth"].data);
    let temporal =
        TemporalFusionNet::load(dir.join("temporal_release_layout.pt"), &device).unwrap();
    let alpha = temporal
        .predict_alpha(
            width,
            height,
            &metres(&depth),
            &interleave(&io["obv_rgb"].data),
            &metres(&prior),
            &interleave(&io["prior_rgb"].data),
        )
        .unwrap();
    let expected = to_vec(temporal.forward(
        planar(depth, 1),
        planar(io["obv_rgb"].data.clone(), 3),
        planar(prior, 1),
        planar(io["prior_rgb"].data.clone(), 3),
    ));
    let error = max_abs_diff(&alpha, &expected);
    assert!(error <= 1e-5, "predict_alpha: {error}");

    let io = read_io(&dir.join("spatial_io.safetensors"));
    let input = &io["input"].data;
    let depth = valid(&input[..pixels]);
    let spatial = SpatialFusionNet::load(dir.join("spatial_release_layout.pt"), &device).unwrap();
    let s = spatial
        .predict_log_uncertainty(
            width,
            height,
            &metres(&depth),
            &interleave(&input[pixels..]),
        )
        .unwrap();
    let mut planar_input = depth;
    planar_input.extend_from_slice(&input[pixels..]);
    let expected = to_vec(spatial.forward(planar(planar_input, 4)));
    let error = max_abs_diff(&s, &expected);
    assert!(error <= 1e-5, "predict_log_uncertainty: {error}");
}

#[test]
fn odd_sizes_return_the_input_size() {
    let device = Device::flex();
    let (width, height) = (100, 70);
    let pixels = width * height;
    let depth: Vec<f32> = (0..pixels).map(|i| 1.0 + (i % 37) as f32 * 0.05).collect();
    let rgb: Vec<f32> = (0..pixels * 3).map(|i| (i % 11) as f32 / 10.0).collect();
    let temporal = TemporalFusionNet::new(NormKind::Layer, &device);
    let alpha = temporal
        .predict_alpha(width, height, &depth, &rgb, &depth, &rgb)
        .unwrap();
    assert_eq!(alpha.len(), pixels);
    assert!(alpha.iter().all(|a| (0.0..=1.0).contains(a)));
    let spatial = SpatialFusionNet::new(NormKind::Instance, &device);
    let s = spatial
        .predict_log_uncertainty(width, height, &depth, &rgb)
        .unwrap();
    assert_eq!(s.len(), pixels);
    assert!(s.iter().all(|v| *v >= 0.0 && v.is_finite()));

    // Cropping keeps the right window: a constant image gives a constant output… except
    // that padding replicates it, so every output pixel of a constant input is identical.
    let flat_depth = vec![2.0; pixels];
    let flat_rgb = vec![0.5; pixels * 3];
    let s = spatial
        .predict_log_uncertainty(width, height, &flat_depth, &flat_rgb)
        .unwrap();
    let centre = s[(height / 2) * width + width / 2];
    assert!(s.iter().all(|v| (v - centre).abs() < 1e-4));
}
