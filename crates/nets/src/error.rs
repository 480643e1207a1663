//! The one error type of the networks crate.

use std::path::PathBuf;

use crate::kind::NetKind;

/// Everything that can go wrong while building, loading, saving or running a network.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The file could not be read or written at all.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        /// Shown in the message, so not also returned from `source()` (printed once).
        error: std::io::Error,
    },
    /// The file is not a readable checkpoint of the expected format (truncated, corrupted,
    /// another format).
    #[error("{}: not a readable {format} file: {message}", path.display())]
    Format {
        path: PathBuf,
        format: &'static str,
        message: String,
    },
    /// The checkpoint holds the other network's weights.
    #[error(
        "{}: expected the {expected} network's weights, but this looks like the {found} network",
        path.display()
    )]
    WrongNet {
        path: PathBuf,
        expected: NetKind,
        found: NetKind,
    },
    /// A tensor the network needs is absent.
    #[error("{}: the {net} network's tensor `{key}` is missing", path.display())]
    MissingKey {
        path: PathBuf,
        net: NetKind,
        key: String,
    },
    /// A tensor the network has no place for.
    #[error("{}: unexpected tensor `{key}` (the {net} network has no such parameter)", path.display())]
    UnexpectedKey {
        path: PathBuf,
        net: NetKind,
        key: String,
    },
    /// A tensor with the wrong shape.
    #[error("{}: tensor `{key}` has shape {found:?}, the {net} network needs {expected:?}", path.display())]
    ShapeMismatch {
        path: PathBuf,
        net: NetKind,
        key: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    /// A tensor a fixed, non-fusion model (the VGG-16 feature stack) needs is absent.
    #[error("{}: the {model} tensor `{key}` is missing", path.display())]
    ModelMissingKey {
        path: PathBuf,
        model: &'static str,
        key: String,
    },
    /// A tensor of a fixed, non-fusion model with the wrong shape.
    #[error("{}: tensor `{key}` has shape {found:?}, the {model} needs {expected:?}", path.display())]
    ModelShapeMismatch {
        path: PathBuf,
        model: &'static str,
        key: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    /// A tensor whose element type cannot be a weight.
    #[error("{}: tensor `{key}` has element type {dtype}, expected a float type", path.display())]
    DType {
        path: PathBuf,
        key: String,
        dtype: String,
    },
    /// A weight that is NaN or infinite: the network would compute nothing meaningful.
    #[error("{}: tensor `{key}` holds {count} non-finite values (NaN or infinity) out of {total}; the weights are corrupt", path.display())]
    NonFinite {
        path: PathBuf,
        key: String,
        count: usize,
        total: usize,
    },
    /// A weight beyond the range of the precision it is to be stored in.
    #[error("{}: tensor `{key}` holds {value:e}, beyond the range of {precision} (±{limit:e}); store in f32", path.display())]
    OutOfRange {
        path: PathBuf,
        key: String,
        value: f32,
        precision: &'static str,
        limit: f32,
    },
    /// A model bundle whose manifest is missing, unreadable or inconsistent.
    #[error("{}: {message}", path.display())]
    Manifest { path: PathBuf, message: String },
    /// Inputs whose sizes do not agree with each other or with the network.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A device this build cannot run.
    #[error("device `{name}` is not compiled into this build: rebuild with the cargo feature `{feature}`")]
    DeviceNotCompiled { name: String, feature: &'static str },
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
