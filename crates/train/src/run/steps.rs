//! Θ and Φ as burn-train learner models: the training step (forward, loss, backward) and the
//! validation step of each, on the batches of [`crate::loader`].

use std::sync::Arc;

use burn::module::Module;
use burn::tensor::ExecutionError;
use burn::tensor::{Tensor, TensorReadError};
use burn::train::metric::{Adaptor, ItemLazy, LossInput};
use burn::train::{InferenceStep, TrainOutput, TrainStep};
use tcod_nets::input::{crop, pad_edge, pad_to_multiple};
use tcod_nets::losses::{aleatoric, blend, masked_l1, temporal_loss_terms};
use tcod_nets::{SpatialFusionNet, TemporalFusionNet, Vgg16Features};

use crate::loader::{PhiBatch, ThetaBatch};
use crate::recipe::TemporalLossWeights;
use crate::run::log::RunLog;

/// What a step hands to burn-train's metrics: the loss.
pub struct StepOutput {
    pub loss: Tensor<1>,
}

impl Adaptor<LossInput> for StepOutput {
    fn adapt(&self) -> LossInput {
        LossInput::new(self.loss.clone())
    }
}

impl ItemLazy for StepOutput {
    fn sync(self) -> Result<Self, ExecutionError> {
        self.loss.device().flush()?;
        Ok(Self {
            loss: self.loss.without_autodiff(),
        })
    }
}

fn scalar(t: &Tensor<1>) -> f64 {
    let read: Result<f64, TensorReadError> = t.clone().try_into_scalar::<f64>();
    read.unwrap_or(f64::NAN)
}

/// The logits of α for a batch of any crop size: padded to multiples of 16 by edge
/// replication as at inference, cropped back.
pub fn theta_logits(net: &TemporalFusionNet, batch: &ThetaBatch) -> Tensor<4> {
    let [_, _, height, width] = batch.depth.dims();
    let (depth, padding) = pad_to_multiple(batch.depth.clone());
    let logits = net.forward_logits(
        depth,
        pad_edge(batch.rgb.clone(), padding),
        pad_edge(batch.prior_depth.clone(), padding),
        pad_edge(batch.prior_rgb.clone(), padding),
    );
    crop(logits, padding, height, width)
}

/// Φ's log-uncertainty `s` for a batch of any crop size.
pub fn phi_log_uncertainty(net: &SpatialFusionNet, depth: Tensor<4>, rgb: Tensor<4>) -> Tensor<4> {
    let [_, _, height, width] = depth.dims();
    let (x, padding) = pad_to_multiple(Tensor::cat(vec![depth, rgb], 1));
    crop(net.forward(x), padding, height, width)
}

/// Θ in training: the network, the loss weights and (skipped by the optimiser and the
/// checkpoints) the frozen VGG and the run log.
#[derive(Module, Debug)]
pub struct ThetaLearner {
    pub net: TemporalFusionNet,
    #[module(skip)]
    pub weights: TemporalLossWeights,
    #[module(skip)]
    pub vgg: Option<Arc<Vgg16Features>>,
    #[module(skip)]
    pub log: Option<Arc<RunLog>>,
}

impl TrainStep for ThetaLearner {
    type Input = ThetaBatch;
    type Output = StepOutput;

    fn step(&self, batch: ThetaBatch) -> TrainOutput<StepOutput> {
        let samples = batch.depth.dims()[0];
        let logits = theta_logits(&self.net, &batch);
        let terms = temporal_loss_terms(
            logits,
            batch.depth,
            batch.prior_depth,
            batch.gt,
            batch.mask,
            self.vgg.as_deref(),
        );
        let w = &self.weights;
        let loss = terms.weighted(w.l1, w.bce, w.gradient, w.vgg);
        if let Some(log) = &self.log {
            let mut values = vec![
                ("l1", scalar(&terms.l1)),
                ("bce", scalar(&terms.bce)),
                ("gradient", scalar(&terms.gradient)),
            ];
            if let Some(vgg) = &terms.vgg {
                values.push(("vgg", scalar(vgg)));
            }
            log.step(scalar(&loss), &values, samples);
        }
        let grads = loss.backward();
        TrainOutput::new(self, grads, StepOutput { loss })
    }
}

impl InferenceStep for ThetaLearner {
    type Input = ThetaBatch;
    type Output = StepOutput;

    /// The validation loss (without the VGG term: the VGG lives on the training device) and the
    /// L1 against g of d_f, d_t and d_p over the same pixels (g and d_t valid), d_p standing
    /// for d_t where the prior is empty (what α = 1 gives there).
    fn step(&self, batch: ThetaBatch) -> StepOutput {
        let samples = batch.depth.dims()[0] as f64;
        let logits = theta_logits(&self.net, &batch);
        let terms = temporal_loss_terms(
            logits.clone(),
            batch.depth.clone(),
            batch.prior_depth.clone(),
            batch.gt.clone(),
            batch.mask.clone(),
            None,
        );
        let w = &self.weights;
        let loss = terms.weighted(w.l1, w.bce, w.gradient, 0.0);
        if let Some(log) = &self.log {
            let has_depth = batch.depth.clone().greater_elem(0.0).float();
            let has_prior = batch.prior_depth.clone().greater_elem(0.0).float();
            let mask = batch.mask.clone() * has_depth;
            // α = 1 where there is no prior, as at inference.
            let alpha = burn::tensor::activation::sigmoid(logits) * has_prior.clone()
                + has_prior.clone().neg().add_scalar(1.0);
            let prior = batch.prior_depth.clone() * has_prior.clone()
                + batch.depth.clone() * has_prior.neg().add_scalar(1.0);
            let fused = blend(alpha, batch.depth.clone(), prior.clone());
            let values = [
                ("val_loss", scalar(&loss)),
                (
                    "val_l1_fused",
                    scalar(&masked_l1(fused, batch.gt.clone(), mask.clone())),
                ),
                (
                    "val_l1_depth",
                    scalar(&masked_l1(batch.depth, batch.gt.clone(), mask.clone())),
                ),
                ("val_l1_prior", scalar(&masked_l1(prior, batch.gt, mask))),
            ];
            log.validation(&values, samples);
        }
        StepOutput { loss }
    }
}

/// Φ in training (Θ, if used for the samples, is frozen inside the loader).
#[derive(Module, Debug)]
pub struct PhiLearner {
    pub net: SpatialFusionNet,
    #[module(skip)]
    pub lambda_s: f64,
    /// The batches' depths are inverse depth and the loss is taken in metres
    /// ([`crate::recipe::SpatialLossSpace::Depth`]).
    #[module(skip)]
    pub loss_from_inverse: bool,
    #[module(skip)]
    pub log: Option<Arc<RunLog>>,
}

impl PhiLearner {
    fn loss(&self, batch: PhiBatch) -> (Tensor<1>, Tensor<1>) {
        let s = phi_log_uncertainty(&self.net, batch.depth.clone(), batch.rgb);
        let l1 = masked_l1(batch.depth.clone(), batch.gt.clone(), batch.mask.clone());
        let (depth, gt, mask) = if self.loss_from_inverse {
            metres_from_inverse(batch.depth, batch.gt, batch.mask)
        } else {
            (batch.depth, batch.gt, batch.mask)
        };
        (aleatoric(s, depth, gt, mask, self.lambda_s), l1)
    }
}

/// Inverse depths (0 where there is none) back in metres, and the mask narrowed to the pixels
/// with both a depth and a ground truth (no constant stands in for a missing depth's error).
fn metres_from_inverse(
    depth: Tensor<4>,
    gt: Tensor<4>,
    mask: Tensor<4>,
) -> (Tensor<4>, Tensor<4>, Tensor<4>) {
    let mask =
        mask * depth.clone().greater_elem(0.0).float() * gt.clone().greater_elem(0.0).float();
    // Clamped before the reciprocal so the left-out pixels hold finite values, not inf·0.
    let metres = |inverse: Tensor<4>| inverse.clamp_min(1e-6).recip() * mask.clone();
    (metres(depth), metres(gt), mask)
}

impl TrainStep for PhiLearner {
    type Input = PhiBatch;
    type Output = StepOutput;

    fn step(&self, batch: PhiBatch) -> TrainOutput<StepOutput> {
        let samples = batch.depth.dims()[0];
        let (loss, _) = self.loss(batch);
        if let Some(log) = &self.log {
            log.step(scalar(&loss), &[("aleatoric", scalar(&loss))], samples);
        }
        let grads = loss.backward();
        TrainOutput::new(self, grads, StepOutput { loss })
    }
}

impl InferenceStep for PhiLearner {
    type Input = PhiBatch;
    type Output = StepOutput;

    fn step(&self, batch: PhiBatch) -> StepOutput {
        let samples = batch.depth.dims()[0] as f64;
        let (loss, l1) = self.loss(batch);
        if let Some(log) = &self.log {
            log.validation(
                &[("val_loss", scalar(&loss)), ("val_l1_input", scalar(&l1))],
                samples,
            );
        }
        StepOutput { loss }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;
    use tcod_nets::Device;

    fn map(values: [f32; 4]) -> Tensor<4> {
        Tensor::from_data(
            TensorData::new(values.to_vec(), [1, 1, 2, 2]),
            &Device::flex(),
        )
    }

    fn values(tensor: Tensor<4>) -> Vec<f32> {
        tensor.into_data().try_to_vec::<f32>().unwrap()
    }

    #[test]
    fn phi_loss_in_metres_converts_back_and_leaves_out_missing_depths() {
        // Inverse depths: a valid pixel, one without a depth, one without ground truth, and
        // one where both are 0.25 m⁻¹ (4 m).
        let depth = map([0.5, 0.0, 0.25, 0.25]);
        let gt = map([0.4, 0.5, 0.0, 0.25]);
        let mask = map([1.0, 1.0, 0.0, 1.0]);
        let (metres, gt_metres, narrowed) = metres_from_inverse(depth, gt, mask);
        assert_eq!(values(narrowed.clone()), vec![1.0, 0.0, 0.0, 1.0]);
        let metres = values(metres);
        let gt_metres = values(gt_metres);
        assert!((metres[0] - 2.0).abs() < 1e-6 && (gt_metres[0] - 2.5).abs() < 1e-6);
        assert!((metres[3] - 4.0).abs() < 1e-6 && (gt_metres[3] - 4.0).abs() < 1e-6);
        assert!(metres.iter().chain(&gt_metres).all(|v| v.is_finite()));
        // At s = 0 the aleatoric loss is the mean metric error over the two valid pixels:
        // (|2 − 2.5| + 0) / 2, where the inverse depths would give (0.1 + 0) / 2.
        let s = Tensor::<4>::zeros([1, 1, 2, 2], &Device::flex());
        let loss: f32 = aleatoric(
            s,
            map(metres.try_into().unwrap()),
            map(gt_metres.try_into().unwrap()),
            narrowed,
            0.03,
        )
        .into_scalar();
        assert!((loss - 0.25).abs() < 1e-6, "{loss}");
    }
}
