//! The building blocks both networks share (docs/method.md §2): reflection-padded 3×3 convolutions, the
//! per-network normalisation choice, the residual block of Θ's feature towers, and the fixed
//! resampling operators (max-pool, bilinear ×2 and ×½).
//!
//! Each block is written once; which implementation runs it (tcod's CPU kernels, burn's, or a
//! workaround for a backend defect) is decided in [`crate::ops`], and every block reports to
//! [`crate::profile`] when a profile is recorded.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::activation::{leaky_relu, relu};
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Device, Tensor};
use std::sync::Arc;

use crate::ops::{cpu_conv, gather, train_activation, train_norm, train_pool, train_resize};
use crate::profile::{observe_module, observe_op, op_label, record, step};

pub use crate::ops::batch_norm::BatchNorm;
pub use crate::ops::conv::{reflect_conv, reflect_pad1, zero_pad_conv};
pub use crate::ops::norm::{GroupNorm, NormKind, NORM_EPSILON};

/// Negative slope of the LeakyReLUs in the residual blocks.
pub const LEAKY_SLOPE: f64 = 0.2;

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

/// `cat` along channels (the skip connections and the inputs' stacks), timed by
/// `--profile` of the training step.
pub fn concat_channels(tensors: Vec<Tensor<4>>) -> Tensor<4> {
    step::observe(
        "cat",
        || {
            let channels: Vec<String> = tensors.iter().map(|t| t.dims()[1].to_string()).collect();
            let [_, _, height, width] = tensors[0].dims();
            format!("cat {} @{width}x{height}", channels.join("+"))
        },
        &tensors.iter().collect::<Vec<_>>(),
        || Arc::new(|inputs: Vec<Tensor<4>>| Tensor::cat(inputs, 1)),
    );
    Tensor::cat(tensors, 1)
}

/// ReLU ([`train_activation`]'s in training on burn-flex, burn's otherwise), timed by
/// `--profile` of the training step.
pub fn relu_layer(x: Tensor<4>) -> Tensor<4> {
    let relu_any = |x| train_activation::try_leaky_relu(x, 0.0).unwrap_or_else(relu);
    // The label is built only while recording: activations run after every convolution.
    if step::is_recording() {
        observe_op("activation", &op_label("relu", &x), &x, relu_any);
    }
    relu_any(x)
}

/// `norm`, then a ReLU when `relu` (the pairs of every U-Net level and of Θ's head): one tcod
/// operation in training on burn-flex ([`train_norm`]), the norm and [`relu_layer`] otherwise.
pub fn norm_relu(norm: &GroupNorm, x: Tensor<4>, relu: bool) -> Tensor<4> {
    if !train_norm::applies(norm, &x) {
        let y = norm.forward(x);
        return if relu { relu_layer(y) } else { y };
    }
    step::observe(
        "norm",
        || {
            let [_, channels, height, width] = x.dims();
            let then = if relu { " + relu" } else { "" };
            format!(
                "{} norm{then} {channels}ch @{width}x{height}",
                norm.kind.name()
            )
        },
        &[&x],
        || {
            let norm = norm.clone();
            Arc::new(move |mut inputs: Vec<Tensor<4>>| {
                let x = inputs.remove(0);
                train_norm::try_group_norm(&norm, x, relu)
                    .unwrap_or_else(|_| unreachable!("the replay runs where the step ran"))
            })
        },
    );
    match train_norm::try_group_norm(norm, x, relu) {
        Ok(y) => y,
        Err(_) => unreachable!("train_norm::applies said it runs"),
    }
}

/// LeakyReLU with [`LEAKY_SLOPE`], timed by `--profile` of the training step.
pub fn leaky_relu_layer(x: Tensor<4>) -> Tensor<4> {
    let leaky = |x| {
        train_activation::try_leaky_relu(x, LEAKY_SLOPE as f32)
            .unwrap_or_else(|x| leaky_relu(x, LEAKY_SLOPE))
    };
    if step::is_recording() {
        observe_op("activation", &op_label("leaky relu", &x), &x, leaky);
    }
    leaky(x)
}

/// Two normalised `rconv`s: `rconv(i→m), N, ReLU, rconv(m→o), N, act`, the unit every U-Net
/// level is made of. `final_relu` false makes the last activation the identity.
#[derive(Module, Debug)]
pub struct ConvNormPair {
    /// The first `rconv(i→m)`.
    pub conv1: Conv2d,
    /// `N(m)` after `conv1`, before its ReLU.
    pub norm1: GroupNorm,
    /// The second `rconv(m→o)`.
    pub conv2: Conv2d,
    /// `N(o)` after `conv2`.
    pub norm2: GroupNorm,
    /// Whether the pair ends in ReLU rather than the identity.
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

    /// Input `[N, i, H, W]`; output `[N, o, H, W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let x = norm_relu(&self.norm1, reflect_conv(&self.conv1, x), true);
        norm_relu(&self.norm2, reflect_conv(&self.conv2, x), self.final_relu)
    }
}

/// Θ's residual block `R(i→o, k)`: `BN, LeakyReLU, conv3, BN, LeakyReLU, convk` plus a ReLU'd
/// 1×1 skip. Batch norms use their running statistics unless training on an autodiff device.
#[derive(Module, Debug)]
pub struct ResBlock {
    /// `BN(i)` on the block's input.
    pub bn1: BatchNorm,
    /// `conv(i→o, 3)`.
    pub conv1: Conv2d,
    /// `BN(o)`.
    pub bn2: BatchNorm,
    /// `conv(o→o, k)`.
    pub conv2: Conv2d,
    /// The skip `conv(i→o, 1)`, followed by ReLU.
    pub skip: Conv2d,
}

impl ResBlock {
    /// A freshly initialised `R(channels_in→channels_out, kernel)` on `device`.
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

    /// Input `[N, i, H, W]`; output `[N, o, H, W]`.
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
    if step::is_recording() {
        let label = op_label("batch norm", &x);
        observe_module("norm", &label, &x, norm, BatchNorm::forward);
    }
    norm.forward(x)
}

/// `pool`: max-pool, kernel 3, stride 2, padding 1 (padding never wins the max): [`cpu_conv`]'s
/// kernel on burn-flex outside autodiff, [`train_pool`]'s under autodiff on burn-flex, burn's
/// otherwise.
pub fn max_pool(x: Tensor<4>) -> Tensor<4> {
    let label = op_label("max pool", &x);
    let pool = |x| {
        cpu_conv::flex::try_max_pool(x)
            .or_else(train_pool::try_max_pool3)
            .unwrap_or_else(max_pool3)
    };
    observe_op("pool", &label, &x, pool);
    record(&label, || pool(x))
}

fn max_pool3(x: Tensor<4>) -> Tensor<4> {
    max_pool2d(
        x,
        MaxPoolOptions::new([3, 3])
            .with_stride([2, 2])
            .with_padding([1, 1]),
    )
}

/// Bilinear resampling to `size` = `[height, width]`: [`cpu_conv`]'s kernel on burn-flex
/// outside autodiff, [`train_resize`]'s (the same forward, tcod's backward) under autodiff on
/// burn-flex, [`gather::resize_bilinear`] otherwise.
pub fn resize_bilinear(x: Tensor<4>, size: [usize; 2], align_corners: bool) -> Tensor<4> {
    let x = match cpu_conv::flex::try_resize_bilinear(x, size, align_corners) {
        Ok(y) => return y,
        Err(x) => x,
    };
    train_resize::try_resize_bilinear(x, size, align_corners)
        .unwrap_or_else(|x| gather::resize_bilinear(x, size, align_corners))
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
        resize_bilinear(x, size, align_corners)
    });
    record(&label, || resize_bilinear(x, size, align_corners))
}

/// `down`: bilinear ×½ with `align_corners=false` (for even sizes, the mean of each 2×2 block).
pub fn downsample2(x: Tensor<4>) -> Tensor<4> {
    let [_, _, height, width] = x.dims();
    let size = [height / 2, width / 2];
    let label = op_label("down x1/2", &x);
    observe_op("resize", &label, &x, move |x| {
        resize_bilinear(x, size, false)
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
                // tcod's training resize (train_resize) and its gradient against the index
                // selections' under the same weighting of the output.
                let autodiff = Device::flex().autodiff();
                let weights = random([dims[0], dims[1], size[0], size[1]]).to_data();
                let gradient_of = |resize: &dyn Fn(Tensor<4>) -> Tensor<4>| {
                    let x = Tensor::from_data(x.to_data(), &autodiff).require_grad();
                    let y = resize(x.clone());
                    let r = Tensor::from_data(weights.clone(), &autodiff);
                    let gradients = (y.clone() * r).sum().backward();
                    (y, x.grad(&gradients).expect("a gradient"))
                };
                assert!(train_resize::try_resize_bilinear(
                    Tensor::from_data(x.to_data(), &autodiff),
                    size,
                    align_corners
                )
                .is_ok());
                let (trained, trained_grad) =
                    gradient_of(&|x| resize_bilinear(x, size, align_corners));
                let (_, gathered_grad) =
                    gradient_of(&|x| gather::resize_bilinear(x, size, align_corners));
                for (name, y) in [
                    ("kernel", kernel),
                    ("gather", gathered),
                    ("autodiff", tracked),
                    ("train_resize", trained),
                ] {
                    let difference = max_abs_diff(y, expected.clone());
                    assert!(
                        difference < 1e-6,
                        "{name} {dims:?}→{size:?} {align_corners}: {difference}"
                    );
                }
                let difference = max_abs_diff(trained_grad, gathered_grad);
                assert!(
                    difference < 1e-5,
                    "gradient {dims:?}→{size:?} {align_corners}: {difference}"
                );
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
