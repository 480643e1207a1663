//! The temporal (Θ) and spatial (Φ) fusion networks of *Temporally Consistent Online Depth
//! Estimation Using Point-Based Fusion* (CVPR 2023), exactly as the authors released them
//! (docs/method.md §2), in burn 0.22; their weight I/O (release `.pt`, safetensors, burn records), model
//! bundles and complexity figures; the training losses and the frozen VGG-16 perceptual
//! feature stack (docs/method.md §3).

#![warn(missing_docs)]

pub mod bundle;
pub mod complexity;
pub mod device;
pub mod error;
pub mod input;
pub mod kind;
pub mod layers;
pub mod losses;
pub mod ops;
pub mod profile;
pub mod spatial;
pub mod temporal;
pub mod unet;
pub mod vgg;
pub mod weights;

pub use bundle::{BundleManifest, ModelBundle, NetEntry, WeightSource};
pub use device::{compiled_devices, default_device, device_by_name};
pub use error::NetError;
pub use kind::NetKind;
pub use layers::NormKind;
pub use losses::TemporalLossTerms;
pub use spatial::SpatialFusionNet;
pub use temporal::TemporalFusionNet;
pub use vgg::Vgg16Features;
pub use weights::{AlphaConvention, FusionNetWeights, Precision, SafetensorsOptions};

/// The backend-erased device type (re-exported so callers need not name burn).
pub use burn::tensor::{Device, Tensor};
