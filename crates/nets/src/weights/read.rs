//! Reading weight files as stored: the format detected from the bytes, then a PyTorch
//! checkpoint (through burn-store's reader, never executing the pickle), a safetensors file or
//! a burn record, into host tensors with their metadata; sizes and element counts are checked
//! before anything is allocated.

use std::collections::BTreeMap;
use std::fs;
use std::io::Read;
use std::path::Path;

use burn_store::burn_pack;

use super::{zip_repair, HostTensor, WeightFormat, DATA_PARALLEL_PREFIX};
use crate::error::NetError;

/// The tensors of a checkpoint file as stored (release keys for `.pt` and safetensors, module
/// paths for burn records), with its metadata.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The format the file was read as.
    pub format: WeightFormat,
    /// Float tensors by key.
    pub tensors: BTreeMap<String, HostTensor>,
    /// Non-float entries (e.g. `num_batches_tracked`): name → shape.
    pub other_tensors: BTreeMap<String, Vec<usize>>,
    /// String metadata (safetensors header or burn record; none in a `.pt`), e.g.
    /// [`META_NORM`](super::META_NORM).
    pub metadata: BTreeMap<String, String>,
}

/// Looks at the first bytes of `path` to tell the formats apart.
pub fn detect_format(path: &Path) -> Result<WeightFormat, NetError> {
    check_weight_file(path)?;
    let mut head = [0u8; 16];
    let mut file = fs::File::open(path).map_err(|e| NetError::io(path, e))?;
    let mut read = 0;
    while read < head.len() {
        match file.read(&mut head[read..]) {
            Ok(0) => break,
            Ok(n) => read += n,
            Err(e) => return Err(NetError::io(path, e)),
        }
    }
    let head = &head[..read];
    if head.starts_with(b"PK\x03\x04") || head.first() == Some(&0x80) {
        return Ok(WeightFormat::Pytorch);
    }
    if head.len() >= 4
        && u32::from_le_bytes([head[0], head[1], head[2], head[3]]) == burn_pack::MAGIC_NUMBER
    {
        return Ok(WeightFormat::BurnRecord);
    }
    if head.len() >= 9 && head[8] == b'{' {
        return Ok(WeightFormat::Safetensors);
    }
    // Fall back on the extension, so that a damaged file is reported in its own format.
    match path.extension().and_then(|e| e.to_str()) {
        Some("pt" | "pth" | "ckpt") => Ok(WeightFormat::Pytorch),
        Some("safetensors") => Ok(WeightFormat::Safetensors),
        Some("bpk" | "burnpack" | "burn") => Ok(WeightFormat::BurnRecord),
        _ => Err(NetError::format(
            path,
            "weights",
            "neither a PyTorch checkpoint, a safetensors file nor a burn record",
        )),
    }
}

/// Reads a checkpoint of any supported format.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, NetError> {
    match detect_format(path)? {
        WeightFormat::Pytorch => read_pytorch(path),
        WeightFormat::Safetensors => read_safetensors(path),
        WeightFormat::BurnRecord => read_burn_record(path),
    }
}

/// The most bytes a weight or tensor file may have (the release's two nets take ~10 MB).
pub const MAX_WEIGHT_FILE_BYTES: u64 = 4 << 30;

/// Refuses a FIFO, device, directory or oversized file before anything opens it.
fn check_weight_file(path: &Path) -> Result<(), NetError> {
    let length =
        tcod_data::formats::regular_file_length(path).map_err(|e| NetError::io(path, e))?;
    if length > MAX_WEIGHT_FILE_BYTES {
        return Err(NetError::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "holds {length} bytes, more than the {MAX_WEIGHT_FILE_BYTES} accepted for weights"
                ),
            ),
        ));
    }
    Ok(())
}

/// A safetensors error in words (the crate's own names, such as `HeaderTooLarge`, mean nothing
/// to a user).
fn describe_safetensors_error(error: &safetensors::SafeTensorError) -> String {
    use safetensors::SafeTensorError as E;
    match error {
        E::HeaderTooLarge => "the header length in the first 8 bytes is larger than any real header (not a safetensors file, or corrupt)".to_string(),
        E::HeaderTooSmall => "the file is too short to hold a header (truncated)".to_string(),
        E::InvalidHeaderLength => "the header length in the first 8 bytes runs past the end of the file (truncated or not safetensors)".to_string(),
        E::InvalidHeader => "the header is not UTF-8 text (not a safetensors file, or corrupt)".to_string(),
        E::InvalidHeaderDeserialization => "the header is not JSON describing tensors".to_string(),
        E::JsonError(error) => format!("the header is not JSON describing tensors: {error}"),
        E::InvalidHeaderStart => "the header does not start with `{` (not a safetensors file)".to_string(),
        E::InvalidOffset(name) => format!("tensor `{name}` has data offsets outside the file or overlapping another (truncated or corrupt)"),
        E::TensorInvalidInfo => "a tensor's shape, type and data length do not agree (corrupt)".to_string(),
        E::MetadataIncompleteBuffer => "the data section is shorter than the tensors the header lists (truncated)".to_string(),
        E::ValidationOverflow => "a tensor's shape overflows when its size is computed (corrupt)".to_string(),
        E::TensorNotFound(name) => format!("no tensor `{name}`"),
        E::InvalidTensorView(dtype, shape, length) => format!("{length} bytes cannot hold a {dtype:?} tensor of shape {shape:?}"),
        E::IoError(error) => error.to_string(),
    }
}

fn is_float_name(dtype: &str) -> bool {
    matches!(dtype, "F32" | "F16" | "BF16" | "F64")
}

/// Little-endian bytes of a float type to f32.
fn floats_from_le_bytes(bytes: &[u8], dtype: &str) -> Option<Vec<f32>> {
    Some(match dtype {
        "F32" => bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        "F64" => bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32)
            .collect(),
        "F16" => bytes
            .chunks_exact(2)
            .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        "BF16" => bytes
            .chunks_exact(2)
            .map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        _ => return None,
    })
}

fn strip_prefix(name: &str) -> String {
    name.strip_prefix(DATA_PARALLEL_PREFIX)
        .unwrap_or(name)
        .to_string()
}

/// A PyTorch checkpoint, through a repaired copy when the zip has the layout
/// [`zip_repair`] describes.
fn read_pytorch(path: &Path) -> Result<Checkpoint, NetError> {
    zip_repair::read_or_repair(path, read_pytorch_as_is)
}

fn read_pytorch_as_is(path: &Path) -> Result<Checkpoint, NetError> {
    const FORMAT: &str = "PyTorch checkpoint";
    let reader = burn_store::pytorch_reader::PytorchReader::new(path)
        .map_err(|e| NetError::format(path, FORMAT, e))?;
    let mut checkpoint = Checkpoint {
        format: WeightFormat::Pytorch,
        tensors: BTreeMap::new(),
        other_tensors: BTreeMap::new(),
        metadata: BTreeMap::new(),
    };
    for (name, tensor) in reader.into_tensors() {
        let key = strip_prefix(&name);
        let shape = tensor.shape().to_vec();
        use burn_store::pytorch_reader::DType;
        let dtype = match tensor.dtype() {
            DType::F32 => "F32",
            DType::F64 => "F64",
            DType::F16 => "F16",
            DType::BF16 => "BF16",
            _ => {
                checkpoint.other_tensors.insert(key, shape);
                continue;
            }
        };
        // Native-endian per the reader; every platform we build for is little-endian.
        let bytes = tensor
            .read()
            .map_err(|e| NetError::format(path, FORMAT, e))?;
        let data = floats_from_le_bytes(&bytes, dtype).expect("float dtype");
        check_element_count(path, FORMAT, &key, &shape, data.len())?;
        checkpoint.tensors.insert(key, HostTensor { shape, data });
    }
    Ok(checkpoint)
}

fn check_element_count(
    path: &Path,
    format: &'static str,
    key: &str,
    shape: &[usize],
    count: usize,
) -> Result<(), NetError> {
    let expected: usize = shape.iter().product();
    if expected != count {
        return Err(NetError::format(
            path,
            format,
            format!("tensor `{key}` holds {count} values but its shape {shape:?} needs {expected}"),
        ));
    }
    Ok(())
}

pub(super) fn read_safetensors(path: &Path) -> Result<Checkpoint, NetError> {
    const FORMAT: &str = "safetensors";
    check_weight_file(path)?;
    let bytes = tcod_data::formats::read_bounded(path, MAX_WEIGHT_FILE_BYTES)
        .map_err(|e| NetError::io(path, e))?;
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| NetError::format(path, FORMAT, describe_safetensors_error(&e)))?;
    let metadata = header
        .metadata()
        .clone()
        .unwrap_or_default()
        .into_iter()
        .collect();
    let file = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| NetError::format(path, FORMAT, describe_safetensors_error(&e)))?;
    let mut checkpoint = Checkpoint {
        format: WeightFormat::Safetensors,
        tensors: BTreeMap::new(),
        other_tensors: BTreeMap::new(),
        metadata,
    };
    for (name, view) in file.tensors() {
        let key = strip_prefix(&name);
        let shape = view.shape().to_vec();
        let dtype = format!("{:?}", view.dtype());
        if !is_float_name(&dtype) {
            checkpoint.other_tensors.insert(key, shape);
            continue;
        }
        let data = floats_from_le_bytes(view.data(), &dtype).expect("float dtype");
        check_element_count(path, FORMAT, &key, &shape, data.len())?;
        checkpoint.tensors.insert(key, HostTensor { shape, data });
    }
    Ok(checkpoint)
}

fn read_burn_record(path: &Path) -> Result<Checkpoint, NetError> {
    const FORMAT: &str = "burn record";
    let reader =
        burn_pack::Reader::from_file(path).map_err(|e| NetError::format(path, FORMAT, e))?;
    let metadata = reader.metadata().clone();
    let mut checkpoint = Checkpoint {
        format: WeightFormat::BurnRecord,
        tensors: BTreeMap::new(),
        other_tensors: BTreeMap::new(),
        metadata,
    };
    for tensor in reader
        .into_tensors()
        .map_err(|e| NetError::format(path, FORMAT, e))?
    {
        let (name, dtype, shape, _, bytes) = tensor
            .into_parts()
            .map_err(|e| NetError::format(path, FORMAT, e))?;
        let shape = shape.to_vec();
        let dtype_name = match dtype {
            burn_pack::DType::F32 => "F32",
            burn_pack::DType::F64 => "F64",
            burn_pack::DType::F16 => "F16",
            burn_pack::DType::BF16 => "BF16",
            _ => {
                checkpoint.other_tensors.insert(name, shape);
                continue;
            }
        };
        let data = floats_from_le_bytes(&bytes, dtype_name).expect("float dtype");
        check_element_count(path, FORMAT, &name, &shape, data.len())?;
        checkpoint.tensors.insert(name, HostTensor { shape, data });
    }
    Ok(checkpoint)
}
