//! Θ, the temporal fusion network (docs/method.md §2): α = Θ(d_t, c_t, d_p, c_p), the weight of the
//! current depth `d_t` in `d_f = α·d_t + (1−α)·d_p` (the paper's convention).

use crate::layers::GroupNorm;
use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::tensor::activation::sigmoid;
use burn::tensor::{Device, Tensor};

use crate::error::NetError;
use crate::input::{self, PaddedFrame};
use crate::layers::{
    concat_channels, downsample2, max_pool, norm, norm_relu, rconv, reflect_conv, upsample2,
    ConvNormPair, NormKind, ResBlock,
};
use crate::unet::{UNet, UNetShape};

/// Parameters of Θ (the release's count; buffers such as running statistics excluded).
pub const TEMPORAL_PARAMETERS: usize = 4_454_049;

/// Channels of the three residual blocks of each feature tower and their last kernel sizes.
pub(crate) const FEATURE_BLOCKS: [(usize, usize, usize); 3] = [(0, 8, 5), (8, 16, 3), (16, 24, 3)];

/// The U-Net block Θ runs on `pool(f)`: `U(24, 48, 48, 3)`.
pub const TEMPORAL_UNET: UNetShape = UNetShape {
    channels_in: 24,
    base_channels: 48,
    channels_out: 48,
    depth: 3,
    final_relu: true,
};

/// Θ. Inputs are inverse depths and RGB in [0, 1], N×C×H×W with H, W multiples of 16.
#[derive(Module, Debug)]
pub struct TemporalFusionNet {
    /// Residual tower on `down(cat(d_p, d_t))`.
    pub dfeats: Vec<ResBlock>,
    /// Residual tower on `down(cat(c_p, c_t))`.
    pub cfeats: Vec<ResBlock>,
    /// `rconv(52→24), N, ReLU, rconv(24→24), N, ReLU`.
    pub pre: ConvNormPair,
    /// `U(24, 48, 48, 3)` on `pool(f)`.
    pub unet: UNet,
    /// `rconv(72→24)` of the output head.
    pub post_conv1: Conv2d,
    /// `N(24)` of the output head, before its ReLU.
    pub post_norm: GroupNorm,
    /// `rconv(24→1)`: the logit of α.
    pub post_conv2: Conv2d,
    #[module(skip)]
    norm: NormKind,
}

impl TemporalFusionNet {
    /// A freshly initialised Θ (PyTorch's default initialisation) on `device`.
    pub fn new(norm_kind: NormKind, device: &Device) -> Self {
        let tower = |first_in: usize| {
            FEATURE_BLOCKS
                .iter()
                .map(|&(cin, cout, kernel)| {
                    ResBlock::new(if cin == 0 { first_in } else { cin }, cout, kernel, device)
                })
                .collect::<Vec<_>>()
        };
        Self {
            dfeats: tower(2),
            cfeats: tower(6),
            pre: ConvNormPair::new([52, 24, 24], norm_kind, true, device),
            unet: UNet::new(TEMPORAL_UNET, norm_kind, device),
            post_conv1: rconv(72, 24, device),
            post_norm: norm(norm_kind, 24, device),
            post_conv2: rconv(24, 1, device),
            norm: norm_kind,
        }
    }

    /// The norm Θ uses unless told otherwise: layer norm, as in the paper and the release.
    pub fn default_trained_norm() -> NormKind {
        NormKind::Layer
    }

    /// The normalisation this Θ was built with.
    pub fn norm(&self) -> NormKind {
        self.norm
    }

    /// The device the weights live on (and inputs are sent to).
    pub fn device(&self) -> Device {
        self.post_conv2.weight.lazy_device()
    }

    /// Trainable parameters (batch-norm running statistics are buffers and not counted).
    pub fn parameter_count(&self) -> usize {
        let buffers: usize = self
            .dfeats
            .iter()
            .chain(&self.cfeats)
            .map(ResBlock::buffer_elements)
            .sum();
        self.num_params() - buffers
    }

    /// The logit of α (paper convention) for inverse depths `[N,1,H,W]` and colours `[N,3,H,W]`.
    pub fn forward_logits(
        &self,
        depth: Tensor<4>,
        rgb: Tensor<4>,
        prior_depth: Tensor<4>,
        prior_rgb: Tensor<4>,
    ) -> Tensor<4> {
        let [_, _, height, width] = depth.dims();
        let run_tower = |tower: &[ResBlock], x: Tensor<4>| {
            let x = tower
                .iter()
                .fold(downsample2(x), |x, block| block.forward(x));
            let x = upsample2(x, true);
            debug_assert_eq!(x.dims()[2..], [height, width]);
            x
        };
        let depth_features = run_tower(
            &self.dfeats,
            concat_channels(vec![prior_depth, depth.clone()]),
        );
        let colour_features =
            run_tower(&self.cfeats, concat_channels(vec![prior_rgb, rgb.clone()]));
        let x = concat_channels(vec![depth_features, colour_features, depth, rgb]);
        let features = self.pre.forward(x);
        let inner = self.unet.forward(max_pool(features.clone()));
        let y = concat_channels(vec![features, upsample2(inner, false)]);
        let y = norm_relu(&self.post_norm, reflect_conv(&self.post_conv1, y), true);
        reflect_conv(&self.post_conv2, y)
    }

    /// α ∈ [0, 1], `[N,1,H,W]`: the weight of `d_t` (paper Eq. 1).
    pub fn forward(
        &self,
        depth: Tensor<4>,
        rgb: Tensor<4>,
        prior_depth: Tensor<4>,
        prior_rgb: Tensor<4>,
    ) -> Tensor<4> {
        sigmoid(self.forward_logits(depth, rgb, prior_depth, prior_rgb))
    }

    /// [`forward`](Self::forward) for inputs of any size: checks the shapes, pads to multiples
    /// of 16 by edge replication, runs Θ and crops back.
    pub fn forward_padded(
        &self,
        depth: Tensor<4>,
        rgb: Tensor<4>,
        prior_depth: Tensor<4>,
        prior_rgb: Tensor<4>,
    ) -> Result<Tensor<4>, NetError> {
        let batch = depth.dims()[0];
        let size = input::check_input(&depth, "depth", batch, 1)?;
        for (tensor, name, channels) in [
            (&rgb, "rgb", 3),
            (&prior_depth, "prior depth", 1),
            (&prior_rgb, "prior rgb", 3),
        ] {
            if input::check_input(tensor, name, batch, channels)? != size {
                return Err(NetError::InvalidInput(format!(
                    "`{name}` is {:?}, the depth is {size:?}",
                    &tensor.dims()[2..]
                )));
            }
        }
        let (depth, padding) = input::pad_to_multiple(depth);
        let alpha = self.forward(
            depth,
            input::pad_edge(rgb, padding),
            input::pad_edge(prior_depth, padding),
            input::pad_edge(prior_rgb, padding),
        );
        Ok(input::crop(alpha, padding, size[0], size[1]))
    }

    /// α for one frame of any size: depths in metres (H×W), colours H×W×3 in [0, 1]. Converts
    /// to inverse depth, pads to multiples of 16, runs Θ and crops back; returns H×W values.
    /// Where the prior depth is 0 the caller should force α = 1 (no prior to keep).
    #[allow(clippy::too_many_arguments)]
    pub fn predict_alpha(
        &self,
        width: usize,
        height: usize,
        depth_m: &[f32],
        rgb_hwc: &[f32],
        prior_depth_m: &[f32],
        prior_rgb_hwc: &[f32],
    ) -> Result<Vec<f32>, NetError> {
        let device = self.device();
        let frame = PaddedFrame::new(width, height)?;
        let depth = frame.inverse_depth_tensor(depth_m, "depth", &device)?;
        let rgb = frame.rgb_tensor(rgb_hwc, "rgb", &device)?;
        let prior_depth = frame.inverse_depth_tensor(prior_depth_m, "prior depth", &device)?;
        let prior_rgb = frame.rgb_tensor(prior_rgb_hwc, "prior rgb", &device)?;
        let alpha = self.forward(depth, rgb, prior_depth, prior_rgb);
        frame.read_back(alpha)
    }
}
