//! Plain tensor files: the inputs and outputs of `tcod model forward`, safetensors without a
//! network behind them.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use super::read::read_safetensors;
use super::HostTensor;
use crate::error::NetError;

/// Reads every float tensor of a safetensors file (inputs and outputs of `tcod model forward`).
pub fn read_tensor_file(path: &Path) -> Result<BTreeMap<String, HostTensor>, NetError> {
    Ok(read_safetensors(path)?.tensors)
}

/// Writes f32 tensors to a safetensors file.
pub fn write_tensor_file(
    path: &Path,
    tensors: &BTreeMap<String, HostTensor>,
) -> Result<(), NetError> {
    let encoded: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(name, tensor)| {
            let bytes = tensor.data.iter().flat_map(|v| v.to_le_bytes()).collect();
            (name.clone(), tensor.shape.clone(), bytes)
        })
        .collect();
    let views = encoded
        .iter()
        .map(|(name, shape, bytes)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), bytes)
                .map(|view| (name.clone(), view))
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| NetError::format(path, "safetensors", format!("{e:?}")))?;
    let bytes = safetensors::serialize(views, &None)
        .map_err(|e| NetError::format(path, "safetensors", format!("{e:?}")))?;
    fs::write(path, bytes).map_err(|e| NetError::io(path, e))
}
