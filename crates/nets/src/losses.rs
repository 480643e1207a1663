//! The training losses of Θ and Φ (docs/method.md §3), on backend-erased, autodiff-ready tensors.
//!
//! Every map is `[B,1,H,W]`; `mask` is a float 0/1 map of the same shape marking valid ground
//! truth. Every loss is a masked mean, `Σ mask·err / max(Σ mask, 1)`: means over valid pixels,
//! and exactly 0 (not NaN) when nothing is valid, so a batch without ground truth contributes
//! nothing instead of poisoning the optimiser. Values at invalid pixels must be finite (the
//! datasets store invalid ground truth as 0), since `0·∞` is NaN.
//!
//! In training all depths (d_t, d_p, g) are inverse depths; the blend and the losses are taken
//! in that space (docs/method.md §3).

use burn::tensor::activation::sigmoid;
use burn::tensor::{Bool, Tensor};

use crate::vgg::Vgg16Features;

/// PyTorch's `BCELoss` clamps its logarithms here, so that α = 0 or 1 gives a finite loss.
pub const BCE_LOG_FLOOR: f32 = -100.0;

fn check_same(name: &str, tensors: &[&Tensor<4>]) {
    let dims = tensors[0].dims();
    for tensor in &tensors[1..] {
        assert_eq!(
            tensor.dims(),
            dims,
            "{name}: every map must have the same shape"
        );
    }
}

/// `Σ mask·values / max(Σ mask, 1)`.
fn masked_mean(values: Tensor<4>, mask: Tensor<4>) -> Tensor<1> {
    let count = mask.clone().sum().clamp_min(1.0);
    (values * mask).sum() / count
}

/// The indicator `1[|d_t − g| < |d_p − g|]`: 1 where the new depth is the better one, 0 where
/// the prior is at least as good (ties go to the prior). No gradient flows through it.
pub fn alpha_target(depth: Tensor<4>, prior_depth: Tensor<4>, gt: Tensor<4>) -> Tensor<4> {
    check_same("alpha_target", &[&depth, &prior_depth, &gt]);
    let gt = gt.detach();
    let new_error = (depth.detach() - gt.clone()).abs();
    let prior_error = (prior_depth.detach() - gt).abs();
    new_error.lower(prior_error).float()
}

/// The training blend `d_f = α·d_t + (1−α)·d_p`, α the weight of the new depth (paper Eq. 1).
pub fn blend(alpha: Tensor<4>, depth: Tensor<4>, prior_depth: Tensor<4>) -> Tensor<4> {
    check_same("blend", &[&alpha, &depth, &prior_depth]);
    alpha.clone() * depth + (alpha.neg().add_scalar(1.0)) * prior_depth
}

/// Mean `|pred − target|` over valid pixels (Θ's `‖d_f − g‖₁`).
pub fn masked_l1(pred: Tensor<4>, target: Tensor<4>, mask: Tensor<4>) -> Tensor<1> {
    check_same("masked_l1", &[&pred, &target, &mask]);
    masked_mean((pred - target).abs(), mask)
}

/// BCE of `α = sigmoid(alpha_logits)` against [`alpha_target`], mean over valid pixels, in the
/// stable logits form `max(z, 0) − z·y + log(1 + exp(−|z|))` (no overflow for any z).
///
/// `max(z, 0)` is written `(z + |z|)/2`: then the kinks of `max` and `|·|` at z = 0 cancel for
/// any subgradient convention and autodiff gives `sigmoid(z) − y` everywhere, z = 0 included
/// (`clamp_min` would give 1 − y there, twice the true value at α = ½).
pub fn alpha_bce_with_logits(
    alpha_logits: Tensor<4>,
    depth: Tensor<4>,
    prior_depth: Tensor<4>,
    gt: Tensor<4>,
    mask: Tensor<4>,
) -> Tensor<1> {
    check_same("alpha_bce_with_logits", &[&alpha_logits, &mask]);
    let y = alpha_target(depth, prior_depth, gt);
    let z = alpha_logits;
    let softplus_tail = z.clone().abs().neg().exp().log1p();
    let positive_part = (z.clone() + z.clone().abs()).mul_scalar(0.5);
    let loss = positive_part - z * y + softplus_tail;
    masked_mean(loss, mask)
}

/// BCE on probabilities α, as PyTorch's `BCELoss` computes it (logarithms clamped at −100);
/// for tests and diagnostics. Train on [`alpha_bce_with_logits`], which is stable.
pub fn alpha_bce(
    alpha: Tensor<4>,
    depth: Tensor<4>,
    prior_depth: Tensor<4>,
    gt: Tensor<4>,
    mask: Tensor<4>,
) -> Tensor<1> {
    check_same("alpha_bce", &[&alpha, &mask]);
    let y = alpha_target(depth, prior_depth, gt);
    let log_alpha = alpha.clone().log().clamp_min(BCE_LOG_FLOOR);
    let log_rest = alpha.neg().add_scalar(1.0).log().clamp_min(BCE_LOG_FLOOR);
    let loss = (y.clone() * log_alpha + y.neg().add_scalar(1.0) * log_rest).neg();
    masked_mean(loss, mask)
}

/// One direction's `(Σ valid·|Δpred − Δtarget|, Σ valid)` over forward differences along `dim`
/// (2 = y, 3 = x), a difference being valid when both of its pixels are.
fn difference_terms(
    pred: &Tensor<4>,
    target: &Tensor<4>,
    mask: &Tensor<4>,
    dim: usize,
) -> Option<(Tensor<1>, Tensor<1>)> {
    let size = pred.dims()[dim];
    if size < 2 {
        return None;
    }
    let forward =
        |x: &Tensor<4>| x.clone().narrow(dim, 1, size - 1) - x.clone().narrow(dim, 0, size - 1);
    let valid = mask.clone().narrow(dim, 1, size - 1) * mask.clone().narrow(dim, 0, size - 1);
    let error = (forward(pred) - forward(target)).abs();
    Some(((error * valid.clone()).sum(), valid.sum()))
}

/// L_G: the L1 distance between the forward finite differences (x and y) of `pred` and of
/// `target`, over the differences whose two pixels are both valid (a difference touching an
/// invalid pixel compares against a meaningless ground-truth step).
///
/// The mean is pooled: all valid x- and y-differences together, `Σ_x + Σ_y` over
/// `max(n_x + n_y, 1)`, so each valid difference weighs the same whatever its direction (the
/// paper does not say; averaging two per-direction means would over-weight the rarer one).
pub fn gradient_l1(pred: Tensor<4>, target: Tensor<4>, mask: Tensor<4>) -> Tensor<1> {
    check_same("gradient_l1", &[&pred, &target, &mask]);
    let terms: Vec<_> = [3, 2]
        .into_iter()
        .filter_map(|dim| difference_terms(&pred, &target, &mask, dim))
        .collect();
    let Some((sum, count)) = terms
        .into_iter()
        .reduce(|(s0, c0), (s1, c1)| (s0 + s1, c0 + c1))
    else {
        // A 1×1 map has no differences; keep the graph-free zero on the right device.
        return Tensor::zeros([1], &pred.device());
    };
    sum / count.clamp_min(1.0)
}

/// L_Φ, the aleatoric loss of Kendall & Gal (2017): mean over valid pixels of
/// `exp(−s)·|d − g| + λ_s·s`, `s` the predicted log-uncertainty (docs/method.md: λ_s = 0.03). Confident
/// pixels pay for their error, uncertain ones for their uncertainty.
pub fn aleatoric(
    log_uncertainty: Tensor<4>,
    depth: Tensor<4>,
    gt: Tensor<4>,
    mask: Tensor<4>,
    lambda_s: f64,
) -> Tensor<1> {
    check_same("aleatoric", &[&log_uncertainty, &depth, &gt, &mask]);
    let s = log_uncertainty;
    let loss = s.clone().neg().exp() * (depth - gt).abs() + s.mul_scalar(lambda_s);
    masked_mean(loss, mask)
}

/// The unweighted terms of Θ's loss `L_Θ`, each a scalar `[1]` tensor.
#[derive(Debug, Clone)]
pub struct TemporalLossTerms {
    /// `‖d_f − g‖₁` over valid pixels.
    pub l1: Tensor<1>,
    /// BCE of α against `1[|d_t − g| < |d_p − g|]`.
    pub bce: Tensor<1>,
    /// L_G on `d_f` against `g`.
    pub gradient: Tensor<1>,
    /// The VGG-16 perceptual loss of `d_f` against `g`, when a feature stack was given.
    pub vgg: Option<Tensor<1>>,
}

impl TemporalLossTerms {
    /// `l1·L1 + bce·BCE + gradient·L_G + vgg·VGG` (docs/method.md: 10, 0.1, 0.05, 0.05). An absent VGG
    /// term contributes nothing, whatever its weight.
    pub fn weighted(&self, l1: f64, bce: f64, gradient: f64, vgg: f64) -> Tensor<1> {
        let total = self.l1.clone().mul_scalar(l1)
            + self.bce.clone().mul_scalar(bce)
            + self.gradient.clone().mul_scalar(gradient);
        match &self.vgg {
            Some(term) => total + term.clone().mul_scalar(vgg),
            None => total,
        }
    }
}

/// Every term of `L_Θ` for Θ's logits: blends `d_f = sigmoid(z)·d_t + (1 − sigmoid(z))·d_p`,
/// then takes L1, L_G and (with `vgg`) the perceptual loss of `d_f` against `g`, and the BCE
/// on the logits. The perceptual loss sees `g·mask` as its target, so it honours the same
/// validity as the other terms (it treats `target ≤ 0` as invalid).
pub fn temporal_loss_terms(
    alpha_logits: Tensor<4>,
    depth: Tensor<4>,
    prior_depth: Tensor<4>,
    gt: Tensor<4>,
    mask: Tensor<4>,
    vgg: Option<&Vgg16Features>,
) -> TemporalLossTerms {
    check_same(
        "temporal_loss_terms",
        &[&alpha_logits, &depth, &prior_depth, &gt, &mask],
    );
    let alpha = sigmoid(alpha_logits.clone());
    let fused = blend(alpha, depth.clone(), prior_depth.clone());
    let l1 = masked_l1(fused.clone(), gt.clone(), mask.clone());
    let gradient = gradient_l1(fused.clone(), gt.clone(), mask.clone());
    let vgg = vgg.map(|features| features.perceptual_loss(fused, gt.clone() * mask.clone()));
    let bce = alpha_bce_with_logits(alpha_logits, depth, prior_depth, gt, mask);
    TemporalLossTerms {
        l1,
        bce,
        gradient,
        vgg,
    }
}

/// A float 0/1 mask of the pixels where `gt > 0` (the datasets' convention for valid ground
/// truth), without gradient.
pub fn valid_mask(gt: Tensor<4>) -> Tensor<4> {
    let valid: Tensor<4, Bool> = gt.detach().greater_elem(0.0);
    valid.float()
}
