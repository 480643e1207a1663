//! Convolutions with few input taps written as one matrix product over shifted views, for
//! training on burn-flex.
//!
//! burn-flex 0.22.1 computes a convolution's weight gradient as a convolution of the input by
//! the output gradient (batch and channels swapped, an H×W "kernel"), which is slow when the
//! convolution has few input channels: `tcod bench train --profile` measured Θ's feature-tower
//! convolutions (2–16 input channels at half resolution) at 5–50× their forward time in the
//! backward, where a well-shaped one costs about 2–3×. Written as `W · cols`, with `cols` the
//! k² shifted views of the input stacked along channels, both gradients are matrix products and
//! the views' gradient is one scatter per tap. For many input taps the stacked views cost more
//! memory traffic than they save, so only small `C_in·k²` take this path.

use burn::nn::conv::Conv2d;
use burn::tensor::ops::PadMode;
use burn::tensor::{Device, Tensor};

use crate::ops::conv::own_padding;

/// The largest `C_in·k²` written as a matrix product (Θ's tower convolutions with 2–8 input
/// channels at 3×3; every 1×1 convolution takes the path whatever its channels).
pub const MAX_TAPS: usize = 72;

/// Whether `conv` on `x` takes this path: training (autodiff) on burn-flex, stride 1, no
/// dilation or groups, a square odd kernel, and few taps.
pub fn applies(conv: &Conv2d, x: &Tensor<4>) -> bool {
    let [_, channels_in, kernel_h, kernel_w] = conv.weight.dims();
    let device = x.device();
    device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && kernel_h == kernel_w
        && kernel_h % 2 == 1
        && (kernel_h == 1 || channels_in * kernel_h * kernel_w <= MAX_TAPS)
        && own_padding(conv).is_some()
}

/// `conv.forward(x)` as a matrix product (call only where [`applies`] holds).
pub fn conv2d(conv: &Conv2d, x: Tensor<4>) -> Tensor<4> {
    let [channels_out, channels_in, kernel, _] = conv.weight.dims();
    let padding = own_padding(conv).unwrap_or(0);
    let x = if padding > 0 {
        x.pad((padding, padding, padding, padding), PadMode::Constant(0.0))
    } else {
        x
    };
    let [batch, _, padded_h, padded_w] = x.dims();
    let (height, width) = (padded_h + 1 - kernel, padded_w + 1 - kernel);
    let columns = if kernel == 1 {
        x.reshape([batch, channels_in, height * width])
    } else {
        let mut taps = Vec::with_capacity(kernel * kernel);
        for dy in 0..kernel {
            for dx in 0..kernel {
                taps.push(x.clone().slice([
                    0..batch,
                    0..channels_in,
                    dy..dy + height,
                    dx..dx + width,
                ]));
            }
        }
        // [N, C, k², H, W] → [N, C·k², H·W]: channel-major, tap-minor, as the weight is laid out.
        Tensor::stack::<5>(taps, 2).reshape([batch, channels_in * kernel * kernel, height * width])
    };
    let weight = conv
        .weight
        .val()
        .reshape([1, channels_out, channels_in * kernel * kernel]);
    let y = weight
        .matmul(columns)
        .reshape([batch, channels_out, height, width]);
    match &conv.bias {
        Some(bias) => y + bias.val().reshape([1, channels_out, 1, 1]),
        None => y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::conv::Conv2dConfig;
    use burn::nn::PaddingConfig2d;
    use burn::tensor::Distribution;

    fn values(t: Tensor<4>) -> Vec<f32> {
        crate::input::tensor_to_vec(t).unwrap()
    }

    /// Output and both gradients against burn's convolution, relative to their largest value.
    #[test]
    fn forward_and_gradients_match_burns_convolution() {
        let device = Device::flex().autodiff();
        for (channels_in, channels_out, kernel, padding) in [
            (2, 8, 3, 1),
            (8, 16, 3, 1),
            (6, 8, 1, 0),
            (16, 24, 1, 0),
            (8, 8, 3, 0),
        ] {
            let conv = Conv2dConfig::new([channels_in, channels_out], [kernel, kernel])
                .with_padding(PaddingConfig2d::Explicit(
                    padding, padding, padding, padding,
                ))
                .init(&device);
            let x = Tensor::<4>::random(
                [2, channels_in, 9, 11],
                Distribution::Normal(0.0, 1.0),
                &device,
            )
            .require_grad();
            assert!(applies(&conv, &x));
            let ours = conv2d(&conv, x.clone());
            let theirs = conv.forward(x.clone());
            let relative = |a: Vec<f32>, b: Vec<f32>| {
                let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
                a.iter()
                    .zip(&b)
                    .fold(0f32, |m, (p, q)| m.max((p - q).abs()))
                    / scale
            };
            let case = format!("{channels_in}→{channels_out} k{kernel} p{padding}");
            assert!(
                relative(values(ours.clone()), values(theirs.clone())) < 1e-5,
                "{case}"
            );
            // A gradient that is not all ones, so the weight gradient's layout is checked too.
            let seed = Tensor::<4>::random(ours.dims(), Distribution::Normal(0.0, 1.0), &device);
            let grads_ours = (ours * seed.clone()).sum().backward();
            let grads_theirs = (theirs * seed).sum().backward();
            let x_ours = values(x.grad(&grads_ours).unwrap());
            let x_theirs = values(x.grad(&grads_theirs).unwrap());
            assert!(relative(x_ours, x_theirs) < 1e-5, "{case}: input gradient");
            let w_ours = values(conv.weight.grad(&grads_ours).unwrap());
            let w_theirs = values(conv.weight.grad(&grads_theirs).unwrap());
            assert!(relative(w_ours, w_theirs) < 1e-5, "{case}: weight gradient");
        }
    }

    #[test]
    fn only_small_convolutions_in_training_on_flex_take_the_path() {
        let flex = Device::flex();
        let tracked = flex.clone().autodiff();
        let small = Conv2dConfig::new([8, 16], [3, 3]).init(&tracked);
        let wide = Conv2dConfig::new([24, 24], [3, 3]).init(&tracked);
        let x = |c| Tensor::<4>::zeros([1, c, 8, 8], &tracked);
        assert!(applies(&small, &x(8)));
        assert!(!applies(&wide, &x(24)));
        let untracked = Conv2dConfig::new([8, 16], [3, 3]).init(&flex);
        assert!(!applies(
            &untracked,
            &Tensor::<4>::zeros([1, 8, 8, 8], &flex)
        ));
    }
}
