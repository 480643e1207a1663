//! The networks' ReLU and LeakyReLU in training on burn-flex, as one tcod operation with its
//! own forward and backward: one pass each.
//!
//! burn composes the LeakyReLU of a mask, a product and a selection, each an autodiff node with
//! a full-size allocation: `tcod bench train --profile` measured Θ's residual blocks' LeakyReLUs
//! at 35 ms of its 820 ms step at batch 4, 128² (1.2 ms forward for 262,144 values), once the
//! norms and convolutions ran tcod's kernels. Here `y = x` where `x > 0`, `slope·x` elsewhere,
//! and `dx = dy` or `slope·dy` by the same test, through burn's backend-extension mechanism as
//! for the convolutions ([`super::train_conv`]); a ReLU is slope 0. One pass on the calling
//! thread: the pass is bound by memory, and splitting it over the two cores measured slower
//! (0.40 against 0.32 ms for 1.6 M values).
//!
//! Only tensors on `Autodiff<Flex>` take this path; other backends keep burn's activations,
//! and `TCOD_CPU_CONV=off` turns it off with the other kernels. It can go when
//! `TCOD_CPU_CONV=off tcod bench train` is as fast.

// `Err` hands the caller's tensor back untouched for burn to run.
#![allow(clippy::result_large_err)]

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::NodeId;
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Autodiff, Backend, Dispatch, Flex, TensorMetadata};
use burn::tensor::{DType, Device, Tensor};
use burn_flex::FlexTensor;

use super::cpu_conv::flex::{contiguous, is_enabled, owned, values};

/// The (leaky) ReLU as a backend operation: `Flex` runs it, `Autodiff` adds the backward.
#[backend_extension(Flex, Autodiff)]
pub trait TrainActivationBackend: Backend {
    /// `x` where `x > 0`, `slope·x` elsewhere (`slope` 0: a ReLU).
    fn tcod_leaky_relu(x: FloatTensor<Self>, slope: f32) -> FloatTensor<Self>;
}

/// The kernel the backward runs on the inner backend.
pub trait TrainActivationGradient: Backend {
    /// `dy` where `x > 0`, `slope·dy` elsewhere.
    fn tcod_leaky_relu_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        slope: f32,
    ) -> FloatTensor<Self>;
}

/// `x` through [`TrainActivationBackend::tcod_leaky_relu`] when it is an f32 tensor on
/// `Autodiff<Flex>` and the kernels are enabled; `Err(x)` otherwise.
pub fn try_leaky_relu(x: Tensor<4>, slope: f32) -> Result<Tensor<4>, Tensor<4>> {
    let device = x.device();
    let applies = is_enabled()
        && device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && x.dtype() == DType::F32;
    if !applies {
        return Err(x);
    }
    let y = <Dispatch as TrainActivationBackend>::tcod_leaky_relu(x.into_dispatch(), slope);
    Ok(Tensor::from_dispatch(y))
}

/// `out = x` where `x > 0`, `slope·x` elsewhere.
fn forward_values(out: &mut [f32], x: &[f32], slope: f32) {
    for (out, &x) in out.iter_mut().zip(x) {
        *out = if x > 0.0 { x } else { slope * x };
    }
}

/// `out = dy` where `x > 0`, `slope·dy` elsewhere.
fn backward_values(out: &mut [f32], x: &[f32], dy: &[f32], slope: f32) {
    for ((out, &x), &dy) in out.iter_mut().zip(x).zip(dy) {
        *out = if x > 0.0 { dy } else { slope * dy };
    }
}

impl TrainActivationBackend for Flex {
    fn tcod_leaky_relu(x: FlexTensor, slope: f32) -> FlexTensor {
        let dims = x.shape().dims::<4>();
        let x = contiguous(x);
        let x = values(&x);
        let mut y = vec![0.0f32; x.len()];
        forward_values(&mut y, x, slope);
        owned(y, &dims)
    }
}

impl TrainActivationGradient for Flex {
    fn tcod_leaky_relu_backward(x: FlexTensor, grad: FlexTensor, slope: f32) -> FlexTensor {
        let dims = x.shape().dims::<4>();
        let (x, grad) = (contiguous(x), contiguous(grad));
        let (x, grad) = (values(&x), values(&grad));
        let mut dx = vec![0.0f32; x.len()];
        backward_values(&mut dx, x, grad, slope);
        owned(dx, &dims)
    }
}

/// The activation's node: one parent, the input, kept for the backward's test.
#[derive(Debug)]
struct ActivationBackward;

impl<B: Backend + TrainActivationGradient> Backward<B, 1> for ActivationBackward {
    type State = (NodeId, f32);

    fn backward(
        self,
        ops: Ops<Self::State, 1>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x_state, slope) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
        if let Some(node) = node_x {
            grads.register::<B>(node.id, B::tcod_leaky_relu_backward(x, grad, slope));
        }
    }
}

impl<B, C> TrainActivationBackend for Autodiff<B, C>
where
    B: Backend + TrainActivationBackend + TrainActivationGradient,
    C: CheckpointStrategy,
{
    fn tcod_leaky_relu(x: FloatTensor<Self>, slope: f32) -> FloatTensor<Self> {
        match ActivationBackward
            .prepare::<C>([x.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let output = B::tcod_leaky_relu(x.into_primitive(), slope);
                prep.finish((x_state, slope), output)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::tcod_leaky_relu(x.into_primitive(), slope)),
        }
    }
}
