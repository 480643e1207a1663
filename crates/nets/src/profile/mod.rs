//! Where a network's time goes, for `tcod bench nets --profile` and `tcod bench train
//! --profile`: [`forward`] times each layer of an inference pass as it runs; [`step`] replays
//! each layer of a training step alone to time its forward and backward;
//! [`bench`](mod@bench) times whole forward passes.
//!
//! The layer seams of [`crate::layers`] and [`crate::ops`] report to both through the helpers
//! below; outside a recording they cost one atomic load (forward) or one thread-local read
//! (step).

pub mod bench;
pub mod forward;
pub mod step;

use std::sync::Arc;

use burn::module::Module;
use burn::tensor::Tensor;

/// [`forward::record`] with a label made beforehand.
pub(crate) fn record<T>(label: &str, op: impl FnOnce() -> T) -> T {
    forward::record(|| label.to_string(), op)
}

/// Registers a layer with its module for a training-step profile; the module is cloned only
/// while one is recorded.
pub(crate) fn observe_module<M>(
    family: &'static str,
    label: &str,
    x: &Tensor<4>,
    module: &M,
    op: fn(&M, Tensor<4>) -> Tensor<4>,
) where
    M: Module + Clone + Send + Sync + 'static,
{
    step::observe(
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
pub(crate) fn observe_op(
    family: &'static str,
    label: &str,
    x: &Tensor<4>,
    op: impl Fn(Tensor<4>) -> Tensor<4> + Send + Sync + 'static,
) {
    step::observe(
        family,
        || label.to_string(),
        &[x],
        || Arc::new(move |mut inputs: Vec<Tensor<4>>| op(inputs.remove(0))),
    );
}

/// `label channels @WxH` of a tensor, how the profiles name a parameter-free layer.
pub(crate) fn op_label(op: &str, x: &Tensor<4>) -> String {
    let [_, channels, height, width] = x.dims();
    format!("{op} {channels}ch @{width}x{height}")
}
