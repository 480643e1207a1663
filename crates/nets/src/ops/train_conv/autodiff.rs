//! The backward of [`TrainConvBackend::tcod_conv2d`] on `Autodiff<B>`: the input and
//! parameter gradients by the inner backend's [`TrainConvGradients`] kernels, each computed only
//! when a parent needs it. The input and weights are kept by burn's checkpointer, as burn's own
//! convolution keeps them.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::NodeId;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend};

use super::{TrainConvBackend, TrainConvGradients};
use crate::ops::cpu_conv::ConvShape;

/// The operation's node: its parents are the input, the weights and the bias.
#[derive(Debug)]
struct ConvBackward;

impl<B: Backend + TrainConvGradients> Backward<B, 3> for ConvBackward {
    type State = (NodeId, NodeId, ConvShape);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad = grads.consume::<B>(&ops.node);
        let (x_state, weight_state, shape) = ops.state;
        let x = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(x_state);
        let weight = checkpointer.retrieve_node_output::<B::FloatTensorPrimitive>(weight_state);
        if let Some(node) = node_x {
            let grad_x = B::tcod_conv2d_input_grad(weight, grad.clone(), shape);
            grads.register::<B>(node.id, grad_x);
        }
        if node_weight.is_some() || node_bias.is_some() {
            let (grad_weight, grad_bias) = B::tcod_conv2d_parameter_grads(x, grad, shape);
            if let Some(node) = node_weight {
                grads.register::<B>(node.id, grad_weight);
            }
            if let Some(node) = node_bias {
                grads.register::<B>(node.id, grad_bias);
            }
        }
    }
}

impl<B, C> TrainConvBackend for Autodiff<B, C>
where
    B: Backend + TrainConvBackend + TrainConvGradients,
    C: CheckpointStrategy,
{
    fn tcod_conv2d(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        shape: ConvShape,
    ) -> FloatTensor<Self> {
        let nodes = [x.node(), weight.node(), bias.node()];
        match ConvBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(mut prep) => {
                let x_state = prep.checkpoint(&x);
                let weight_state = prep.checkpoint(&weight);
                let output = B::tcod_conv2d(
                    x.into_primitive(),
                    weight.into_primitive(),
                    bias.into_primitive(),
                    shape,
                );
                prep.finish((x_state, weight_state, shape), output)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::tcod_conv2d(
                x.into_primitive(),
                weight.into_primitive(),
                bias.into_primitive(),
                shape,
            )),
        }
    }
}
