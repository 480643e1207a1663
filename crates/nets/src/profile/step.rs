//! Forward and backward time per layer of a training step, for `tcod bench train --profile`.
//!
//! A training step's backward pass runs inside burn's autodiff graph, where no layer can be
//! timed on its own. So while a recording is active, every layer seam of [`crate::layers`]
//! registers a *replay* of itself: its label, its input shapes and the operation with its
//! module (the same parameters, tracked as in the step). [`replay`] then runs each distinct
//! layer alone on the autodiff device — fresh inputs that require gradients, the operation,
//! then `backward` seeded with ones — and times both passes. Each layer's times multiplied by
//! its calls give the step's split by operator; what the replays do not cover (the loss,
//! element-wise glue, gradient accumulation, the optimiser) is the step's time minus their sum.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use burn::tensor::{Device, Distribution, Tensor};

/// A layer's operation on its inputs, as a replay runs it.
pub type LayerOp = Arc<dyn Fn(Vec<Tensor<4>>) -> Tensor<4> + Send + Sync>;

/// One distinct layer of a recorded pass: the operation, the shapes it was called with, and
/// how many times the pass called it with those shapes.
#[derive(Clone)]
pub struct LayerReplay {
    /// The layer's label (e.g. `conv 3x3 52→24 @512x512`).
    pub label: String,
    /// The operator family (`conv`, `norm`, `pad`, …), for the per-family totals.
    pub family: &'static str,
    /// Shapes `[N, C, H, W]` of its inputs.
    pub input_dims: Vec<[usize; 4]>,
    /// How many times the pass called it with these shapes.
    pub calls: usize,
    op: LayerOp,
}

impl std::fmt::Debug for LayerReplay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LayerReplay")
            .field("label", &self.label)
            .field("family", &self.family)
            .field("input_dims", &self.input_dims)
            .field("calls", &self.calls)
            .finish_non_exhaustive()
    }
}

// Per thread: the network code (and so every seam) runs on the thread that called the forward
// pass, and other threads' passes — tests running side by side — must not be counted.
thread_local! {
    static RECORDING: RefCell<Option<BTreeMap<String, LayerReplay>>> = const { RefCell::new(None) };
}

/// Whether this thread is recording (the seams build their replays only then).
pub fn is_recording() -> bool {
    RECORDING.with(|recording| recording.borrow().is_some())
}

/// Registers a call of a layer while a recording is active: `make_op` (called only for the
/// first call with these shapes) builds the replayable operation.
pub fn observe(
    family: &'static str,
    label: impl FnOnce() -> String,
    inputs: &[&Tensor<4>],
    make_op: impl FnOnce() -> LayerOp,
) {
    if !is_recording() {
        return;
    }
    let input_dims: Vec<[usize; 4]> = inputs.iter().map(|x| x.dims()).collect();
    let label = label();
    let key = format!("{family}|{label}|{input_dims:?}");
    RECORDING.with(|recording| {
        if let Some(replays) = recording.borrow_mut().as_mut() {
            replays
                .entry(key)
                .and_modify(|replay| replay.calls += 1)
                .or_insert_with(|| LayerReplay {
                    label,
                    family,
                    input_dims,
                    calls: 1,
                    op: make_op(),
                });
        }
    });
}

/// Runs `pass` with recording on (on this thread) and returns the distinct layers it called.
/// Recordings do not nest: an inner one ends the outer.
pub fn record<T>(pass: impl FnOnce() -> T) -> (T, Vec<LayerReplay>) {
    RECORDING.with(|recording| *recording.borrow_mut() = Some(BTreeMap::new()));
    let result = pass();
    let replays = RECORDING
        .with(|recording| recording.borrow_mut().take())
        .unwrap_or_default();
    (result, replays.into_values().collect())
}

/// One layer's time in a step: per call (best of the repeats) and for all its calls.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LayerStepTime {
    /// The layer's label (e.g. `conv 3x3 52→24 @512x512`).
    pub label: String,
    /// The operator family (`conv`, `norm`, `pad`, …).
    pub family: &'static str,
    /// How many times the step calls it.
    pub calls: usize,
    /// Forward of one call, in ms.
    pub forward_ms: f64,
    /// Backward of one call, in ms.
    pub backward_ms: f64,
}

impl LayerStepTime {
    /// Forward and backward of all the step's calls, in ms.
    pub fn total_ms(&self) -> f64 {
        self.calls as f64 * (self.forward_ms + self.backward_ms)
    }
}

/// Why a replay could not be timed.
#[derive(Debug, thiserror::Error)]
#[error("replaying `{label}`: {message}")]
pub struct ReplayError {
    /// The label of the layer whose replay failed.
    pub label: String,
    /// What went wrong.
    pub message: String,
}

/// Times every replay on `device` (an autodiff device): the fastest forward and the fastest
/// backward of `repeats + 1` runs (the first warms up); largest step total first.
pub fn replay(
    replays: &[LayerReplay],
    device: &Device,
    repeats: usize,
    mut on_layer: impl FnMut(),
) -> Result<Vec<LayerStepTime>, ReplayError> {
    let mut times = Vec::with_capacity(replays.len());
    for layer in replays {
        let failure = |message: String| ReplayError {
            label: layer.label.clone(),
            message,
        };
        let mut best = (f64::INFINITY, f64::INFINITY);
        for _ in 0..=repeats.max(1) {
            let inputs: Vec<Tensor<4>> = layer
                .input_dims
                .iter()
                .map(|&dims| {
                    Tensor::random(dims, Distribution::Normal(0.0, 1.0), device).require_grad()
                })
                .collect();
            device.sync().map_err(|e| failure(e.to_string()))?;
            let start = Instant::now();
            let output = (layer.op)(inputs);
            device.sync().map_err(|e| failure(e.to_string()))?;
            let forward = start.elapsed();
            let start = Instant::now();
            let gradients = output.backward();
            device.sync().map_err(|e| failure(e.to_string()))?;
            let backward = start.elapsed();
            drop(gradients);
            best = (best.0.min(ms(forward)), best.1.min(ms(backward)));
        }
        times.push(LayerStepTime {
            label: layer.label.clone(),
            family: layer.family,
            calls: layer.calls,
            forward_ms: best.0,
            backward_ms: best.1,
        });
        on_layer();
    }
    times.sort_by(|a, b| {
        b.total_ms()
            .total_cmp(&a.total_ms())
            .then_with(|| a.label.cmp(&b.label))
    });
    Ok(times)
}

fn ms(duration: Duration) -> f64 {
    duration.as_secs_f64() * 1e3
}
