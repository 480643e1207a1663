//! The frozen VGG-16 feature stack of the perceptual loss (docs/method.md §3).
//!
//! The paper names no layers; tcod uses torchvision's `vgg16().features` up to relu3_3 and
//! compares the relu1_2, relu2_2 and relu3_3 activations (`shared/reference/vgg/README.md`):
//!
//! 1. per sample, `scale` = the maximum of the target over its valid pixels (`target > 0`);
//! 2. both maps: `x = clamp(d / scale, 0, 1)` where the target is valid, 0 elsewhere;
//! 3. replicated to 3 channels and normalised with the ImageNet mean and std;
//! 4. loss = the mean over the three taps of the mean absolute difference of the activations.
//!
//! No ImageNet weights ship with tcod: users supply a torchvision checkpoint (`.pth`, or
//! safetensors with the same keys).

use std::path::Path;

use burn::module::{Module, Param};
use burn::nn::conv::Conv2d;
use burn::tensor::activation::relu;
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Device, Tensor};

use crate::error::NetError;
use crate::layers::same_conv;
use crate::weights::{read_checkpoint, HostTensor};

/// The name errors give the model.
const MODEL: &str = "VGG-16 feature stack";

/// The convolutions up to relu3_3: (index in torchvision's `features`, channels in, out).
/// Every one is 3×3, zero padding 1, with bias, followed by a ReLU.
pub const VGG16_CONVS: [(usize, usize, usize); 7] = [
    (0, 3, 64),
    (2, 64, 64),
    (5, 64, 128),
    (7, 128, 128),
    (10, 128, 256),
    (12, 256, 256),
    (14, 256, 256),
];

/// Names of the three taps, in the order [`Vgg16Features::forward_taps`] returns them.
pub const VGG16_TAPS: [&str; 3] = ["relu1_2", "relu2_2", "relu3_3"];

/// How many convolutions end at each tap (a 2×2 max-pool precedes blocks 2 and 3).
const BLOCK_SIZES: [usize; 3] = [2, 2, 3];

/// ImageNet normalisation torchvision's weights expect.
const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The checkpoint keys of the stack: `features.{i}.weight` / `.bias` with their shapes.
pub fn vgg16_keys() -> Vec<(String, Vec<usize>)> {
    VGG16_CONVS
        .iter()
        .flat_map(|&(index, cin, cout)| {
            [
                (format!("features.{index}.weight"), vec![cout, cin, 3, 3]),
                (format!("features.{index}.bias"), vec![cout]),
            ]
        })
        .collect()
}

/// torchvision's VGG-16 `features` up to relu3_3, for the perceptual loss.
///
/// It is a fixed metric, never trained: [`Vgg16Features::load`] returns it with every
/// parameter excluded from autodiff (`no_grad`), so backward computes no gradient for it while
/// gradients still flow through it to its input. Keep it outside the trained module and never
/// register it with an optimiser (which would otherwise update or weight-decay it).
#[derive(Module, Debug)]
pub struct Vgg16Features {
    /// The seven convolutions, in the order of [`VGG16_CONVS`].
    pub convs: Vec<Conv2d>,
}

impl Vgg16Features {
    /// A stack with PyTorch's default random initialisation, frozen like a loaded one. For tests
    /// and smoke runs only: random weights make no meaningful perceptual metric.
    pub fn random(device: &Device) -> Self {
        let convs = VGG16_CONVS
            .iter()
            .map(|&(_, cin, cout)| same_conv(cin, cout, 3, device))
            .collect();
        Self { convs }.no_grad()
    }

    /// Loads the stack from a PyTorch checkpoint (`.pth`/`.pt`, read without executing pickle)
    /// or a safetensors file with torchvision's keys (a `module.` prefix is accepted). Deeper
    /// layers, `classifier.*` and anything else are ignored; a missing key or a wrong shape is an
    /// error naming the key and the file. The result is frozen (see the type's docs).
    pub fn load(path: &Path, device: &Device) -> Result<Self, NetError> {
        let mut checkpoint = read_checkpoint(path)?;
        let mut take = |key: String, expected: Vec<usize>| -> Result<HostTensor, NetError> {
            let Some(tensor) = checkpoint.tensors.remove(&key) else {
                return Err(match checkpoint.other_tensors.contains_key(&key) {
                    true => NetError::DType {
                        path: path.to_path_buf(),
                        key,
                        dtype: "a non-float type".into(),
                    },
                    false => NetError::ModelMissingKey {
                        path: path.to_path_buf(),
                        model: MODEL,
                        key,
                    },
                });
            };
            if tensor.shape != expected {
                return Err(NetError::ModelShapeMismatch {
                    path: path.to_path_buf(),
                    model: MODEL,
                    key,
                    expected,
                    found: tensor.shape,
                });
            }
            Ok(tensor)
        };
        let mut convs = Vec::with_capacity(VGG16_CONVS.len());
        for &(index, cin, cout) in &VGG16_CONVS {
            let weight = take(format!("features.{index}.weight"), vec![cout, cin, 3, 3])?;
            let bias = take(format!("features.{index}.bias"), vec![cout])?;
            let mut conv = same_conv(cin, cout, 3, device);
            conv.weight = Param::from_tensor(weight.to_tensor::<4>(device)?);
            conv.bias = Some(Param::from_tensor(bias.to_tensor::<1>(device)?));
            convs.push(conv);
        }
        Ok(Self { convs }.no_grad())
    }

    /// The relu1_2, relu2_2 and relu3_3 activations of an already prepared (3-channel,
    /// normalised) batch `[B,3,H,W]`: full, half and quarter resolution (pools floor odd sizes).
    pub fn forward_taps(&self, x: Tensor<4>) -> [Tensor<4>; 3] {
        let mut convs = self.convs.iter();
        let mut x = x;
        let mut taps = Vec::with_capacity(BLOCK_SIZES.len());
        for (block, &size) in BLOCK_SIZES.iter().enumerate() {
            if block > 0 {
                x = max_pool2d(x, MaxPoolOptions::new([2, 2]));
            }
            for conv in convs.by_ref().take(size) {
                x = relu(conv.forward(x));
            }
            taps.push(x.clone());
        }
        taps.try_into().expect("three blocks")
    }

    /// Steps 1–3 of the module docs for a depth map and its target, both `[B,1,H,W]`: the two
    /// 3-channel, ImageNet-normalised inputs of the stack. The scale and the validity come from
    /// the target without gradient; a sample with no valid target pixel gets scale 1 and maps
    /// that are 0 before normalisation (no NaN).
    pub fn prepare(depth: Tensor<4>, target: Tensor<4>) -> (Tensor<4>, Tensor<4>) {
        let dims = target.dims();
        assert_eq!(
            depth.dims(),
            dims,
            "prepare: depth and target differ in shape"
        );
        let [batch, channels, height, width] = dims;
        assert_eq!(channels, 1, "prepare: depth maps have one channel");
        let device = target.device();

        let invalid = target.clone().detach().greater_elem(0.0).bool_not();
        let scale = target
            .clone()
            .detach()
            .mask_fill(invalid.clone(), 0.0)
            .reshape([batch, height * width])
            .max_dim(1)
            .reshape([batch, 1, 1, 1]);
        let scale = scale.clone().mask_fill(scale.equal_elem(0.0), 1.0);

        let mean = Tensor::<1>::from_floats(IMAGENET_MEAN, &device).reshape([1, 3, 1, 1]);
        let std = Tensor::<1>::from_floats(IMAGENET_STD, &device).reshape([1, 3, 1, 1]);
        let to_input = |map: Tensor<4>| {
            let x = (map / scale.clone())
                .clamp(0.0, 1.0)
                .mask_fill(invalid.clone(), 0.0)
                .repeat_dim(1, 3);
            (x - mean.clone()) / std.clone()
        };
        (to_input(depth), to_input(target))
    }

    /// The perceptual loss of `pred` against `target` (both `[B,1,H,W]`, in the space the
    /// losses are taken in): the mean over the three taps of the mean absolute difference of
    /// the activations of the prepared maps. Pixels where `target ≤ 0` are invalid.
    pub fn perceptual_loss(&self, pred: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
        let (pred, target) = Self::prepare(pred, target);
        let pred_taps = self.forward_taps(pred);
        let target_taps = self.forward_taps(target);
        let total = pred_taps
            .into_iter()
            .zip(target_taps)
            .map(|(p, t)| (p - t).abs().mean())
            .reduce(|a, b| a + b)
            .expect("three taps");
        total.div_scalar(VGG16_TAPS.len() as f32)
    }
}
