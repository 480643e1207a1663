//! Which implementation runs a network convolution.
//!
//! Every convolution of Θ and Φ goes through [`reflect_conv`] (an `rconv`: one pixel of
//! reflection, then a valid 3×3) or [`zero_pad_conv`] (the convolution's own zero padding). On
//! each call one of four paths is taken, the first that applies:
//!
//! | where | path | why |
//! |---|---|---|
//! | burn-flex, no autodiff | [`cpu_conv`]'s kernel, padding folded into its staging | burn-flex's im2col + gemm leaves most FMA units idle at 24–96 channels |
//! | burn-flex, autodiff | [`train_conv`]: the same kernel forward, tcod's input and weight gradients, padding folded | burn-flex has only the forward; its backward falls back to burn's generic ops |
//! | burn-flex, autodiff, kernels off (`TCOD_CPU_CONV=off`) | burn's `Conv2d::forward` | the comparison |
//! | any other backend | burn's convolution without bias, the bias expanded explicitly | burn-wgpu's one-axis sum over N·H·W is wrong past 2¹⁸ values (the bias gradient) |
//!
//! The reflection of the last two paths is [`reflect_pad1`], by [`gather`]'s index selections.

// The seam hands the caller's tensor back untouched on `Err`; boxing it would cost an
// allocation per layer for nothing.
#![allow(clippy::result_large_err)]

use burn::nn::conv::Conv2d;
use burn::nn::PaddingConfig2d;
use burn::tensor::{Device, Tensor};

use super::gather;
use super::{cpu_conv, train_conv};
use crate::profile::{observe_module, observe_op, op_label, record, step};

/// Runs an `rconv`: reflection padding by one pixel, then the unpadded 3×3 convolution.
pub fn reflect_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let label = conv_label(conv, &x);
    let x = match record(&label, || cpu_conv::flex::try_conv2d(conv, x, true)) {
        Ok(y) => return y,
        Err(x) => x,
    };
    let observed = step::is_recording().then(|| x.clone());
    match record(&label, || train_conv::try_conv2d(conv, x, true)) {
        Ok(y) => {
            if let Some(x) = observed {
                observe_module("conv", &label, &x, conv, tracked_reflect_conv);
            }
            y
        }
        Err(x) => {
            let padded = reflect_pad1(x);
            observe_module("conv", &label, &padded, conv, training_conv);
            record(&label, || training_conv(conv, padded))
        }
    }
}

/// [`train_conv`]'s `rconv`, or padding and burn's where it does not apply (a replay of the
/// training-step profile).
fn tracked_reflect_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    train_conv::try_conv2d(conv, x, true)
        .unwrap_or_else(|x| training_conv(conv, gather::reflect_pad1(x)))
}

/// Reflection padding by one pixel on every side (PyTorch's `ReflectionPad2d(1)`), as
/// [`gather::reflect_pad1`] builds it (a side of one pixel is repeated), timed by the profiles.
pub fn reflect_pad1(x: Tensor<4>) -> Tensor<4> {
    let label = op_label("reflect pad", &x);
    observe_op("pad", &label, &x, gather::reflect_pad1);
    record(&label, || gather::reflect_pad1(x))
}

/// Runs a convolution with its own (zero) padding, e.g. a
/// [`same_conv`](crate::layers::same_conv).
pub fn zero_pad_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let label = conv_label(conv, &x);
    record(&label, || {
        match cpu_conv::flex::try_conv2d(conv, x, false) {
            Ok(y) => y,
            Err(x) => {
                observe_module("conv", &label, &x, conv, tracked_zero_pad_conv);
                tracked_zero_pad_conv(conv, x)
            }
        }
    })
}

/// [`train_conv`]'s convolution, or burn's where it does not apply.
fn tracked_zero_pad_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    train_conv::try_conv2d(conv, x, false).unwrap_or_else(|x| training_conv(conv, x))
}

/// The padding `conv` applies itself, when it is the same on every side (`Same` counts for
/// odd kernels at stride 1, where it is `(k−1)/2` all round).
pub(crate) fn own_padding(conv: &Conv2d) -> Option<usize> {
    match conv.padding {
        PaddingConfig2d::Valid => Some(0),
        PaddingConfig2d::Same if conv.kernel_size[0] % 2 == 1 => {
            Some((conv.kernel_size[0] - 1) / 2)
        }
        PaddingConfig2d::Explicit(top, left, bottom, right)
            if top == left && left == bottom && bottom == right =>
        {
            Some(top)
        }
        _ => None,
    }
}

/// The last three paths of the table: everything but the CPU inference kernel.
fn training_conv(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    if x.device().without_autodiff() == Device::flex() {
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
    format!("conv {kernel}x{kernel} {channels_in}→{channels_out} @{width}x{height}")
}
