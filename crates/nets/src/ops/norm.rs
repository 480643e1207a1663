//! The networks' group norms (layer norm = one group, instance norm = one group per channel),
//! with their statistics reduced one image axis at a time.
//!
//! burn's `GroupNorm` flattens each group into one axis and reduces it with a single
//! `mean_dim`. Issue 17 found Θ and Φ wrong on burn-wgpu 0.22.1 exactly once a norm group holds
//! more than 2¹⁸ elements, which points at a `mean_dim`/`sum_dim` over so long an axis
//! (cubek-reduce 0.3.1); `crates/nets/tests/wgpu_reductions.rs` pins it and it measured the
//! fault on lavapipe. Reducing W, then H, then (layer norm) C gives the same
//! statistics — every partial mean covers the same number of elements — with no reduced axis
//! longer than an image side, on every backend. The reproducing test is
//! `crates/nets/tests/wgpu_reductions.rs`; once it passes with burn's `GroupNorm`, this module
//! can go back to it (the parameter names `gamma`/`beta` are the same).

use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

/// ε of every normalisation layer (PyTorch's default).
pub const NORM_EPSILON: f64 = 1e-5;

/// How a U-Net normalises its activations. Both have one scale and one shift per channel, so
/// the parameter count and the checkpoint layout are the same either way; the choice is stored
/// next to the weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormKind {
    /// Group norm with one group: statistics over C×H×W (what the release uses everywhere).
    #[default]
    Layer,
    /// Statistics per channel over H×W (what the paper describes for Φ).
    Instance,
}

impl NormKind {
    /// The name used in manifests and safetensors metadata.
    pub fn name(self) -> &'static str {
        match self {
            NormKind::Layer => "layer",
            NormKind::Instance => "instance",
        }
    }

    /// Parses the name written by [`NormKind::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "layer" => Some(NormKind::Layer),
            "instance" => Some(NormKind::Instance),
            _ => None,
        }
    }

    /// The group count of the group norm that implements this normalisation.
    pub fn groups(self, channels: usize) -> usize {
        match self {
            NormKind::Layer => 1,
            NormKind::Instance => channels,
        }
    }
}

/// An affine normalisation of `[N, C, H, W]` activations: one scale `gamma` and one shift
/// `beta` per channel, statistics per sample over C×H×W (layer) or per channel over H×W
/// (instance).
#[derive(Module, Debug)]
pub struct GroupNorm {
    /// Per-channel scale, `[C]`.
    pub gamma: Param<Tensor<1>>,
    /// Per-channel shift, `[C]`.
    pub beta: Param<Tensor<1>>,
    /// Layer or instance norm: which statistics are taken.
    #[module(skip)]
    pub kind: NormKind,
}

impl GroupNorm {
    /// `channels` channels, `gamma = 1`, `beta = 0` (PyTorch's initialisation).
    pub fn new(kind: NormKind, channels: usize, device: &Device) -> Self {
        Self {
            gamma: Param::from_tensor(Tensor::ones([channels], device)),
            beta: Param::from_tensor(Tensor::zeros([channels], device)),
            kind,
        }
    }

    /// `(x − mean) / sqrt(var + ε) · gamma + beta`, with the biased variance as PyTorch uses.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        crate::profile::step::observe(
            "norm",
            || {
                let [_, channels, height, width] = x.dims();
                format!("{} norm {channels}ch @{width}x{height}", self.kind.name())
            },
            &[&x],
            || {
                let norm = self.clone();
                std::sync::Arc::new(move |mut inputs: Vec<Tensor<4>>| {
                    norm.normalise(inputs.remove(0))
                })
            },
        );
        self.normalise(x)
    }

    /// The scale `gamma / sqrt(var + ε)` is formed on the small statistics tensor, so the
    /// full-size work is four element-wise passes (centre, square, scale, shift) rather than
    /// five, in the backward too. Every per-group or per-channel operand is expanded
    /// explicitly, so its gradient is reduced one axis at a time (`expand`'s backward) rather
    /// than by one multi-axis `sum_dims` (an implicit broadcast's), which burn-wgpu gets wrong
    /// over a layer norm's C·H·W (issue 17; `tests/wgpu_reductions.rs` measures it, and
    /// `tests/wgpu_backward.rs` fails without the expansion: 8.4e-4 at 24×112×144).
    fn normalise(&self, x: Tensor<4>) -> Tensor<4> {
        let dims = x.dims();
        let channels = dims[1];
        let mean = self.statistic(x.clone());
        let centred = x - mean.expand(dims);
        let variance = self.statistic(centred.clone().square());
        let scale = self.gamma.val().reshape([1, channels, 1, 1])
            * variance.add_scalar(NORM_EPSILON).sqrt().recip();
        centred * scale.expand(dims) + self.beta.val().reshape([1, channels, 1, 1]).expand(dims)
    }

    /// The mean over each group, kept broadcastable: `[N, 1, 1, 1]` or `[N, C, 1, 1]`.
    fn statistic(&self, x: Tensor<4>) -> Tensor<4> {
        let per_channel = x.mean_dim(3).mean_dim(2);
        match self.kind {
            NormKind::Layer => per_channel.mean_dim(1),
            NormKind::Instance => per_channel,
        }
    }
}
