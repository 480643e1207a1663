//! The one error type of the networks crate.

use std::path::PathBuf;

use crate::kind::NetKind;

/// Everything that can go wrong while building, loading, saving or running a network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The file could not be read or written at all.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Shown in the message, so not also returned from `source()` (printed once).
        error: std::io::Error,
    },
    /// The file is not a readable checkpoint of the expected format (truncated, corrupted,
    /// another format).
    #[error("{}: not a readable {format} file: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The format it was read as (e.g. `safetensors`).
        format: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The checkpoint holds the other network's weights.
    #[error(
        "{}: expected the {expected} network's weights, but this looks like the {found} network",
        path.display()
    )]
    WrongNet {
        /// The checkpoint.
        path: PathBuf,
        /// The network being loaded.
        expected: NetKind,
        /// The network the tensors belong to.
        found: NetKind,
    },
    /// A tensor the network needs is absent.
    #[error("{}: the {net} network's tensor `{key}` is missing", path.display())]
    MissingKey {
        /// The checkpoint.
        path: PathBuf,
        /// The network being loaded.
        net: NetKind,
        /// The missing tensor's name (release key; module path in a burn record).
        key: String,
    },
    /// A tensor the network has no place for.
    #[error("{}: unexpected tensor `{key}` (the {net} network has no such parameter)", path.display())]
    UnexpectedKey {
        /// The checkpoint.
        path: PathBuf,
        /// The network being loaded.
        net: NetKind,
        /// The tensor's name in the file.
        key: String,
    },
    /// A tensor with the wrong shape.
    #[error("{}: tensor `{key}` has shape {found:?}, the {net} network needs {expected:?}", path.display())]
    ShapeMismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The network being loaded.
        net: NetKind,
        /// The tensor's name in the file.
        key: String,
        /// The shape the network needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// A tensor a fixed, non-fusion model (the VGG-16 feature stack) needs is absent.
    #[error("{}: the {model} tensor `{key}` is missing", path.display())]
    ModelMissingKey {
        /// The checkpoint.
        path: PathBuf,
        /// The model being loaded (e.g. `VGG-16 feature stack`).
        model: &'static str,
        /// The missing tensor's name.
        key: String,
    },
    /// A tensor of a fixed, non-fusion model with the wrong shape.
    #[error("{}: tensor `{key}` has shape {found:?}, the {model} needs {expected:?}", path.display())]
    ModelShapeMismatch {
        /// The checkpoint.
        path: PathBuf,
        /// The model being loaded (e.g. `VGG-16 feature stack`).
        model: &'static str,
        /// The tensor's name in the file.
        key: String,
        /// The shape the model needs.
        expected: Vec<usize>,
        /// The shape in the file.
        found: Vec<usize>,
    },
    /// A tensor whose element type cannot be a weight.
    #[error("{}: tensor `{key}` has element type {dtype}, expected a float type", path.display())]
    DType {
        /// The checkpoint.
        path: PathBuf,
        /// The tensor's name in the file.
        key: String,
        /// What its element type is instead.
        dtype: String,
    },
    /// A weight that is NaN or infinite: the network would compute nothing meaningful.
    #[error("{}: tensor `{key}` holds {count} non-finite values (NaN or infinity) out of {total}; the weights are corrupt", path.display())]
    NonFinite {
        /// The file read or written.
        path: PathBuf,
        /// The tensor's name in the file.
        key: String,
        /// Its non-finite values.
        count: usize,
        /// Its values in all.
        total: usize,
    },
    /// A weight beyond the range of the precision it is to be stored in.
    #[error("{}: tensor `{key}` holds {value:e}, beyond the range of {precision} (±{limit:e}); store in f32", path.display())]
    OutOfRange {
        /// The file to be written.
        path: PathBuf,
        /// The tensor's name in the file.
        key: String,
        /// The first value out of range.
        value: f32,
        /// The precision asked for (e.g. `f16`).
        precision: &'static str,
        /// The largest magnitude that precision holds.
        limit: f32,
    },
    /// A model bundle whose manifest is missing, unreadable or inconsistent.
    #[error("{}: {message}", path.display())]
    Manifest {
        /// The manifest.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Inputs whose sizes do not agree with each other or with the network.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A device this build cannot run.
    #[error("device `{name}` is not compiled into this build: rebuild with the cargo feature `{feature}`")]
    DeviceNotCompiled {
        /// The device asked for.
        name: String,
        /// The cargo feature that compiles it in.
        feature: &'static str,
    },
    /// wgpu is compiled in, but the machine offers it no adapter.
    #[error(
        "device wgpu: no wgpu adapter found ({reason}); a GPU driver with Vulkan, Metal or DX12 \
         is needed, or Mesa's software Vulkan (lavapipe, `mesa-vulkan-drivers`)"
    )]
    NoWgpuAdapter {
        /// What wgpu said.
        reason: String,
    },
    /// A device name nobody knows.
    #[error("unknown device `{0}` (expected flex, ndarray, wgpu or cuda)")]
    UnknownDevice(String),
    /// A tensor operation failed on the device (e.g. reading results back).
    #[error("backend: {0}")]
    Backend(String),
}

impl NetError {
    pub(crate) fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }

    pub(crate) fn format(
        path: impl Into<PathBuf>,
        format: &'static str,
        message: impl ToString,
    ) -> Self {
        Self::Format {
            path: path.into(),
            format,
            message: message.to_string(),
        }
    }
}
