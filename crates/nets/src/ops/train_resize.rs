//! The networks' bilinear resizes in training on burn-flex, as one tcod operation with tcod's
//! own forward and backward.
//!
//! Under autodiff the resizes are otherwise [`gather`](super::gather)'s index selections (burn's
//! bilinear `interpolate` has no working backward on wgpu, issue 17), whose backward is a scatter
//! per selection: `tcod bench train --profile` measured the resizes at 8 % of Θ's step once the
//! convolutions ran tcod's kernels. Here the forward is [`resample::resize_bilinear`] and the
//! backward [`resample::resize_bilinear_backward`], the transposed separable taps, through
//! burn's backend-extension mechanism as for the convolutions ([`super::train_conv`]).
//!
//! Only tensors on `Autodiff<Flex>` take this path; other backends keep the index selections,
//! and `TCOD_CPU_CONV=off` turns it off with the other kernels. It can go when burn-flex's
//! `interpolate` backward is as fast and burn-wgpu's works.

// `Err` hands the caller's tensor back untouched for burn to run.
#![allow(clippy::result_large_err)]

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{unary, Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Autodiff, Backend, Dispatch, Flex, TensorMetadata};
use burn::tensor::{DType, Device, Tensor};
use burn_flex::FlexTensor;

use super::cpu_conv::flex::{contiguous, is_enabled, owned, values};
use super::cpu_conv::resample;

/// Bilinear resizing as a backend operation: `Flex` runs the kernels, `Autodiff` adds the
/// backward.
#[backend_extension(Flex, Autodiff)]
pub trait TrainResizeBackend: Backend {
    /// `x` (`[N, C, H, W]`) resized to `size` = `[H', W']`, PyTorch's bilinear coordinates.
    fn tcod_resize_bilinear(
        x: FloatTensor<Self>,
        size: [usize; 2],
        align_corners: bool,
    ) -> FloatTensor<Self>;
}

/// The kernel the backward runs on the inner backend.
pub trait TrainResizeGradient: Backend {
    /// `dX` (`[N, C, H, W]` with `[H, W] = input`) from the output gradient `grad`.
    fn tcod_resize_bilinear_backward(
        grad: FloatTensor<Self>,
        input: [usize; 2],
        align_corners: bool,
    ) -> FloatTensor<Self>;
}

/// `x` resized through [`TrainResizeBackend::tcod_resize_bilinear`] when it is an f32 tensor
/// on `Autodiff<Flex>` with no empty axis and the kernels are enabled; `Err(x)` otherwise.
pub fn try_resize_bilinear(
    x: Tensor<4>,
    size: [usize; 2],
    align_corners: bool,
) -> Result<Tensor<4>, Tensor<4>> {
    let device = x.device();
    let applies = is_enabled()
        && device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && x.dtype() == DType::F32
        && x.dims().iter().chain(&size).all(|&side| side > 0);
    if !applies {
        return Err(x);
    }
    let y = <Dispatch as TrainResizeBackend>::tcod_resize_bilinear(
        x.into_dispatch(),
        size,
        align_corners,
    );
    Ok(Tensor::from_dispatch(y))
}

impl TrainResizeBackend for Flex {
    fn tcod_resize_bilinear(x: FlexTensor, size: [usize; 2], align_corners: bool) -> FlexTensor {
        let [batch, channels, height, width] = x.shape().dims::<4>();
        let output = resample::resize_bilinear(
            values(&contiguous(x)),
            batch * channels,
            height,
            width,
            size,
            align_corners,
        );
        owned(output, &[batch, channels, size[0], size[1]])
    }
}

impl TrainResizeGradient for Flex {
    fn tcod_resize_bilinear_backward(
        grad: FlexTensor,
        input: [usize; 2],
        align_corners: bool,
    ) -> FlexTensor {
        let [batch, channels, height, width] = grad.shape().dims::<4>();
        let gradient = resample::resize_bilinear_backward(
            values(&contiguous(grad)),
            batch * channels,
            input,
            [height, width],
            align_corners,
        );
        owned(gradient, &[batch, channels, input[0], input[1]])
    }
}

/// The resize's node: one parent, the input; the state is the input's size.
#[derive(Debug)]
struct ResizeBackward;

impl<B: Backend + TrainResizeGradient> Backward<B, 1> for ResizeBackward {
    type State = ([usize; 2], bool);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let (input, align_corners) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::tcod_resize_bilinear_backward(grad, input, align_corners)
        });
    }
}

impl<B, C> TrainResizeBackend for Autodiff<B, C>
where
    B: Backend + TrainResizeBackend + TrainResizeGradient,
    C: CheckpointStrategy,
{
    fn tcod_resize_bilinear(
        x: FloatTensor<Self>,
        size: [usize; 2],
        align_corners: bool,
    ) -> FloatTensor<Self> {
        let [_, _, height, width] = x.shape().dims::<4>();
        match ResizeBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => prep.finish(
                ([height, width], align_corners),
                B::tcod_resize_bilinear(x.into_primitive(), size, align_corners),
            ),
            OpsKind::UnTracked(prep) => prep.finish(B::tcod_resize_bilinear(
                x.into_primitive(),
                size,
                align_corners,
            )),
        }
    }
}
