//! The networks' convolutions in training on burn-flex, as one tcod operation with tcod's own
//! kernels for the forward and every gradient.
//!
//! burn-flex 0.22.1 implements only the convolution's forward; under autodiff its input gradient
//! falls back to burn's generic transposed convolution and its weight gradient to a convolution
//! with batch and channel axes swapped and the output gradient as an H×W "kernel": on flex, per
//! input channel, a matrix product with n = 9 after single-threaded re-layouts. `tcod bench train
//! --profile` put the convolutions at about 73 % of Θ's step, their backward at three quarters of
//! that. Here, through burn's backend-extension mechanism, [`TrainConvBackend::tcod_conv2d`] is
//! one node of the autodiff graph on `Autodiff<Flex>` whose backward tcod writes
//! ([`autodiff`]), and whose three kernels are [`cpu_conv`]'s: the forward
//! ([`cpu_conv::conv2d`]), the input gradient ([`cpu_conv::input_gradient`], the forward kernel
//! on the turned filters) and the weight and bias gradients
//! ([`cpu_conv::parameter_gradients`]). The reflection padding of an `rconv` is folded into all
//! three, so no padded copy enters the graph.
//!
//! Only tensors on `Autodiff<Flex>` take this path ([`try_conv2d`]); ndarray and wgpu keep
//! burn's kernels and the workarounds of [`crate::ops::conv`], and `TCOD_CPU_CONV=off` turns it
//! off with the inference kernels, for comparisons within one build. It can go when burn-flex's
//! own convolution backward is as fast: `TCOD_CPU_CONV=off tcod bench train` against the default.

// `Err` hands the caller's tensor back untouched for burn to run; boxing it would cost an
// allocation per layer for nothing.
#![allow(clippy::result_large_err)]

mod autodiff;

use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Backend, Dispatch, Flex, TensorMetadata};
use burn::nn::conv::Conv2d;
use burn::tensor::{DType, Device, Tensor};
use burn_flex::FlexTensor;

use super::conv::own_padding;
use super::cpu_conv::flex::{contiguous, owned as flex_tensor, values};
use super::cpu_conv::{self, ConvShape, Padding};

/// The training convolution as a backend operation: `Flex` runs the kernels, `Autodiff` adds
/// the backward of [`autodiff`].
#[backend_extension(Flex, Autodiff)]
pub trait TrainConvBackend: Backend {
    /// The stride-1 convolution `shape` of `x` (`[N, in, H, W]`) with `weight`
    /// (`[out, in, k, k]`) and `bias` (`[out]`), its padding (zeros or one pixel of reflection)
    /// included.
    fn tcod_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        shape: ConvShape,
    ) -> FloatTensor<Self>;
}

/// The kernels the backward of [`TrainConvBackend::tcod_conv2d`] runs on the inner backend.
pub trait TrainConvGradients: Backend {
    /// `dX` for the output gradient `grad`.
    fn tcod_conv2d_input_grad(
        weight: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        shape: ConvShape,
    ) -> FloatTensor<Self>;

    /// `(dW, db)` for the output gradient `grad`.
    fn tcod_conv2d_parameter_grads(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        shape: ConvShape,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

/// `conv` applied to `x` (after one pixel of reflection when `reflect`, the conv then having no
/// padding of its own; with its own zero padding otherwise) as [`TrainConvBackend::tcod_conv2d`],
/// where [`applies`]; otherwise `Err(x)`, untouched, for burn to run.
pub fn try_conv2d(conv: &Conv2d, x: Tensor<4>, reflect: bool) -> Result<Tensor<4>, Tensor<4>> {
    let (Some(shape), Some(bias)) = (covered_shape(conv, &x, reflect), conv.bias.as_ref()) else {
        return Err(x);
    };
    let y = <Dispatch as TrainConvBackend>::tcod_conv2d(
        x.into_dispatch(),
        conv.weight.val().into_dispatch(),
        bias.val().into_dispatch(),
        shape,
    );
    Ok(Tensor::from_dispatch(y))
}

/// Whether [`try_conv2d`] runs `conv` on `x` with tcod's kernels: the kernels are enabled, `x`
/// and the weights are f32 on `Autodiff<Flex>`, and the layer is one they cover (stride 1, no
/// dilation or groups, a square kernel, a bias, the padding below the kernel size).
pub fn applies(conv: &Conv2d, x: &Tensor<4>, reflect: bool) -> bool {
    covered_shape(conv, x, reflect).is_some()
}

fn covered_shape(conv: &Conv2d, x: &Tensor<4>, reflect: bool) -> Option<ConvShape> {
    let device = x.device();
    let [kernel_h, kernel_w] = conv.kernel_size;
    let covered = cpu_conv::flex::is_enabled()
        && device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && x.dtype() == DType::F32
        && conv.weight.dtype() == DType::F32
        && conv.bias.is_some()
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && kernel_h == kernel_w;
    if !covered {
        return None;
    }
    let padding = match (reflect, own_padding(conv)) {
        (true, Some(0)) => Padding::Reflect1,
        (false, Some(pixels)) => Padding::Zero(pixels),
        _ => return None,
    };
    let [batch, channels_in, height, width] = x.dims();
    let [channels_out, weight_in, _, _] = conv.weight.dims();
    let shape = ConvShape {
        batch,
        channels_in,
        height,
        width,
        channels_out,
        kernel: kernel_h,
        padding,
    };
    (weight_in == channels_in && shape.is_supported()).then_some(shape)
}

/// Why a kernel refused a shape [`try_conv2d`] admitted: a bug, named with the shape.
fn refused(what: &str, shape: &ConvShape, error: cpu_conv::ConvError) -> ! {
    panic!("tcod's training convolution {what} refused {shape:?} after it was admitted: {error}")
}

impl TrainConvBackend for Flex {
    fn tcod_conv2d(
        x: FlexTensor,
        weight: FlexTensor,
        bias: FlexTensor,
        shape: ConvShape,
    ) -> FlexTensor {
        debug_assert_eq!(x.shape().dims::<4>()[0], shape.batch);
        let (x, weight, bias) = (contiguous(x), contiguous(weight), contiguous(bias));
        let output = cpu_conv::conv2d(&shape, values(&x), values(&weight), Some(values(&bias)))
            .unwrap_or_else(|error| refused("forward", &shape, error));
        let [height, width] = shape.output_size();
        flex_tensor(output, &[shape.batch, shape.channels_out, height, width])
    }
}

impl TrainConvGradients for Flex {
    fn tcod_conv2d_input_grad(
        weight: FlexTensor,
        grad: FlexTensor,
        shape: ConvShape,
    ) -> FlexTensor {
        let (weight, grad) = (contiguous(weight), contiguous(grad));
        let input = cpu_conv::input_gradient(&shape, values(&weight), values(&grad))
            .unwrap_or_else(|error| refused("input gradient", &shape, error));
        flex_tensor(
            input,
            &[shape.batch, shape.channels_in, shape.height, shape.width],
        )
    }

    fn tcod_conv2d_parameter_grads(
        x: FlexTensor,
        grad: FlexTensor,
        shape: ConvShape,
    ) -> (FlexTensor, FlexTensor) {
        let (x, grad) = (contiguous(x), contiguous(grad));
        let gradients = cpu_conv::parameter_gradients(&shape, values(&x), values(&grad))
            .unwrap_or_else(|error| refused("weight gradient", &shape, error));
        let k = shape.kernel;
        (
            flex_tensor(
                gradients.weight,
                &[shape.channels_out, shape.channels_in, k, k],
            ),
            flex_tensor(gradients.bias, &[shape.channels_out]),
        )
    }
}
