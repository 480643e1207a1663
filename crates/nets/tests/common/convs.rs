//! The networks' convolution layers and the comparisons the kernel tests make.

use std::collections::BTreeSet;

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::{Distribution, Tensor};
use tcod_nets::complexity::layers;
use tcod_nets::input::tensor_to_vec;
use tcod_nets::{Device, NetKind};

/// Largest difference over the largest reference magnitude.
pub fn relative_error(got: &[f32], reference: &[f32]) -> f32 {
    assert_eq!(got.len(), reference.len());
    let scale = reference.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = got
        .iter()
        .zip(reference)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    worst / scale.max(f32::MIN_POSITIVE)
}

pub fn random(dims: [usize; 4], device: &Device) -> Tensor<4> {
    Tensor::random(dims, Distribution::Normal(0.0, 1.0), device)
}

pub fn values<const D: usize>(tensor: Tensor<D>) -> Vec<f32> {
    tensor_to_vec(tensor).unwrap()
}

/// A convolution layer as the networks build them: `rconv` (no padding of its own, reflection
/// outside) or a zero-padded `same_conv`.
pub fn layer(channels_in: usize, channels_out: usize, kernel: usize, reflect: bool) -> Conv2d {
    layer_on(channels_in, channels_out, kernel, reflect, &Device::flex())
}

/// [`layer`] on `device` (an autodiff device gives parameters that require gradients).
pub fn layer_on(
    channels_in: usize,
    channels_out: usize,
    kernel: usize,
    reflect: bool,
    device: &Device,
) -> Conv2d {
    let padding = if reflect {
        PaddingConfig2d::Valid
    } else {
        let pad = (kernel - 1) / 2;
        PaddingConfig2d::Explicit(pad, pad, pad, pad)
    };
    Conv2dConfig::new([channels_in, channels_out], [kernel, kernel])
        .with_padding(padding)
        .init(device)
}

/// Every distinct (in, out, kernel, reflection) of Θ's and Φ's convolutions: the towers'
/// zero-padded 1×1, 3×3 and 5×5, every `rconv` of the U-Nets and heads.
pub fn network_shapes() -> BTreeSet<(usize, usize, usize, bool)> {
    let mut shapes = BTreeSet::new();
    for net in [NetKind::Temporal, NetKind::Spatial] {
        for conv in layers(net).convs {
            let in_tower = conv.name.starts_with("dfeats") || conv.name.starts_with("cfeats");
            shapes.insert((conv.channels_in, conv.channels_out, conv.kernel, !in_tower));
        }
    }
    shapes
}
