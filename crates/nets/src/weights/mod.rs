//! Weight I/O for both networks.
//!
//! Three formats are read: the release's PyTorch checkpoints (`.pt`, zip/pickle, parsed by
//! burn-store's reader without executing anything; keys with or without DataParallel's
//! `module.` prefix), safetensors files with the same key names, and burn records (burnpack
//! files keyed by module path). Two are written: safetensors with the release key names, so
//! PyTorch users can load them, in f32 or f16; and burn records.
//!
//! Every key is mapped explicitly between its release name and its module path
//! ([`key_table`]); loading checks that every tensor is there, that nothing else is, and
//! every shape, before any weight is touched.
//!
//! Conventions: the release's Θ outputs the weight of the prior, tcod's the weight of `d_t`
//! (the paper's). Loading release-convention weights negates Θ's last convolution, since
//! `sigmoid(−z) = 1 − sigmoid(z)`. A `.pt` is always release convention; a safetensors file
//! says its convention and norm in its metadata (`tcod.alpha_convention`, `tcod.norm`), and
//! one without that metadata is taken to come from PyTorch (release convention, layer norm).

use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::error::NetError;
use crate::input::tensor_to_vec;

mod keys;
mod load;
mod network;
mod read;
mod tensor_file;
mod traversal;
mod write;
mod zip_repair;

pub use keys::key_table;
pub use load::{identify_net, load_checkpoint, load_net, CheckpointInfo};
pub use network::FusionNetWeights;
pub use read::{detect_format, read_checkpoint, Checkpoint, MAX_WEIGHT_FILE_BYTES};
pub use tensor_file::{read_tensor_file, write_tensor_file};
pub use traversal::module_shapes;
pub use write::{save_burn_record, save_safetensors, SafetensorsOptions};

/// Metadata key naming the network a tcod-written file holds.
pub const META_NET: &str = "tcod.net";
/// Metadata key naming the U-Net normalisation (`layer` / `instance`).
pub const META_NORM: &str = "tcod.norm";
/// Metadata key naming Θ's α convention (`paper` / `release`).
pub const META_CONVENTION: &str = "tcod.alpha_convention";
/// The prefix `torch.nn.DataParallel` puts on every key.
const DATA_PARALLEL_PREFIX: &str = "module.";

/// A float tensor on the host.
#[derive(Debug, Clone, PartialEq)]
pub struct HostTensor {
    /// Dimensions, outermost first.
    pub shape: Vec<usize>,
    /// Values in row-major order.
    pub data: Vec<f32>,
}

impl HostTensor {
    /// The tensor on `device`, checking that it has `D` dimensions.
    pub fn to_tensor<const D: usize>(&self, device: &Device) -> Result<Tensor<D>, NetError> {
        let shape: [usize; D] = self.shape.clone().try_into().map_err(|_| {
            NetError::InvalidInput(format!("shape {:?} is not {D}-dimensional", self.shape))
        })?;
        Ok(Tensor::from_data(
            TensorData::new(self.data.clone(), shape),
            device,
        ))
    }

    /// A tensor read back to the host.
    pub fn from_tensor<const D: usize>(tensor: Tensor<D>) -> Result<Self, NetError> {
        let shape = tensor.dims().to_vec();
        Ok(Self {
            shape,
            data: tensor_to_vec(tensor)?,
        })
    }
}

/// The file formats weights come in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeightFormat {
    /// PyTorch `torch.save` checkpoint (zip or legacy pickle).
    Pytorch,
    /// safetensors with the release key names.
    Safetensors,
    /// burnpack record keyed by module path.
    BurnRecord,
}

/// Which quantity Θ's output means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AlphaConvention {
    /// α weights the current depth `d_t` (paper Eq. 1; tcod's networks).
    Paper,
    /// α weights the prior (the released code and checkpoints).
    Release,
}

impl AlphaConvention {
    /// The name used in manifests and safetensors metadata.
    pub fn name(self) -> &'static str {
        match self {
            AlphaConvention::Paper => "paper",
            AlphaConvention::Release => "release",
        }
    }
}

/// Element type of a written safetensors file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 32-bit floats, as the networks compute.
    #[default]
    F32,
    /// 16-bit IEEE half floats: half the size, values up to ±65504.
    F16,
}

/// One tensor of a network: its release key, its module path, and whether it is a parameter
/// or a buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyMapping {
    /// The key in the release's state dict (without DataParallel's `module.` prefix).
    pub release: String,
    /// The burn module path; empty for an ignored entry.
    pub module: String,
    /// Whether it is a parameter, a buffer or ignored.
    pub role: KeyRole,
}

/// What a checkpoint entry is to the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyRole {
    /// A trainable tensor.
    Parameter,
    /// Batch-norm running statistics: loaded, not trained.
    Buffer,
    /// Present in release checkpoints, meaningless for inference (`num_batches_tracked`):
    /// accepted when present, never required, not loaded.
    Ignored,
}
