//! The VGG-16 feature stack: parity with PyTorch on the shared fixture, loading errors, and
//! frozen parameters.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use burn::tensor::{Tensor, TensorData};
use common::{max_abs_diff, read_io, to_tensor, to_vec};
use tcod_nets::losses::temporal_loss_terms;
use tcod_nets::vgg::{vgg16_keys, VGG16_TAPS};
use tcod_nets::weights::{write_tensor_file, HostTensor};
use tcod_nets::{Device, NetError, Vgg16Features};

/// `../shared/reference/vgg` (relative to the workspace), or `None` with a note.
fn vgg_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/vgg");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("note: {} not found, skipping", dir.display());
        None
    }
}

fn scalar(loss: Tensor<1>) -> f32 {
    tcod_nets::input::tensor_to_vec(loss).unwrap()[0]
}

fn max_abs(values: &[f32]) -> f32 {
    values.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn taps_and_loss_match_pytorch() {
    let Some(dir) = vgg_dir() else { return };
    let device = Device::flex();
    let vgg = Vgg16Features::load(&dir.join("vgg16_features_random.pth"), &device).unwrap();
    let io = read_io(&dir.join("perceptual_io.safetensors"));
    let pred = to_tensor(&io["pred"], &device);
    let target = to_tensor(&io["target"], &device);

    let (prepared, _) = Vgg16Features::prepare(pred.clone(), target.clone());
    let taps = vgg.forward_taps(prepared);
    for (tap, name) in taps.into_iter().zip(VGG16_TAPS) {
        let reference = &io[&format!("pred_{name}")];
        assert_eq!(tap.dims().to_vec(), reference.shape, "{name} shape");
        let found = to_vec(tap);
        let error = max_abs_diff(&found, &reference.data);
        let scale = max_abs(&reference.data);
        println!("{name}: max |Δ| = {error:.3e}, max |ref| = {scale:.3e}");
        assert!(
            error <= 1e-5 * scale,
            "{name}: max |Δ| {error} vs max |ref| {scale}"
        );
    }

    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let expected = expected["loss"].as_f64().unwrap();
    let loss = scalar(vgg.perceptual_loss(pred, target)) as f64;
    let relative = (loss - expected).abs() / expected.abs();
    println!("perceptual loss {loss:.9} vs expected {expected:.9} (relative {relative:.2e})");
    assert!(relative <= 1e-5, "loss {loss} vs {expected}");
}

#[test]
fn prepare_scales_per_sample_and_zeroes_invalid_pixels() {
    let device = Device::flex();
    // Sample 0: valid target max 4 (the −1 and 0 are invalid); sample 1: nothing valid.
    let target = Tensor::<4>::from_data(
        TensorData::new(vec![4.0, 2.0, -1.0, 0.0, 0.0, 0.0, 0.0, -3.0], [2, 1, 2, 2]),
        &device,
    );
    let depth = Tensor::<4>::from_data(
        TensorData::new(vec![2.0, 9.0, 1.0, 1.0, 5.0, 5.0, 5.0, 5.0], [2, 1, 2, 2]),
        &device,
    );
    let (x, t) = Vgg16Features::prepare(depth, target);
    assert_eq!(x.dims(), [2, 3, 2, 2]);
    let (x, t) = (to_vec(x), to_vec(t));
    let mean = [0.485f32, 0.456, 0.406];
    let std = [0.229f32, 0.224, 0.225];
    // Before normalisation: depth sample 0 = [0.5, 1 (clamped), 0, 0], sample 1 all 0;
    // target sample 0 = [1, 0.5, 0, 0].
    let depth_raw = [[0.5, 1.0, 0.0, 0.0], [0.0; 4]];
    let target_raw = [[1.0, 0.5, 0.0, 0.0], [0.0; 4]];
    for sample in 0..2 {
        for channel in 0..3 {
            for pixel in 0..4 {
                let i = (sample * 3 + channel) * 4 + pixel;
                let expect = |raw: f32| (raw - mean[channel]) / std[channel];
                assert!(
                    (x[i] - expect(depth_raw[sample][pixel])).abs() < 1e-6,
                    "x[{i}]"
                );
                assert!(
                    (t[i] - expect(target_raw[sample][pixel])).abs() < 1e-6,
                    "t[{i}]"
                );
            }
        }
    }
}

/// The fixture's weights as tensors by key (or random ones when the fixture is absent).
fn weights_by_key(device: &Device) -> BTreeMap<String, HostTensor> {
    let vgg = match vgg_dir() {
        Some(dir) => Vgg16Features::load(&dir.join("vgg16_features_random.pth"), device).unwrap(),
        None => Vgg16Features::random(device),
    };
    let keys = vgg16_keys();
    let mut tensors = BTreeMap::new();
    for (index, conv) in vgg.convs.iter().enumerate() {
        let (weight_key, _) = &keys[2 * index];
        let (bias_key, _) = &keys[2 * index + 1];
        tensors.insert(
            weight_key.clone(),
            HostTensor::from_tensor(conv.weight.val()).unwrap(),
        );
        tensors.insert(
            bias_key.clone(),
            HostTensor::from_tensor(conv.bias.as_ref().unwrap().val()).unwrap(),
        );
    }
    tensors
}

fn small_input(device: &Device) -> Tensor<4> {
    let values: Vec<f32> = (0..2 * 16 * 12)
        .map(|i| ((i * 7) % 23) as f32 / 5.0)
        .collect();
    Tensor::from_data(TensorData::new(values, [2, 1, 16, 12]), device)
}

#[test]
fn safetensors_with_prefix_and_extra_keys_loads_the_same_weights() {
    let device = Device::flex();
    let tensors = weights_by_key(&device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("vgg16.safetensors");
    let mut file: BTreeMap<String, HostTensor> = tensors
        .iter()
        .map(|(key, tensor)| (format!("module.{key}"), tensor.clone()))
        .collect();
    let extra = HostTensor {
        shape: vec![2, 2],
        data: vec![0.0; 4],
    };
    file.insert("module.features.17.weight".into(), extra.clone());
    file.insert("module.classifier.0.weight".into(), extra);
    write_tensor_file(&path, &file).unwrap();

    let loaded = Vgg16Features::load(&path, &device).unwrap();
    for (index, conv) in loaded.convs.iter().enumerate() {
        let keys = vgg16_keys();
        let weight = HostTensor::from_tensor(conv.weight.val()).unwrap();
        assert_eq!(weight, tensors[&keys[2 * index].0], "{}", keys[2 * index].0);
    }
    let target = small_input(&device);
    let pred = target.clone().mul_scalar(1.1);
    let loss = scalar(loaded.perceptual_loss(pred, target));
    assert!(loss.is_finite() && loss > 0.0, "{loss}");
}

#[test]
fn a_missing_key_is_named_with_the_file() {
    let device = Device::flex();
    let mut tensors = weights_by_key(&device);
    tensors.remove("features.12.bias").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("missing.safetensors");
    write_tensor_file(&path, &tensors).unwrap();
    let error = Vgg16Features::load(&path, &device).unwrap_err();
    let message = error.to_string();
    println!("{message}");
    assert!(
        matches!(error, NetError::ModelMissingKey { .. }),
        "{error:?}"
    );
    assert!(message.contains("`features.12.bias`"), "{message}");
    assert!(message.contains(&path.display().to_string()), "{message}");
}

#[test]
fn a_wrong_shape_is_named_with_both_shapes() {
    let device = Device::flex();
    let mut tensors = weights_by_key(&device);
    let weight = tensors.get_mut("features.7.weight").unwrap();
    weight.shape = vec![128, 128, 9, 1];
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shape.safetensors");
    write_tensor_file(&path, &tensors).unwrap();
    let error = Vgg16Features::load(&path, &device).unwrap_err();
    let message = error.to_string();
    println!("{message}");
    assert!(
        matches!(error, NetError::ModelShapeMismatch { .. }),
        "{error:?}"
    );
    assert!(message.contains("`features.7.weight`"), "{message}");
    assert!(message.contains("[128, 128, 9, 1]"), "{message}");
    assert!(message.contains("[128, 128, 3, 3]"), "{message}");
    assert!(message.contains(&path.display().to_string()), "{message}");
}

/// Checks that backward through `vgg` reaches the input and none of the parameters.
fn assert_frozen(vgg: &Vgg16Features, device: &Device) {
    for conv in &vgg.convs {
        assert!(!conv.weight.val().is_require_grad());
    }
    let target = small_input(device);
    let pred = target.clone().mul_scalar(0.9).require_grad();
    let loss = vgg.perceptual_loss(pred.clone(), target);
    let grads = loss.backward();
    let input_grad = to_vec(pred.grad(&grads).expect("the input gets a gradient"));
    assert!(input_grad.iter().all(|g| g.is_finite()));
    assert!(max_abs(&input_grad) > 0.0, "the input gradient is all zero");
    for (index, conv) in vgg.convs.iter().enumerate() {
        assert!(
            conv.weight.val().grad(&grads).is_none(),
            "conv {index} weight"
        );
        let bias = conv.bias.as_ref().unwrap().val();
        assert!(bias.grad(&grads).is_none(), "conv {index} bias");
    }
}

#[test]
fn parameters_get_no_gradient_but_the_input_does() {
    let device = Device::flex().autodiff();
    assert_frozen(&Vgg16Features::random(&device), &device);
    if let Some(dir) = vgg_dir() {
        let vgg = Vgg16Features::load(&dir.join("vgg16_features_random.pth"), &device).unwrap();
        assert_frozen(&vgg, &device);
    }
}

#[test]
fn the_temporal_terms_include_the_perceptual_loss() {
    let device = Device::flex().autodiff();
    let vgg = Vgg16Features::random(&device);
    let gt = small_input(&device);
    let depth = gt.clone().mul_scalar(1.2);
    let prior = gt.clone().mul_scalar(0.7);
    let mask = tcod_nets::losses::valid_mask(gt.clone());
    let logits = Tensor::<4>::zeros(gt.dims(), &device).require_grad();
    let terms = temporal_loss_terms(
        logits.clone(),
        depth.clone(),
        prior.clone(),
        gt.clone(),
        mask,
        Some(&vgg),
    );
    // At α = ½, d_f = 0.95·g: the perceptual term is the loss of d_f against g directly.
    let fused = gt.clone().mul_scalar(0.95);
    let direct = scalar(vgg.perceptual_loss(fused, gt));
    let term = scalar(terms.vgg.clone().expect("a VGG term"));
    assert!(
        (term - direct).abs() <= 1e-6 * direct.abs().max(1.0),
        "{term} vs {direct}"
    );
    let total = terms.weighted(10.0, 0.1, 0.05, 0.05);
    let grads = total.backward();
    let grad = to_vec(logits.grad(&grads).expect("logits get a gradient"));
    assert!(grad.iter().all(|g| g.is_finite()));
}
