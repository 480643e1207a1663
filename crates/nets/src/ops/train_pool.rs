//! The networks' max-pool (kernel 3, stride 2, padding 1) in training on burn-flex, as one tcod
//! operation with its own forward and backward.
//!
//! Under autodiff burn-flex runs `max_pool2d_with_indices` and scatters the gradient back through
//! its generic ops: `tcod bench train --profile` measured Θ's pools at 3 % of its step at batch 4,
//! 128², the forward alone 11.6 ms over 24×128×128×4 values (a pass over them takes well under
//! one). Here the forward is [`resample::max_pool3_stride2_indexed`], which keeps each output's
//! winning input, and the backward [`resample::max_pool3_stride2_backward`] adds each output's
//! gradient there, through burn's backend-extension mechanism as for the convolutions
//! ([`super::train_conv`]).
//!
//! Only tensors on `Autodiff<Flex>` take this path; other backends keep burn's pool, and
//! `TCOD_CPU_CONV=off` turns it off with the other kernels. It can go when
//! `TCOD_CPU_CONV=off tcod bench train` is as fast.

// `Err` hands the caller's tensor back untouched for burn to run.
#![allow(clippy::result_large_err)]

use std::sync::Arc;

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

/// The max-pool as a backend operation: `Flex` runs the kernel, `Autodiff` adds the backward.
#[backend_extension(Flex, Autodiff)]
pub trait TrainPoolBackend: Backend {
    /// Max-pool kernel 3, stride 2, padding 1 of `x` (`[N, C, H, W]`).
    fn tcod_max_pool3(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// The kernels the autodiff node runs on the inner backend.
pub trait TrainPoolGradient: Backend {
    /// The pool of `x` and, per output, the flat index within its plane of the winning input.
    fn tcod_max_pool3_indexed(x: FloatTensor<Self>) -> (FloatTensor<Self>, Vec<u32>);

    /// `dX` (`[N, C, H, W]` with `[H, W] = input`) from the output gradient and the winners.
    fn tcod_max_pool3_backward(
        grad: FloatTensor<Self>,
        winners: &[u32],
        input: [usize; 2],
    ) -> FloatTensor<Self>;
}

/// The pool of `x` through [`TrainPoolBackend::tcod_max_pool3`] when `x` is an f32 tensor on
/// `Autodiff<Flex>` with no empty axis and the kernels are enabled; `Err(x)` otherwise.
pub fn try_max_pool3(x: Tensor<4>) -> Result<Tensor<4>, Tensor<4>> {
    let device = x.device();
    let applies = is_enabled()
        && device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && x.dtype() == DType::F32
        && x.dims().iter().all(|&side| side > 0);
    if !applies {
        return Err(x);
    }
    let y = <Dispatch as TrainPoolBackend>::tcod_max_pool3(x.into_dispatch());
    Ok(Tensor::from_dispatch(y))
}

fn pooled_dims([batch, channels, height, width]: [usize; 4]) -> [usize; 4] {
    [
        batch,
        channels,
        resample::pool_size(height),
        resample::pool_size(width),
    ]
}

impl TrainPoolBackend for Flex {
    fn tcod_max_pool3(x: FlexTensor) -> FlexTensor {
        let dims = x.shape().dims::<4>();
        let [batch, channels, height, width] = dims;
        let output =
            resample::max_pool3_stride2(values(&contiguous(x)), batch * channels, height, width);
        owned(output, &pooled_dims(dims))
    }
}

impl TrainPoolGradient for Flex {
    fn tcod_max_pool3_indexed(x: FlexTensor) -> (FlexTensor, Vec<u32>) {
        let dims = x.shape().dims::<4>();
        let [batch, channels, height, width] = dims;
        let (output, winners) = resample::max_pool3_stride2_indexed(
            values(&contiguous(x)),
            batch * channels,
            height,
            width,
        );
        (owned(output, &pooled_dims(dims)), winners)
    }

    fn tcod_max_pool3_backward(grad: FlexTensor, winners: &[u32], input: [usize; 2]) -> FlexTensor {
        let [batch, channels, _, _] = grad.shape().dims::<4>();
        let gradient = resample::max_pool3_stride2_backward(
            values(&contiguous(grad)),
            winners,
            batch * channels,
            input[0],
            input[1],
        );
        owned(gradient, &[batch, channels, input[0], input[1]])
    }
}

/// The pool's node: one parent, the input; the state is the winners and the input's size.
#[derive(Debug)]
struct PoolBackward;

impl<B: Backend + TrainPoolGradient> Backward<B, 1> for PoolBackward {
    type State = (Arc<Vec<u32>>, [usize; 2]);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let (winners, input) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| {
            B::tcod_max_pool3_backward(grad, &winners, input)
        });
    }
}

impl<B, C> TrainPoolBackend for Autodiff<B, C>
where
    B: Backend + TrainPoolBackend + TrainPoolGradient,
    C: CheckpointStrategy,
{
    fn tcod_max_pool3(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let [_, _, height, width] = x.shape().dims::<4>();
        match PoolBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let (output, winners) = B::tcod_max_pool3_indexed(x.into_primitive());
                prep.finish((Arc::new(winners), [height, width]), output)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::tcod_max_pool3(x.into_primitive())),
        }
    }
}
