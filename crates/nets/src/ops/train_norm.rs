//! The networks' group norms in training on burn-flex, with the ReLU that follows them, as one
//! tcod operation with its own forward and backward ([`group_norm`]).
//!
//! [`GroupNorm`](super::norm::GroupNorm)'s composed form (one-axis means, centre, square,
//! scale, shift, each operand expanded — the forms burn-wgpu needs, issue 17) is about ten
//! full-size element-wise passes forward and backward, each an autodiff node with its own
//! allocation, and the ReLU after it two more: `tcod bench train --profile` put the norms at
//! 11 % and the activations at 7 % of Θ's step at batch 4, 128², once the convolutions ran
//! tcod's kernels. Here the forward reads the activations twice and writes them once, the
//! backward reads them and their gradient twice and writes once, through burn's
//! backend-extension mechanism as for the convolutions ([`super::train_conv`]).
//!
//! Only tensors on `Autodiff<Flex>` take this path; other backends (and inference) keep the
//! composed form, and `TCOD_CPU_CONV=off` turns it off with the other kernels. It can go when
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
use super::cpu_conv::group_norm::{self, NormShape};
use super::norm::GroupNorm;

/// The group norm (and ReLU) as a backend operation: `Flex` runs the kernels, `Autodiff` adds
/// the backward.
#[backend_extension(Flex, Autodiff)]
pub trait TrainNormBackend: Backend {
    /// `x` (`[N, C, H, W]`) normalised per group of `shape`, scaled by `gamma` and shifted by
    /// `beta` (both `[C]`), then through a ReLU when `shape.relu`.
    fn tcod_group_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        shape: NormShape,
    ) -> FloatTensor<Self>;
}

/// The kernel the backward runs on the inner backend.
pub trait TrainNormGradients: Backend {
    /// `(dX, dγ, dβ)` for the output gradient `grad`.
    fn tcod_group_norm_backward(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        shape: NormShape,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// `norm` of `x`, then a ReLU when `relu`, through [`TrainNormBackend::tcod_group_norm`]
/// where [`applies`]; `Err(x)` otherwise, untouched.
pub fn try_group_norm(norm: &GroupNorm, x: Tensor<4>, relu: bool) -> Result<Tensor<4>, Tensor<4>> {
    let Some(shape) = covered_shape(norm, &x, relu) else {
        return Err(x);
    };
    let y = <Dispatch as TrainNormBackend>::tcod_group_norm(
        x.into_dispatch(),
        norm.gamma.val().into_dispatch(),
        norm.beta.val().into_dispatch(),
        shape,
    );
    Ok(Tensor::from_dispatch(y))
}

/// Whether [`try_group_norm`] runs `norm` on `x` with tcod's kernels: they are enabled, `x` and
/// the parameters are f32 on `Autodiff<Flex>`, and the norm has one γ and β per channel.
pub fn applies(norm: &GroupNorm, x: &Tensor<4>) -> bool {
    covered_shape(norm, x, false).is_some()
}

fn covered_shape(norm: &GroupNorm, x: &Tensor<4>, relu: bool) -> Option<NormShape> {
    let device = x.device();
    let [batch, channels, height, width] = x.dims();
    let shape = NormShape {
        batch,
        channels,
        height,
        width,
        groups: norm.kind.groups(channels),
        relu,
    };
    let covered = is_enabled()
        && device.is_autodiff()
        && device.without_autodiff() == Device::flex()
        && x.dtype() == DType::F32
        && norm.gamma.dtype() == DType::F32
        && norm.beta.dtype() == DType::F32
        && norm.gamma.dims() == [channels]
        && norm.beta.dims() == [channels]
        && shape.is_supported();
    covered.then_some(shape)
}

impl TrainNormBackend for Flex {
    fn tcod_group_norm(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        shape: NormShape,
    ) -> FlexTensor {
        let (x, gamma, beta) = (contiguous(x), contiguous(gamma), contiguous(beta));
        let y = group_norm::forward(&shape, values(&x), values(&gamma), values(&beta));
        owned(y, &[shape.batch, shape.channels, shape.height, shape.width])
    }
}

impl TrainNormGradients for Flex {
    fn tcod_group_norm_backward(
        x: FlexTensor,
        gamma: FlexTensor,
        beta: FlexTensor,
        grad: FlexTensor,
        shape: NormShape,
    ) -> (FlexTensor, FlexTensor, FlexTensor) {
        let (x, gamma, beta, grad) = (
            contiguous(x),
            contiguous(gamma),
            contiguous(beta),
            contiguous(grad),
        );
        let gradients = group_norm::backward(
            &shape,
            values(&x),
            values(&gamma),
            values(&beta),
            values(&grad),
        );
        (
            owned(
                gradients.input,
                &[shape.batch, shape.channels, shape.height, shape.width],
            ),
            owned(gradients.gamma, &[shape.channels]),
            owned(gradients.beta, &[shape.channels]),
        )
    }
}

/// The norm's node: its parents are the input, γ and β; all three are kept for the backward
/// (the statistics and the ReLU's mask are recomputed from them).
#[derive(Debug)]
struct NormBackward;

impl<B: Backend + TrainNormGradients> Backward<B, 3> for NormBackward {
    type State = (NodeId, NodeId, NodeId, NormShape);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x_state, gamma_state, beta_state, shape) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
        let gamma = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(gamma_state);
        let beta = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(beta_state);
        if node_x.is_none() && node_gamma.is_none() && node_beta.is_none() {
            return;
        }
        let (grad_x, grad_gamma, grad_beta) =
            B::tcod_group_norm_backward(x, gamma, beta, grad, shape);
        for (node, gradient) in [
            (node_x, grad_x),
            (node_gamma, grad_gamma),
            (node_beta, grad_beta),
        ] {
            if let Some(node) = node {
                grads.register::<B>(node.id, gradient);
            }
        }
    }
}

impl<B, C> TrainNormBackend for Autodiff<B, C>
where
    B: Backend + TrainNormBackend + TrainNormGradients,
    C: CheckpointStrategy,
{
    fn tcod_group_norm(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        shape: NormShape,
    ) -> FloatTensor<Self> {
        debug_assert_eq!(x.shape().dims::<4>()[1], shape.channels);
        let nodes = [x.node(), gamma.node(), beta.node()];
        match NormBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let gamma_state = prep.checkpoint(&gamma);
                let beta_state = prep.checkpoint(&beta);
                let output = B::tcod_group_norm(
                    x.into_primitive(),
                    gamma.into_primitive(),
                    beta.into_primitive(),
                    shape,
                );
                prep.finish((x_state, gamma_state, beta_state, shape), output)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::tcod_group_norm(
                x.into_primitive(),
                gamma.into_primitive(),
                beta.into_primitive(),
                shape,
            )),
        }
    }
}
