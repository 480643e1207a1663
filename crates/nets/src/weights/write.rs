//! Writing a network: safetensors with the release key names (f32 or f16, tcod's metadata
//! beside them, so PyTorch users can load them) and burn records.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use burn_store::burn_pack;

use super::keys::TEMPORAL_LOGIT_KEYS;
use super::traversal::host_tensors;
use super::{
    key_table, AlphaConvention, FusionNetWeights, HostTensor, KeyRole, Precision, META_CONVENTION,
    META_NET, META_NORM,
};
use crate::error::NetError;
use crate::kind::NetKind;

/// How to write a safetensors file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafetensorsOptions {
    /// Element type of the stored tensors.
    pub precision: Precision,
    /// For Θ: the convention the stored weights follow. `Release` makes the file a drop-in
    /// state dict for the released PyTorch code.
    pub convention: AlphaConvention,
}

impl Default for SafetensorsOptions {
    fn default() -> Self {
        Self {
            precision: Precision::F32,
            convention: AlphaConvention::Paper,
        }
    }
}

/// The network's tensors by release key, in the requested convention.
fn release_tensors<N: FusionNetWeights>(
    net: &N,
    convention: AlphaConvention,
) -> Result<BTreeMap<String, HostTensor>, NetError> {
    let mut by_path = host_tensors(net)?;
    let mut by_release = BTreeMap::new();
    for entry in key_table(N::KIND) {
        if entry.role == KeyRole::Ignored {
            continue;
        }
        let mut tensor = by_path
            .remove(&entry.module)
            .unwrap_or_else(|| panic!("module lacks `{}`", entry.module));
        if N::KIND == NetKind::Temporal
            && convention == AlphaConvention::Release
            && TEMPORAL_LOGIT_KEYS.contains(&entry.release.as_str())
        {
            tensor.data.iter_mut().for_each(|v| *v = -*v);
        }
        by_release.insert(entry.release, tensor);
    }
    Ok(by_release)
}

/// Refuses to store a NaN or infinity, or a value the precision cannot hold (f16 overflows to
/// infinity above 65504).
fn check_storable(
    path: &Path,
    key: &str,
    values: &[f32],
    precision: Precision,
) -> Result<(), NetError> {
    let non_finite = values.iter().filter(|v| !v.is_finite()).count();
    if non_finite > 0 {
        return Err(NetError::NonFinite {
            path: path.to_path_buf(),
            key: key.to_string(),
            count: non_finite,
            total: values.len(),
        });
    }
    if precision == Precision::F16 {
        let limit = half::f16::MAX.to_f32();
        if let Some(&value) = values.iter().find(|v| v.abs() > limit) {
            return Err(NetError::OutOfRange {
                path: path.to_path_buf(),
                key: key.to_string(),
                value,
                precision: "f16",
                limit,
            });
        }
    }
    Ok(())
}

/// Writes `net` as safetensors with the release key names (no `module.` prefix) and tcod's
/// metadata (net, norm, α convention).
pub fn save_safetensors<N: FusionNetWeights>(
    net: &N,
    path: &Path,
    options: SafetensorsOptions,
) -> Result<(), NetError> {
    let tensors = release_tensors(net, options.convention)?;
    for (name, tensor) in &tensors {
        check_storable(path, name, &tensor.data, options.precision)?;
    }
    let encoded: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .into_iter()
        .map(|(name, tensor)| {
            let bytes = match options.precision {
                Precision::F32 => tensor.data.iter().flat_map(|v| v.to_le_bytes()).collect(),
                Precision::F16 => tensor
                    .data
                    .iter()
                    .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
                    .collect(),
            };
            (name, tensor.shape, bytes)
        })
        .collect();
    let dtype = match options.precision {
        Precision::F32 => safetensors::Dtype::F32,
        Precision::F16 => safetensors::Dtype::F16,
    };
    let views = encoded
        .iter()
        .map(|(name, shape, bytes)| {
            safetensors::tensor::TensorView::new(dtype, shape.clone(), bytes)
                .map(|view| (name.clone(), view))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| NetError::format(path, "safetensors", format!("{e:?}")))?;
    let metadata = std::collections::HashMap::from([
        (META_NET.to_string(), N::KIND.name().to_string()),
        (META_NORM.to_string(), net.norm_kind().name().to_string()),
        (
            META_CONVENTION.to_string(),
            options.convention.name().to_string(),
        ),
    ]);
    let bytes = safetensors::serialize(views, &Some(metadata))
        .map_err(|e| NetError::format(path, "safetensors", format!("{e:?}")))?;
    fs::write(path, bytes).map_err(|e| NetError::io(path, e))
}

/// Writes `net` as a burn record (burnpack, keyed by module path, f32, paper convention) with
/// tcod's metadata. burn's own `Module::try_load_file` reads it too.
pub fn save_burn_record<N: FusionNetWeights>(net: &N, path: &Path) -> Result<(), NetError> {
    let tensors = host_tensors(net)?
        .into_iter()
        .map(|(name, tensor)| {
            burn_pack::Tensor::new(
                name,
                burn_pack::DType::F32,
                tensor.shape,
                None,
                burn_pack::Bytes::from_elems(tensor.data),
            )
        })
        .collect();
    burn_pack::Writer::new(tensors)
        .with_metadata(META_NET, N::KIND.name())
        .with_metadata(META_NORM, net.norm_kind().name())
        .with_metadata(META_CONVENTION, AlphaConvention::Paper.name())
        .auto_extension(false)
        .overwrite(true)
        .write_to_file(path)
        .map_err(|e| NetError::format(path, "burn record", e))
}
