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

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::Read;
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor, TensorData};
use burn_store::burn_pack;
use serde::{Deserialize, Serialize};

use crate::error::NetError;
use crate::input::tensor_to_vec;
use crate::kind::NetKind;
use crate::layers::NormKind;
use crate::spatial::SpatialFusionNet;
use crate::temporal::TemporalFusionNet;
use crate::unet::UNetShape;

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
    pub shape: Vec<usize>,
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
    #[default]
    F32,
    F16,
}

/// One tensor of a network: its release key, its module path, and whether it is a parameter
/// or a buffer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyMapping {
    pub release: String,
    pub module: String,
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

// ---- the key table ---------------------------------------------------------------------------

struct TableBuilder {
    entries: Vec<KeyMapping>,
}

impl TableBuilder {
    fn push(&mut self, release: String, module: String, role: KeyRole) {
        self.entries.push(KeyMapping {
            release,
            module,
            role,
        });
    }

    /// A convolution: `weight`, `bias` under both names.
    fn conv(&mut self, release: &str, module: &str) {
        for name in ["weight", "bias"] {
            self.push(
                format!("{release}.{name}"),
                format!("{module}.{name}"),
                KeyRole::Parameter,
            );
        }
    }

    /// A group norm: PyTorch's `weight`/`bias` are burn's `gamma`/`beta`.
    fn group_norm(&mut self, release: &str, module: &str) {
        self.push(
            format!("{release}.weight"),
            format!("{module}.gamma"),
            KeyRole::Parameter,
        );
        self.push(
            format!("{release}.bias"),
            format!("{module}.beta"),
            KeyRole::Parameter,
        );
    }

    /// A batch norm: affine parameters, running statistics, and the ignored counter.
    fn batch_norm(&mut self, release: &str, module: &str) {
        self.group_norm(release, module);
        for name in ["running_mean", "running_var"] {
            self.push(
                format!("{release}.{name}"),
                format!("{module}.{name}"),
                KeyRole::Buffer,
            );
        }
        self.push(
            format!("{release}.num_batches_tracked"),
            String::new(),
            KeyRole::Ignored,
        );
    }

    /// `rconv, N, ReLU, rconv, N, act` as the release's Sequential indexes it
    /// (0 pad, 1 conv, 2 norm, 3 ReLU, 4 pad, 5 conv, 6 norm, 7 act).
    fn conv_norm_pair(&mut self, release: &str, module: &str) {
        self.conv(&format!("{release}.1"), &format!("{module}.conv1"));
        self.group_norm(&format!("{release}.2"), &format!("{module}.norm1"));
        self.conv(&format!("{release}.5"), &format!("{module}.conv2"));
        self.group_norm(&format!("{release}.6"), &format!("{module}.norm2"));
    }

    /// A U-Net block: level `i` is `process` nested `i+1` times, the bottom one level deeper.
    fn unet(&mut self, shape: UNetShape, release: &str, module: &str) {
        let mut prefix = release.to_string();
        for level in 0..shape.depth {
            self.conv_norm_pair(
                &format!("{prefix}.pre"),
                &format!("{module}.levels.{level}.pre"),
            );
            self.conv_norm_pair(
                &format!("{prefix}.post"),
                &format!("{module}.levels.{level}.post"),
            );
            prefix.push_str(".process");
        }
        self.conv_norm_pair(&prefix, &format!("{module}.bottom"));
    }

    /// Θ's residual block: `convs.0` = (0 BN, 1 LeakyReLU, 2 conv, 3 BN, 4 LeakyReLU, 5 conv),
    /// `convs.1` = (0 conv, 1 ReLU).
    fn res_block(&mut self, release: &str, module: &str) {
        self.batch_norm(&format!("{release}.convs.0.0"), &format!("{module}.bn1"));
        self.conv(&format!("{release}.convs.0.2"), &format!("{module}.conv1"));
        self.batch_norm(&format!("{release}.convs.0.3"), &format!("{module}.bn2"));
        self.conv(&format!("{release}.convs.0.5"), &format!("{module}.conv2"));
        self.conv(&format!("{release}.convs.1.0"), &format!("{module}.skip"));
    }
}

/// Every tensor of a network, release key ↔ module path, in the release's order.
pub fn key_table(net: NetKind) -> Vec<KeyMapping> {
    let mut table = TableBuilder {
        entries: Vec::new(),
    };
    match net {
        NetKind::Temporal => {
            for tower in ["dfeats", "cfeats"] {
                for block in 0..crate::temporal::FEATURE_BLOCKS.len() {
                    table.res_block(&format!("{tower}.{block}"), &format!("{tower}.{block}"));
                }
            }
            table.conv_norm_pair("pre", "pre");
            table.unet(crate::temporal::TEMPORAL_UNET, "process", "unet");
            table.conv("post.1", "post_conv1");
            table.group_norm("post.2", "post_norm");
            table.conv("post.5", "post_conv2");
        }
        NetKind::Spatial => {
            table.conv("pre.1", "pre_conv1");
            table.conv("pre.4", "pre_conv2");
            table.unet(crate::spatial::SPATIAL_UNET, "process", "unet");
            table.conv("uncertainty_depth.1", "head_conv1");
            table.conv("uncertainty_depth.4", "head_conv2");
            table.conv("uncertainty_depth.7", "head_conv3");
        }
    }
    table.entries
}

/// The release keys of Θ's last convolution, the one the α conventions differ by.
const TEMPORAL_LOGIT_KEYS: [&str; 2] = ["post.5.weight", "post.5.bias"];

// ---- the networks as weight holders ------------------------------------------------------------

/// What weight I/O needs to know about a network.
pub trait FusionNetWeights: Module + Sized {
    const KIND: NetKind;
    /// A network with this norm (weights to be overwritten).
    fn build(norm: NormKind, device: &Device) -> Self;
    /// The norm this network was built with.
    fn norm_kind(&self) -> NormKind;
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

// ---- module traversal --------------------------------------------------------------------------

/// Records the module path and shape of every float tensor (parameters and buffers).
#[derive(Default)]
struct ShapeCollector {
    path: Vec<String>,
    shapes: BTreeMap<String, Vec<usize>>,
}

impl ModuleVisitor for ShapeCollector {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.shapes
            .insert(self.path.join("."), param.lazy_shape().to_vec());
    }
}

/// Module path → shape of every float tensor of `net`.
pub fn module_shapes<M: Module>(net: &M) -> BTreeMap<String, Vec<usize>> {
    let mut collector = ShapeCollector::default();
    net.visit(&mut collector);
    collector.shapes
}

/// Reads every float tensor of `net` back to the host, by module path.
struct HostCollector {
    path: Vec<String>,
    tensors: BTreeMap<String, HostTensor>,
    error: Option<NetError>,
}

impl ModuleVisitor for HostCollector {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let tensor = param.val();
        let shape = tensor.shape().to_vec();
        match tensor_to_vec(tensor) {
            Ok(data) => {
                self.tensors
                    .insert(self.path.join("."), HostTensor { shape, data });
            }
            Err(error) => self.error = Some(error),
        }
    }
}

fn host_tensors<M: Module>(net: &M) -> Result<BTreeMap<String, HostTensor>, NetError> {
    let mut collector = HostCollector {
        path: Vec::new(),
        tensors: BTreeMap::new(),
        error: None,
    };
    net.visit(&mut collector);
    match collector.error {
        Some(error) => Err(error),
        None => Ok(collector.tensors),
    }
}

/// Replaces every float tensor whose module path is in `tensors` (shapes already checked).
struct HostLoader {
    path: Vec<String>,
    tensors: BTreeMap<String, HostTensor>,
}

impl ModuleMapper for HostLoader {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let Some(host) = self.tensors.remove(&self.path.join(".")) else {
            return param;
        };
        let device = param.lazy_device();
        let id = param.id;
        let tensor = Tensor::from_data(TensorData::new(host.data, host.shape), &device);
        param.transform_for_load(tensor, id)
    }
}

// ---- reading files -----------------------------------------------------------------------------

/// The tensors of a checkpoint file as stored (release keys for `.pt` and safetensors, module
/// paths for burn records), with its metadata.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    pub format: WeightFormat,
    pub tensors: BTreeMap<String, HostTensor>,
    /// Non-float entries (e.g. `num_batches_tracked`): name → shape.
    pub other_tensors: BTreeMap<String, Vec<usize>>,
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
/// [`zip_repair`](crate::zip_repair) describes.
fn read_pytorch(path: &Path) -> Result<Checkpoint, NetError> {
    crate::zip_repair::read_or_repair(path, read_pytorch_as_is)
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

fn read_safetensors(path: &Path) -> Result<Checkpoint, NetError> {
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

// ---- loading -----------------------------------------------------------------------------------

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
    pub norm: NormKind,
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

// ---- writing -----------------------------------------------------------------------------------

/// How to write a safetensors file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafetensorsOptions {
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

// ---- plain tensor files -----------------------------------------------------------------------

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

// ---- convenience on the networks ---------------------------------------------------------------

impl TemporalFusionNet {
    /// Θ from a `.pt`, safetensors file or burn record (see the module docs).
    pub fn load(path: impl AsRef<Path>, device: &Device) -> Result<Self, NetError> {
        load_net(path.as_ref(), device)
    }

    /// Writes Θ as safetensors with the release key names.
    pub fn save_safetensors(
        &self,
        path: impl AsRef<Path>,
        options: SafetensorsOptions,
    ) -> Result<(), NetError> {
        save_safetensors(self, path.as_ref(), options)
    }

    /// Writes Θ as a burn record.
    pub fn save_record(&self, path: impl AsRef<Path>) -> Result<(), NetError> {
        save_burn_record(self, path.as_ref())
    }
}

impl SpatialFusionNet {
    /// Φ from a `.pt`, safetensors file or burn record (see the module docs).
    pub fn load(path: impl AsRef<Path>, device: &Device) -> Result<Self, NetError> {
        load_net(path.as_ref(), device)
    }

    /// Writes Φ as safetensors with the release key names.
    pub fn save_safetensors(
        &self,
        path: impl AsRef<Path>,
        options: SafetensorsOptions,
    ) -> Result<(), NetError> {
        save_safetensors(self, path.as_ref(), options)
    }

    /// Writes Φ as a burn record.
    pub fn save_record(&self, path: impl AsRef<Path>) -> Result<(), NetError> {
        save_burn_record(self, path.as_ref())
    }
}
