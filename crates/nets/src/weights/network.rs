//! The two networks as weight holders: what weight I/O needs to know about each, and the
//! load/save methods both get from it.

use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;

use super::{load_net, save_burn_record, save_safetensors, SafetensorsOptions};
use crate::error::NetError;
use crate::kind::NetKind;
use crate::layers::NormKind;
use crate::spatial::SpatialFusionNet;
use crate::temporal::TemporalFusionNet;

/// What weight I/O needs to know about a network; Θ and Φ get [`load`](Self::load),
/// [`save_safetensors`](Self::save_safetensors) and [`save_record`](Self::save_record) from it.
pub trait FusionNetWeights: Module + Sized {
    /// Which of the two networks this is.
    const KIND: NetKind;
    /// A network with this norm (weights to be overwritten).
    fn build(norm: NormKind, device: &Device) -> Self;
    /// The norm this network was built with.
    fn norm_kind(&self) -> NormKind;

    /// The network from a `.pt`, safetensors file or burn record (see [`crate::weights`]).
    fn load(path: impl AsRef<Path>, device: &Device) -> Result<Self, NetError> {
        load_net(path.as_ref(), device)
    }

    /// Writes the network as safetensors with the release key names.
    fn save_safetensors(
        &self,
        path: impl AsRef<Path>,
        options: SafetensorsOptions,
    ) -> Result<(), NetError> {
        save_safetensors(self, path.as_ref(), options)
    }

    /// Writes the network as a burn record.
    fn save_record(&self, path: impl AsRef<Path>) -> Result<(), NetError> {
        save_burn_record(self, path.as_ref())
    }
}

impl FusionNetWeights for TemporalFusionNet {
    const KIND: NetKind = NetKind::Temporal;
    fn build(norm: NormKind, device: &Device) -> Self {
        TemporalFusionNet::new(norm, device)
    }
    fn norm_kind(&self) -> NormKind {
        self.norm()
    }
}

impl FusionNetWeights for SpatialFusionNet {
    const KIND: NetKind = NetKind::Spatial;
    fn build(norm: NormKind, device: &Device) -> Self {
        SpatialFusionNet::new(norm, device)
    }
    fn norm_kind(&self) -> NormKind {
        self.norm()
    }
}
