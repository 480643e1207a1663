//! The batch norms of Θ's residual blocks, with their training statistics reduced one axis at a
//! time.
//!
//! burn 0.22.1's `BatchNorm` computes the per-channel mean and variance of a batch with one
//! `mean_dim` over N·H·W values (`batch_norm_train` and its backward). burn-wgpu reduces such an
//! axis wrongly beyond 2¹⁸ values (issue 17; pinned by `crates/nets/tests/wgpu_reductions.rs`),
//! which a batch of 4 reaches at 256×256. Reducing W, then H, then N gives the same statistics
//! on every backend; once burn's reduction is fixed this module can go back to burn's (the
//! fields and their names are the same, so checkpoints and records do not change).

use burn::module::{Flag, Module, Param, RunningState};
use burn::tensor::{Device, Tensor};

use super::norm::NORM_EPSILON;

/// Momentum of the running statistics (PyTorch's default).
pub const BATCH_NORM_MOMENTUM: f64 = 0.1;

/// A per-channel batch norm of `[N, C, H, W]` activations: batch statistics (and running
/// statistics updated from them) while training on an autodiff device, the running statistics
/// otherwise.
#[derive(Module, Debug)]
pub struct BatchNorm {
    /// Per-channel scale, `[C]`.
    pub gamma: Param<Tensor<1>>,
    /// Per-channel shift, `[C]`.
    pub beta: Param<Tensor<1>>,
    /// Whether batch statistics are used on an autodiff device; when off, the running ones
    /// always are.
    pub training: Param<Flag>,
    /// Running per-channel mean, `[C]`, used at inference.
    pub running_mean: RunningState<Tensor<1>>,
    /// Running per-channel unbiased variance, `[C]`, used at inference.
    pub running_var: RunningState<Tensor<1>>,
    /// Weight of a batch's statistics in the running ones ([`BATCH_NORM_MOMENTUM`]).
    pub momentum: f64,
    /// ε added to the variance ([`NORM_EPSILON`]).
    pub epsilon: f64,
}

impl BatchNorm {
    /// `channels` channels: `gamma = 1`, `beta = 0`, running mean 0 and variance 1.
    pub fn new(channels: usize, device: &Device) -> Self {
        Self {
            gamma: Param::from_tensor(Tensor::ones([channels], device)),
            beta: Param::from_tensor(Tensor::zeros([channels], device)),
            training: Param::from_bool(true),
            running_mean: RunningState::new(Tensor::zeros([channels], device)),
            running_var: RunningState::new(Tensor::ones([channels], device)),
            momentum: BATCH_NORM_MOMENTUM,
            epsilon: NORM_EPSILON,
        }
    }

    /// Normalises `[N, C, H, W]`: with batch statistics while training on an autodiff device,
    /// with the running statistics otherwise.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        if x.device().is_autodiff() && self.training.is_enabled() {
            self.forward_train(x)
        } else {
            self.forward_inference(x)
        }
    }

    /// `x · scale + shift` with `scale = gamma / sqrt(running_var + ε)` and `shift = beta −
    /// running_mean · scale`, both per channel.
    fn forward_inference(&self, x: Tensor<4>) -> Tensor<4> {
        let device = x.device();
        let channels = x.dims()[1];
        let per_channel = |t: Tensor<1>| t.to_device(&device).reshape([1, channels, 1, 1]);
        let scale = per_channel(self.gamma.val())
            * per_channel(self.running_var.value())
                .add_scalar(self.epsilon)
                .sqrt()
                .recip();
        let shift =
            per_channel(self.beta.val()) - per_channel(self.running_mean.value()) * scale.clone();
        x * scale + shift
    }

    /// Batch statistics (biased variance, as PyTorch normalises with); the running variance
    /// is updated with the unbiased one, as PyTorch does.
    fn forward_train(&self, x: Tensor<4>) -> Tensor<4> {
        let [batch, channels, height, width] = x.dims();
        let device = x.device();
        // Per-channel operands are expanded explicitly, as in `norm.rs`, so their gradients
        // are reduced one axis at a time.
        let dims = x.dims();
        let mean = channel_mean(x.clone());
        let centred = x - mean.clone().expand(dims);
        let variance = channel_mean(centred.clone().square());
        let scale = self.gamma.val().reshape([1, channels, 1, 1])
            * variance.clone().add_scalar(self.epsilon).sqrt().recip();
        let output = centred * scale.expand(dims)
            + self.beta.val().reshape([1, channels, 1, 1]).expand(dims);

        let count = (batch * height * width) as f64;
        let unbiased = if count > 1.0 {
            count / (count - 1.0)
        } else {
            1.0
        };
        let momentum = self.momentum;
        let blend = |running: Tensor<1>, batch_value: Tensor<4>, factor: f64| {
            running.to_device(&device).mul_scalar(1.0 - momentum)
                + batch_value
                    .detach()
                    .reshape([channels])
                    .mul_scalar(momentum * factor)
        };
        self.running_mean
            .update(blend(self.running_mean.value_sync(), mean, 1.0).detach());
        self.running_var
            .update(blend(self.running_var.value_sync(), variance, unbiased).detach());
        output
    }
}

/// The mean of each channel over N, H and W, `[1, C, 1, 1]`, one axis at a time.
fn channel_mean(x: Tensor<4>) -> Tensor<4> {
    x.mean_dim(3).mean_dim(2).mean_dim(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::BatchNormConfig;
    use burn::tensor::Distribution;

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
    }

    fn max_difference(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f32::max)
    }

    #[test]
    fn training_and_inference_match_burns_batch_norm() {
        let device = Device::flex().autodiff();
        let ours = BatchNorm::new(3, &device);
        let theirs = BatchNormConfig::new(3)
            .with_epsilon(NORM_EPSILON)
            .init(&device);
        let x = Tensor::<4>::random([2, 3, 5, 7], Distribution::Normal(1.5, 2.0), &device);
        // Training: the same output, the same running mean; the running variance differs by
        // PyTorch's unbiased factor n/(n−1), n = 2·5·7.
        let (a, b) = (
            values(ours.forward(x.clone())),
            values(theirs.forward(x.clone())),
        );
        assert!(max_difference(&a, &b) < 1e-5, "{}", max_difference(&a, &b));
        let (mean_a, mean_b) = (
            values(ours.running_mean.value_sync()),
            values(theirs.running_mean.value_sync()),
        );
        assert!(max_difference(&mean_a, &mean_b) < 1e-6);
        let n = 70.0f32;
        let var_b: Vec<f32> = values(theirs.running_var.value_sync())
            .iter()
            .map(|v| 0.9 + (v - 0.9) * n / (n - 1.0))
            .collect();
        let var_a = values(ours.running_var.value_sync());
        assert!(
            var_a.iter().all(|v| (v - 1.0).abs() > 0.01),
            "the running variance moved"
        );
        assert!(
            max_difference(&var_a, &var_b) < 1e-5,
            "{var_a:?} vs {var_b:?}"
        );
        // Inference (no autodiff): running statistics, the same as burn's given the same ones.
        let inference = Device::flex();
        let ours = ours.valid();
        let theirs = theirs.valid();
        theirs.running_var.update(ours.running_var.value_sync());
        theirs.running_var.value_sync();
        let x = x.to_device(&inference);
        let (a, b) = (values(ours.forward(x.clone())), values(theirs.forward(x)));
        assert!(max_difference(&a, &b) < 1e-5, "{}", max_difference(&a, &b));
    }
}
