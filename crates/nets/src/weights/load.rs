//! Loading a network from a checkpoint: which network and convention the file holds, every
//! tensor mapped through the key table and checked (present, expected, shaped) before any
//! weight is touched, the α convention flipped where the file is the release's.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use burn::tensor::Device;

use super::keys::TEMPORAL_LOGIT_KEYS;
use super::read::Checkpoint;
use super::traversal::HostLoader;
use super::{
    key_table, module_shapes, read_checkpoint, AlphaConvention, FusionNetWeights, HostTensor,
    KeyMapping, KeyRole, WeightFormat, META_CONVENTION, META_NORM,
};
use crate::error::NetError;
use crate::kind::NetKind;
use crate::layers::NormKind;

/// Which network a set of names (release keys or module paths) belongs to, when it is clear.
pub fn identify_net(names: &BTreeSet<String>) -> Option<NetKind> {
    // Both nets share the U-Net's names; the towers, stems and heads tell them apart.
    let any = |prefixes: &[&str]| {
        names
            .iter()
            .any(|name| prefixes.iter().any(|prefix| name.starts_with(prefix)))
    };
    let temporal = any(&["dfeats.", "cfeats.", "post.", "post_conv", "post_norm"]);
    let spatial = any(&["uncertainty_depth.", "head_conv", "pre_conv"]);
    match (temporal, spatial) {
        (true, false) => Some(NetKind::Temporal),
        (false, true) => Some(NetKind::Spatial),
        _ => None,
    }
}

/// How to interpret a checkpoint's weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CheckpointInfo {
    /// The U-Net normalisation the weights were trained with.
    pub norm: NormKind,
    /// What Θ's output means in the stored weights.
    pub convention: AlphaConvention,
}

fn checkpoint_info(checkpoint: &Checkpoint, path: &Path) -> Result<CheckpointInfo, NetError> {
    let norm = match checkpoint.metadata.get(META_NORM) {
        Some(name) => NormKind::from_name(name).ok_or_else(|| {
            NetError::format(
                path,
                "weights",
                format!("unknown norm `{name}` in metadata"),
            )
        })?,
        None => NormKind::Layer,
    };
    let convention = match (checkpoint.format, checkpoint.metadata.get(META_CONVENTION)) {
        (WeightFormat::Pytorch, _) => AlphaConvention::Release,
        (_, Some(name)) if name == "paper" => AlphaConvention::Paper,
        (_, Some(name)) if name == "release" => AlphaConvention::Release,
        (_, Some(name)) => {
            return Err(NetError::format(
                path,
                "weights",
                format!("unknown α convention `{name}` in metadata"),
            ))
        }
        // burn records are written by tcod only, keyed by module path: paper convention.
        (WeightFormat::BurnRecord, None) => AlphaConvention::Paper,
        (WeightFormat::Safetensors, None) => AlphaConvention::Release,
    };
    Ok(CheckpointInfo { norm, convention })
}

/// Negates Θ's last convolution: switches α between the paper's and the release's convention.
fn flip_alpha_convention(tensors: &mut BTreeMap<String, HostTensor>, keys: &[String]) {
    for key in keys {
        if let Some(tensor) = tensors.get_mut(key) {
            tensor.data.iter_mut().for_each(|v| *v = -*v);
        }
    }
}

/// Checks `checkpoint` against `N`'s key table and returns its tensors by module path, in the
/// paper convention.
fn tensors_for_net<N: FusionNetWeights>(
    checkpoint: Checkpoint,
    info: CheckpointInfo,
    shapes: &BTreeMap<String, Vec<usize>>,
    path: &Path,
) -> Result<BTreeMap<String, HostTensor>, NetError> {
    let net = N::KIND;
    let table = key_table(net);
    // Names in the file are release keys, except in burn records (module paths).
    let by_module = checkpoint.format == WeightFormat::BurnRecord;
    let file_name = |entry: &KeyMapping| {
        if by_module {
            entry.module.clone()
        } else {
            entry.release.clone()
        }
    };

    let mut names: BTreeSet<String> = checkpoint.tensors.keys().cloned().collect();
    names.extend(checkpoint.other_tensors.keys().cloned());
    if let Some(found) = identify_net(&names) {
        if found != net {
            return Err(NetError::WrongNet {
                path: path.to_path_buf(),
                expected: net,
                found,
            });
        }
    }

    let mut tensors = checkpoint.tensors;
    let mut by_path = BTreeMap::new();
    let mut known = BTreeSet::new();
    let mut logit_keys = Vec::new();
    for entry in &table {
        let name = file_name(entry);
        known.insert(name.clone());
        if entry.role == KeyRole::Ignored {
            continue;
        }
        let Some(tensor) = tensors.remove(&name) else {
            return Err(absent_tensor_error(
                path,
                net,
                &name,
                &tensors,
                &checkpoint.other_tensors,
            ));
        };
        let expected = shapes.get(&entry.module).unwrap_or_else(|| {
            panic!("key table names `{}`, which the module lacks", entry.module)
        });
        if &tensor.shape != expected {
            return Err(NetError::ShapeMismatch {
                path: path.to_path_buf(),
                net,
                key: name,
                expected: expected.clone(),
                found: tensor.shape,
            });
        }
        let non_finite = tensor.data.iter().filter(|v| !v.is_finite()).count();
        if non_finite > 0 {
            return Err(NetError::NonFinite {
                path: path.to_path_buf(),
                key: name,
                count: non_finite,
                total: tensor.data.len(),
            });
        }
        if net == NetKind::Temporal && TEMPORAL_LOGIT_KEYS.contains(&entry.release.as_str()) {
            logit_keys.push(entry.module.clone());
        }
        by_path.insert(entry.module.clone(), tensor);
    }
    if let Some(key) = tensors
        .keys()
        .chain(checkpoint.other_tensors.keys())
        .find(|name| !known.contains(*name))
    {
        return Err(NetError::UnexpectedKey {
            path: path.to_path_buf(),
            net,
            key: key.clone(),
        });
    }
    if info.convention == AlphaConvention::Release {
        flip_alpha_convention(&mut by_path, &logit_keys);
    }
    Ok(by_path)
}

/// Why a tensor the network needs is not among the float tensors of the file: it is there but
/// not a float (an int32 copy), it sits under a wrapper (`{'state_dict': …}`), or it is absent.
fn absent_tensor_error(
    path: &Path,
    net: NetKind,
    name: &str,
    floats: &BTreeMap<String, HostTensor>,
    others: &BTreeMap<String, Vec<usize>>,
) -> NetError {
    if others.contains_key(name) {
        return NetError::DType {
            path: path.to_path_buf(),
            key: name.to_string(),
            dtype: "a non-float type (integer or bool)".to_string(),
        };
    }
    // A wrapper is a prefix every tensor of the file shares.
    let suffix = format!(".{name}");
    let mut keys = floats.keys().chain(others.keys());
    let wrapped = keys
        .clone()
        .find_map(|key| key.strip_suffix(&suffix))
        .filter(|wrapper| {
            let prefix = format!("{wrapper}.");
            keys.all(|key| key.starts_with(&prefix))
        });
    if let Some(wrapper) = wrapped {
        return NetError::format(
            path,
            "weights",
            format!(
                "the {net} network's tensor `{name}` is stored as `{wrapper}.{name}`: the weights \
                 are wrapped in a `{wrapper}` entry; save that entry alone (e.g. torch.save(\
                 checkpoint['{wrapper}'], …))"
            ),
        );
    }
    NetError::MissingKey {
        path: path.to_path_buf(),
        net,
        key: name.to_string(),
    }
}

/// Loads a network from a checkpoint of any format; the norm comes from the file (layer norm
/// for release files).
pub fn load_net<N: FusionNetWeights>(path: &Path, device: &Device) -> Result<N, NetError> {
    let checkpoint = read_checkpoint(path)?;
    let info = checkpoint_info(&checkpoint, path)?;
    load_checkpoint(checkpoint, info, path, device)
}

/// Loads a network from an already read checkpoint, interpreted as `info` says.
pub fn load_checkpoint<N: FusionNetWeights>(
    checkpoint: Checkpoint,
    info: CheckpointInfo,
    path: &Path,
    device: &Device,
) -> Result<N, NetError> {
    let net = N::build(info.norm, device);
    let shapes = module_shapes(&net);
    let tensors = tensors_for_net::<N>(checkpoint, info, &shapes, path)?;
    let mut loader = HostLoader {
        path: Vec::new(),
        tensors,
    };
    let net = net.map(&mut loader);
    debug_assert!(
        loader.tensors.is_empty(),
        "every checked tensor has a place"
    );
    Ok(net)
}
