//! The building blocks both networks share (SPEC §2): reflection-padded 3×3 convolutions, the
//! per-network normalisation choice, the residual block of Θ's feature towers, and the fixed
//! resampling operators (max-pool, bilinear ×2 and ×½).

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::activation::{leaky_relu, relu};
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

use crate::{gather, matmul_conv, step_profile};

pub use crate::batch_norm::BatchNorm;
pub use crate::norm::GroupNorm;

/// ε of every normalisation layer (PyTorch's default).
pub const NORM_EPSILON: f64 = 1e-5;

/// Negative slope of the LeakyReLUs in the residual blocks.
pub const LEAKY_SLOPE: f64 = 0.2;

/// How a U-Net normalises its activations. Both have one scale and one shift per channel, so
/// the parameter count and the checkpoint layout are the same either way; the choice is stored
/// next to the weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormKind {
    /// Group norm with one group: statistics over C×H×W (what the release uses everywhere).
    #[default]
    Layer,
    /// Statistics per channel over H×W (what the paper describes for Φ).
    Instance,
}

impl NormKind {
    /// The name used in manifests and safetensors metadata.
    pub fn name(self) -> &'static str {
        match self {
            NormKind::Layer => "layer",
            NormKind::Instance => "instance",
        }
    }

    /// Parses the name written by [`NormKind::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "layer" => Some(NormKind::Layer),
            "instance" => Some(NormKind::Instance),
            _ => None,
        }
    }

    /// The group count of the group norm that implements this normalisation.
    pub fn groups(self, channels: usize) -> usize {
        match self {
            NormKind::Layer => 1,
            NormKind::Instance => channels,
        }
    }
}

/// An affine normalisation of `channels` channels of the given kind.
pub fn norm(kind: NormKind, channels: usize, device: &Device) -> GroupNorm {
    GroupNorm::new(kind, channels, device)
}

/// The convolution of an `rconv`: 3×3, with bias, no padding of its own.
pub fn rconv(channels_in: usize, channels_out: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([channels_in, channels_out], [3, 3])
        .with_padding(PaddingConfig2d::Valid)
        .init(device)
}

/// A `k×k` convolution with bias and zero padding `(k−1)/2` (sizes are kept).
pub fn same_conv(
    channels_in: usize,
    channels_out: usize,
    kernel: usize,
    device: &Device,
) -> Conv2d {
    let pad = (kernel - 1) / 2;
    Conv2dConfig::new([channels_in, channels_out], [kernel, kernel])
        .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
        .init(device)
}

/// Runs an `rconv`: reflection padding by one pixel, then the unpadded 3×3 convolution.
///
/// On burn-flex outside autodiff this is [`crate::cpu_conv`]'s kernel, which reads the
/// reflected borders while staging the input instead of building a padded tensor; autodiff
/// and the GPU backends run burn's pad and convolution.
#[allow(clippy::result_large_err)] // the seam hands the tensor back untouched
pub fn reflect_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let label = conv_label(conv, &x);
    match record(&label, || crate::cpu_conv::flex::try_conv2d(conv, x, true)) {
        Ok(y) => y,
        Err(x) => {
            let padded = reflect_pad1(x);
            observe_module("conv", &label, &padded, conv, burn_or_matmul_conv);
            record(&label, || burn_or_matmul_conv(conv, padded))
        }
    }
}

/// Runs a convolution with its own (zero) padding, e.g. a [`same_conv`]: [`crate::cpu_conv`]'s
/// kernel on burn-flex outside autodiff, burn's `Conv2d::forward` otherwise.
#[allow(clippy::result_large_err)] // the seam hands the tensor back untouched
pub fn zero_pad_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let label = conv_label(conv, &x);
    record(&label, || {
        match crate::cpu_conv::flex::try_conv2d(conv, x, false) {
            Ok(y) => y,
            Err(x) => {
                observe_module("conv", &label, &x, conv, burn_or_matmul_conv);
                burn_or_matmul_conv(conv, x)
            }
        }
    })
}

/// burn's convolution, or in training on burn-flex for few input taps the same one written as a
/// matrix product ([`matmul_conv`], whose backward is much cheaper there).
fn burn_or_matmul_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    if matmul_conv::applies(conv, &x) {
        matmul_conv::conv2d(conv, x)
    } else if x.device().without_autodiff() == Device::flex() {
        conv.forward(x)
    } else {
        conv_with_expanded_bias(conv, x)
    }
}

/// burn's convolution without its bias, then the bias expanded explicitly. burn computes a
/// convolution's bias gradient as one sum over N·H·W values, and burn-wgpu reduces an axis
/// that long wrongly beyond 2¹⁸ (issue 17; `tests/wgpu_reductions.rs` measured the bias
/// gradient 6 % off over 4×256×272 values) — a batch of 4 at 256×256; `expand`'s gradient
/// sums one axis at a time.
fn conv_with_expanded_bias(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let Some(bias) = &conv.bias else {
        return conv.forward(x);
    };
    let without_bias = Conv2d {
        bias: None,
        ..conv.clone()
    };
    let y = without_bias.forward(x);
    let dims = y.dims();
    y + bias.val().reshape([1, dims[1], 1, 1]).expand(dims)
}

/// `conv 3x3 52→24 @512x512`: how `--profile` names a convolution.
fn conv_label(conv: &Conv2d, x: &Tensor<4>) -> String {
    let [_, channels_in, height, width] = x.dims();
    let [channels_out, _, kernel, _] = conv.weight.dims();
    format!("conv {kernel}x{kernel} {channels_in}→{channels_out} @{height}x{width}")
}

/// `label channels @HxW` of a tensor, for `--profile`.
fn op_label(op: &str, x: &Tensor<4>) -> String {
    let [_, channels, height, width] = x.dims();
    format!("{op} {channels}ch @{height}x{width}")
}

/// [`profile::record`](crate::cpu_conv::profile::record) with a label made beforehand.
fn record<T>(label: &str, op: impl FnOnce() -> T) -> T {
    crate::cpu_conv::profile::record(|| label.to_string(), op)
}

/// Registers a layer with its module for a training-step profile ([`crate::step_profile`]);
/// the module is cloned only while one is recorded.
fn observe_module<M>(
    family: &'static str,
    label: &str,
    x: &Tensor<4>,
    module: &M,
    op: fn(&M, Tensor<4>) -> Tensor<4>,
) where
    M: Module + Clone + Send + Sync + 'static,
{
    step_profile::observe(
        family,
        || label.to_string(),
        &[x],
        || {
            let module = module.clone();
            Arc::new(move |mut inputs: Vec<Tensor<4>>| op(&module, inputs.remove(0)))
        },
    );
}

/// Registers a parameter-free layer of one input for a training-step profile.
fn observe_op(
    family: &'static str,
    label: &str,
    x: &Tensor<4>,
    op: impl Fn(Tensor<4>) -> Tensor<4> + Send + Sync + 'static,
) {
    step_profile::observe(
        family,
        || label.to_string(),
        &[x],
        || Arc::new(move |mut inputs: Vec<Tensor<4>>| op(inputs.remove(0))),
    );
}

/// `cat` along channels (the skip connections and the inputs' stacks), timed by
/// `--profile` of the training step.
pub fn concat_channels(tensors: Vec<Tensor<4>>) -> Tensor<4> {
    step_profile::observe(
        "cat",
        || {
            let channels: Vec<String> = tensors.iter().map(|t| t.dims()[1].to_string()).collect();
            let [_, _, height, width] = tensors[0].dims();
            format!("cat {} @{height}x{width}", channels.join("+"))
        },
        &tensors.iter().collect::<Vec<_>>(),
        || Arc::new(|inputs: Vec<Tensor<4>>| Tensor::cat(inputs, 1)),
    );
    Tensor::cat(tensors, 1)
}

/// ReLU, timed by `--profile` of the training step.
pub fn relu_layer(x: Tensor<4>) -> Tensor<4> {
    // The label is built only while recording: activations run after every convolution.
    if step_profile::is_recording() {
        observe_op("activation", &op_label("relu", &x), &x, relu);
    }
    relu(x)
}

/// LeakyReLU with [`LEAKY_SLOPE`], timed by `--profile` of the training step.
pub fn leaky_relu_layer(x: Tensor<4>) -> Tensor<4> {
    let leaky = |x| leaky_relu(x, LEAKY_SLOPE);
    if step_profile::is_recording() {
        observe_op("activation", &op_label("leaky relu", &x), &x, leaky);
    }
    leaky(x)
}

/// Reflection padding by one pixel on every side (PyTorch's `ReflectionPad2d(1)`), as
/// [`gather::reflect_pad1`] builds it (a side of one pixel is repeated).
pub fn reflect_pad1(x: Tensor<4>) -> Tensor<4> {
    let label = op_label("reflect pad", &x);
    observe_op("pad", &label, &x, gather::reflect_pad1);
    record(&label, || gather::reflect_pad1(x))
}

/// Two normalised `rconv`s: `rconv(i→m), N, ReLU, rconv(m→o), N, act`, the unit every U-Net
/// level is made of. `final_relu` false makes the last activation the identity.
#[derive(Module, Debug)]
pub struct ConvNormPair {
    pub conv1: Conv2d,
    pub norm1: GroupNorm,
    pub conv2: Conv2d,
    pub norm2: GroupNorm,
    #[module(skip)]
    pub final_relu: bool,
}

impl ConvNormPair {
    /// `rconv(i→m), N(m), ReLU, rconv(m→o), N(o)` followed by ReLU when `final_relu`.
    pub fn new(
        channels: [usize; 3],
        norm_kind: NormKind,
        final_relu: bool,
        device: &Device,
    ) -> Self {
        let [input, middle, output] = channels;
        Self {
            conv1: rconv(input, middle, device),
            norm1: norm(norm_kind, middle, device),
            conv2: rconv(middle, output, device),
            norm2: norm(norm_kind, output, device),
            final_relu,
        }
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = relu_layer(self.norm1.forward(reflect_conv(&self.conv1, x)));
        let x = self.norm2.forward(reflect_conv(&self.conv2, x));
        if self.final_relu {
            relu_layer(x)
        } else {
            x
        }
    }
}

/// Θ's residual block `R(i→o, k)`: `BN, LeakyReLU, conv3, BN, LeakyReLU, convk` plus a ReLU'd
/// 1×1 skip. Batch norms use their running statistics unless training on an autodiff device.
#[derive(Module, Debug)]
pub struct ResBlock {
    pub bn1: BatchNorm,
    pub conv1: Conv2d,
    pub bn2: BatchNorm,
    pub conv2: Conv2d,
    pub skip: Conv2d,
}

impl ResBlock {
    pub fn new(channels_in: usize, channels_out: usize, kernel: usize, device: &Device) -> Self {
        let batch_norm = |channels| BatchNorm::new(channels, device);
        Self {
            bn1: batch_norm(channels_in),
            conv1: same_conv(channels_in, channels_out, 3, device),
            bn2: batch_norm(channels_out),
            conv2: same_conv(channels_out, channels_out, kernel, device),
            skip: same_conv(channels_in, channels_out, 1, device),
        }
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let skip = relu_layer(zero_pad_conv(&self.skip, x.clone()));
        let y = leaky_relu_layer(batch_norm(&self.bn1, x));
        let y = zero_pad_conv(&self.conv1, y);
        let y = leaky_relu_layer(batch_norm(&self.bn2, y));
        zero_pad_conv(&self.conv2, y) + skip
    }

    /// Elements of the batch-norm running statistics: buffers, not parameters.
    pub fn buffer_elements(&self) -> usize {
        let [a] = self.bn1.gamma.shape().dims();
        let [b] = self.bn2.gamma.shape().dims();
        2 * (a + b)
    }
}

/// A batch norm, timed by `--profile` of the training step.
fn batch_norm(norm: &BatchNorm, x: Tensor<4>) -> Tensor<4> {
    if step_profile::is_recording() {
        let label = op_label("batch norm", &x);
        observe_module("norm", &label, &x, norm, BatchNorm::forward);
    }
    norm.forward(x)
}

/// `pool`: max-pool, kernel 3, stride 2, padding 1 (padding never wins the max).
pub fn max_pool(x: Tensor<4>) -> Tensor<4> {
    let label = op_label("max pool", &x);
    observe_op("pool", &label, &x, max_pool3);
    record(&label, || {
        crate::cpu_conv::flex::try_max_pool(x).unwrap_or_else(max_pool3)
    })
}

fn max_pool3(x: Tensor<4>) -> Tensor<4> {
    max_pool2d(
        x,
        MaxPoolOptions::new([3, 3])
            .with_stride([2, 2])
            .with_padding([1, 1]),
    )
}

/// Bilinear resampling to `size` = `[height, width]`: [`crate::cpu_conv`]'s kernel on
/// burn-flex outside autodiff, [`gather::resize_bilinear`] otherwise.
pub fn resize_bilinear(x: Tensor<4>, size: [usize; 2], align_corners: bool) -> Tensor<4> {
    match crate::cpu_conv::flex::try_resize_bilinear(x, size, align_corners) {
        Ok(y) => y,
        Err(x) => gather::resize_bilinear(x, size, align_corners),
    }
}

/// `up`: bilinear ×2 (with or without aligned corners).
pub fn upsample2(x: Tensor<4>, align_corners: bool) -> Tensor<4> {
    let [_, _, height, width] = x.dims();
    let size = [2 * height, 2 * width];
    let name = if align_corners {
        "up x2 (align corners)"
    } else {
        "up x2"
    };
    let label = op_label(name, &x);
    observe_op("resize", &label, &x, move |x| {
        gather::resize_bilinear(x, size, align_corners)
    });
    record(&label, || resize_bilinear(x, size, align_corners))
}

/// `down`: bilinear ×½ with `align_corners=false` (for even sizes, the mean of each 2×2 block).
pub fn downsample2(x: Tensor<4>) -> Tensor<4> {
    let [_, _, height, width] = x.dims();
    let size = [height / 2, width / 2];
    let label = op_label("down x1/2", &x);
    observe_op("resize", &label, &x, move |x| {
        gather::resize_bilinear(x, size, false)
    });
    record(&label, || resize_bilinear(x, size, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::module::interpolate;
    use burn::tensor::ops::{InterpolateMode, InterpolateOptions, PadMode};
    use burn::tensor::Distribution;

    /// burn's bilinear `interpolate`, the reference of the resizes.
    fn interpolate_bilinear(x: Tensor<4>, size: [usize; 2], align_corners: bool) -> Tensor<4> {
        interpolate(
            x,
            InterpolateOptions::new(InterpolateMode::Bilinear)
                .with_align_corners(align_corners)
                .with_output_size(size),
        )
    }

    fn max_abs_diff(a: Tensor<4>, b: Tensor<4>) -> f32 {
        assert_eq!(a.dims(), b.dims());
        let a = crate::input::tensor_to_vec(a).unwrap();
        let b = crate::input::tensor_to_vec(b).unwrap();
        a.iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    fn random(dims: [usize; 4]) -> Tensor<4> {
        Tensor::random(dims, Distribution::Normal(0.0, 1.0), &Device::flex())
    }

    #[test]
    fn fast_reflect_pad_matches_burn() {
        for dims in [[1, 3, 6, 8], [2, 2, 5, 3], [1, 1, 2, 2]] {
            let x = random(dims);
            let expected = x.clone().pad((1, 1, 1, 1), PadMode::Reflect);
            assert_eq!(max_abs_diff(reflect_pad1(x), expected), 0.0);
        }
    }

    #[test]
    fn one_pixel_sides_are_padded_by_repetition_and_the_networks_run_at_16_px() {
        let x = random([1, 2, 1, 3]);
        let padded = reflect_pad1(x.clone());
        assert_eq!(padded.dims(), [1, 2, 3, 5]);
        let expected = x.pad((1, 1, 1, 1), PadMode::Edge);
        assert_eq!(max_abs_diff(padded, expected), 0.0);
        let device = Device::flex();
        let phi = crate::SpatialFusionNet::new(NormKind::Instance, &device);
        let s = phi.forward_padded(random([1, 4, 16, 16])).unwrap();
        let values = crate::input::tensor_to_vec(s).unwrap();
        assert!(values.len() == 256 && values.iter().all(|v| v.is_finite()));
        let theta = crate::TemporalFusionNet::new(NormKind::Layer, &device);
        let alpha = theta
            .forward_padded(
                random([1, 1, 16, 16]),
                random([1, 3, 16, 16]),
                random([1, 1, 16, 16]),
                random([1, 3, 16, 16]),
            )
            .unwrap();
        assert_eq!(alpha.dims(), [1, 1, 16, 16]);
    }

    #[test]
    fn max_pool_pads_with_minus_infinity() {
        // All-negative input: a zero padding would win the max at the borders.
        let x = random([1, 2, 4, 6]).abs().neg().sub_scalar(1.0);
        let pooled = crate::input::tensor_to_vec(max_pool(x.clone())).unwrap();
        assert_eq!(max_pool(x).dims(), [1, 2, 2, 3]);
        assert!(pooled.iter().all(|v| *v <= -1.0));
    }

    #[test]
    fn resizes_match_interpolate_on_every_path() {
        // Even and odd sides, ×2 and ×½ and an arbitrary size, with and without aligned
        // corners: the flex kernel, the index-selection form autodiff and the GPUs run, and
        // the same on an autodiff device all agree with burn's interpolate.
        let cases: [([usize; 4], [usize; 2]); 5] = [
            ([1, 3, 4, 6], [8, 12]),
            ([2, 1, 1, 3], [2, 6]),
            ([1, 2, 5, 1], [10, 2]),
            ([1, 2, 8, 6], [4, 3]),
            ([1, 2, 7, 9], [5, 13]),
        ];
        for (dims, size) in cases {
            for align_corners in [false, true] {
                let x = random(dims);
                let expected = interpolate_bilinear(x.clone(), size, align_corners);
                let kernel = resize_bilinear(x.clone(), size, align_corners);
                let gathered = gather::resize_bilinear(x.clone(), size, align_corners);
                let data = x.to_data();
                let tracked = gather::resize_bilinear(
                    Tensor::from_data(data, &Device::flex().autodiff()).require_grad(),
                    size,
                    align_corners,
                );
                for (name, y) in [
                    ("kernel", kernel),
                    ("gather", gathered),
                    ("autodiff", tracked),
                ] {
                    let difference = max_abs_diff(y, expected.clone());
                    assert!(
                        difference < 1e-6,
                        "{name} {dims:?}→{size:?} {align_corners}: {difference}"
                    );
                }
            }
        }
    }

    #[test]
    fn padding_on_autodiff_matches_burn_and_its_gradient_counts_each_use() {
        let device = Device::flex().autodiff();
        let x =
            Tensor::random([1, 2, 4, 5], Distribution::Normal(0.0, 1.0), &device).require_grad();
        let padded = reflect_pad1(x.clone());
        let expected = x.clone().pad((1, 1, 1, 1), PadMode::Reflect);
        assert_eq!(max_abs_diff(padded.clone(), expected), 0.0);
        // With a gradient of ones, each input pixel's gradient is the number of output pixels
        // it feeds: 1 inside, 2 on an edge's second row/column, 4 at (1,1)-type corners.
        let gradients = padded.backward();
        let grad = crate::input::tensor_to_vec(x.grad(&gradients).unwrap()).unwrap();
        let copies = |i: usize, n: usize| if i == 1 || i == n - 2 { 2.0 } else { 1.0 };
        for (k, g) in grad.iter().enumerate() {
            let (row, column) = ((k / 5) % 4, k % 5);
            assert_eq!(
                *g,
                copies(row, 4) * copies(column, 5),
                "pixel {row},{column}"
            );
        }
    }
}
