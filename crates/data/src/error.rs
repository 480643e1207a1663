//! The one error type of every reader and writer in this crate.
//!
//! Every variant carries the path of the file (or folder) it is about, and its message says
//! what is wrong with it, so callers can pass it on unchanged.

use std::path::{Path, PathBuf};

/// A file that could not be read, written or trusted.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The operating system refused (missing file, permissions, disk full…).
    #[error("{}: {error}", .path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },

    /// The file does not start with the signature of its format.
    #[error("{}: not a {format} file (bad magic: expected {expected}, found {found})", .path.display())]
    BadMagic {
        path: PathBuf,
        format: &'static str,
        expected: String,
        found: String,
    },

    /// The file is shorter than its header says.
    #[error("{}: truncated: the header needs {needed} bytes but the file has {actual}", .path.display())]
    Truncated {
        path: PathBuf,
        needed: u64,
        actual: u64,
    },

    /// An image whose size differs from the one it must have.
    #[error(
        "{}: image is {}x{} but {expected_width}x{expected_height} was expected",
        .path.display(), .found_width, .found_height
    )]
    SizeMismatch {
        path: PathBuf,
        expected_width: usize,
        expected_height: usize,
        found_width: usize,
        found_height: usize,
    },

    /// A header value (size, scale, tag) that is not finite or out of its range.
    #[error("{}: bad header value: {what}", .path.display())]
    NonFiniteHeader { path: PathBuf, what: String },

    /// A valid file of a kind this crate does not read (data type, layout, channel set…).
    #[error("{}: unsupported: {reason}", .path.display())]
    Unsupported { path: PathBuf, reason: String },

    /// `sequence.json` (or another JSON file) does not parse or does not match its schema.
    #[error("{}: invalid JSON: {error}", .path.display())]
    Json {
        path: PathBuf,
        error: serde_json::Error,
    },

    /// A decoder of another crate (PNG, JPEG, EXR) rejected the file.
    #[error("{}: cannot decode: {reason}", .path.display())]
    Decode { path: PathBuf, reason: String },

    /// The content parses but breaks a rule (duplicate frame names, a non-rigid pose…).
    #[error("{}: {reason}", .path.display())]
    Invalid { path: PathBuf, reason: String },
}

impl DataError {
    pub fn io(path: impl AsRef<Path>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.as_ref().to_path_buf(),
            error,
        }
    }

    pub fn invalid(path: impl AsRef<Path>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.as_ref().to_path_buf(),
            reason: reason.into(),
        }
    }

    pub fn unsupported(path: impl AsRef<Path>, reason: impl Into<String>) -> Self {
        Self::Unsupported {
            path: path.as_ref().to_path_buf(),
            reason: reason.into(),
        }
    }

    pub fn bad_header(path: impl AsRef<Path>, what: impl Into<String>) -> Self {
        Self::NonFiniteHeader {
            path: path.as_ref().to_path_buf(),
            what: what.into(),
        }
    }

    pub fn decode(path: impl AsRef<Path>, reason: impl std::fmt::Display) -> Self {
        Self::Decode {
            path: path.as_ref().to_path_buf(),
            reason: reason.to_string(),
        }
    }

    pub fn truncated(path: impl AsRef<Path>, needed: u64, actual: u64) -> Self {
        Self::Truncated {
            path: path.as_ref().to_path_buf(),
            needed,
            actual,
        }
    }

    pub fn size_mismatch(
        path: impl AsRef<Path>,
        expected: (usize, usize),
        found: (usize, usize),
    ) -> Self {
        Self::SizeMismatch {
            path: path.as_ref().to_path_buf(),
            expected_width: expected.0,
            expected_height: expected.1,
            found_width: found.0,
            found_height: found.1,
        }
    }

    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. }
            | Self::BadMagic { path, .. }
            | Self::Truncated { path, .. }
            | Self::SizeMismatch { path, .. }
            | Self::NonFiniteHeader { path, .. }
            | Self::Unsupported { path, .. }
            | Self::Json { path, .. }
            | Self::Decode { path, .. }
            | Self::Invalid { path, .. } => path,
        }
    }
}

/// Shorthand for results of this crate.
pub type DataResult<T> = Result<T, DataError>;
