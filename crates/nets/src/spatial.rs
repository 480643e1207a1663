//! Φ, the spatial fusion network (docs/method.md §2): `s = Φ(d, c) ≥ 0`, the log-uncertainty of a depth
//! map; its confidence is `exp(−s)`.

use burn::module::Module;
use burn::nn::conv::Conv2d;
use burn::tensor::{Device, Tensor};

use crate::error::NetError;
use crate::input::{self, PaddedFrame};
use crate::layers::{
    concat_channels, max_pool, rconv, reflect_conv, relu_layer, upsample2, NormKind,
};
use crate::unet::{UNet, UNetShape};

/// Parameters of Φ (the release's count).
pub const SPATIAL_PARAMETERS: usize = 4_439_857;

/// The U-Net block Φ runs on `pool(f)`: `U(24, 48, 48, 3, act = identity)`.
pub const SPATIAL_UNET: UNetShape = UNetShape {
    channels_in: 24,
    base_channels: 48,
    channels_out: 48,
    depth: 3,
    final_relu: false,
};

/// Φ. Input `cat(inverse depth, rgb)`, N×4×H×W with H, W multiples of 16.
#[derive(Module, Debug)]
pub struct SpatialFusionNet {
    /// `rconv(4→24)`, ReLU.
    pub pre_conv1: Conv2d,
    /// `rconv(24→24)`, ReLU.
    pub pre_conv2: Conv2d,
    /// `U(24, 48, 48, 3, identity)` on `pool(f)`.
    pub unet: UNet,
    /// The head: `rconv(72→48), ReLU, rconv(48→24), ReLU, rconv(24→1), ReLU`.
    pub head_conv1: Conv2d,
    /// The head's `rconv(48→24)`, ReLU.
    pub head_conv2: Conv2d,
    /// The head's `rconv(24→1)`, ReLU: `s`.
    pub head_conv3: Conv2d,
    #[module(skip)]
    norm: NormKind,
}

impl SpatialFusionNet {
    /// A freshly initialised Φ on `device`. tcod trains Φ with instance norm; imported release
    /// weights are layer norm.
    pub fn new(norm_kind: NormKind, device: &Device) -> Self {
        Self {
            pre_conv1: rconv(4, 24, device),
            pre_conv2: rconv(24, 24, device),
            unet: UNet::new(SPATIAL_UNET, norm_kind, device),
            head_conv1: rconv(72, 48, device),
            head_conv2: rconv(48, 24, device),
            head_conv3: rconv(24, 1, device),
            norm: norm_kind,
        }
    }

    /// The norm tcod trains Φ with (the paper's instance norm).
    pub fn default_trained_norm() -> NormKind {
        NormKind::Instance
    }

    /// The normalisation of this Φ's U-Net.
    pub fn norm(&self) -> NormKind {
        self.norm
    }

    /// The device the weights live on.
    pub fn device(&self) -> Device {
        self.head_conv3.weight.lazy_device()
    }

    /// Trainable parameters (Φ has no buffers).
    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }

    /// `s ≥ 0`, `[N,1,H,W]`, for `x = cat(inverse depth, rgb)` `[N,4,H,W]`.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        let [_, _, height, width] = x.dims();
        let features = relu_layer(reflect_conv(&self.pre_conv1, x));
        let features = relu_layer(reflect_conv(&self.pre_conv2, features));
        let inner = self.unet.forward(max_pool(features.clone()));
        let y = concat_channels(vec![features, upsample2(inner, false)]);
        let y = relu_layer(reflect_conv(&self.head_conv1, y));
        let y = relu_layer(reflect_conv(&self.head_conv2, y));
        let y = relu_layer(reflect_conv(&self.head_conv3, y));
        // The release crops to the input size; with sizes multiples of 16 this keeps everything.
        let [batch, channels, _, _] = y.dims();
        y.slice([0..batch, 0..channels, 0..height, 0..width])
    }

    /// [`forward`](Self::forward) for an input of any size: checks the shape, pads to
    /// multiples of 16 by edge replication, runs Φ and crops back.
    pub fn forward_padded(&self, x: Tensor<4>) -> Result<Tensor<4>, NetError> {
        let batch = x.dims()[0];
        let [height, width] = input::check_input(&x, "input", batch, 4)?;
        let (x, padding) = input::pad_to_multiple(x);
        Ok(input::crop(self.forward(x), padding, height, width))
    }

    /// `s` for one frame of any size: depth in metres (H×W), colour H×W×3 in [0, 1]. Converts to
    /// inverse depth, pads to multiples of 16, runs Φ and crops back; returns H×W values ≥ 0.
    pub fn predict_log_uncertainty(
        &self,
        width: usize,
        height: usize,
        depth_m: &[f32],
        rgb_hwc: &[f32],
    ) -> Result<Vec<f32>, NetError> {
        let device = self.device();
        let frame = PaddedFrame::new(width, height)?;
        let depth = frame.inverse_depth_tensor(depth_m, "depth", &device)?;
        let rgb = frame.rgb_tensor(rgb_hwc, "rgb", &device)?;
        let s = self.forward(Tensor::cat(vec![depth, rgb], 1));
        frame.read_back(s)
    }
}
