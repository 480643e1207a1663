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
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        error: std::io::Error,
    },

    /// The file does not start with the signature of its format.
    #[error("{}: not a {format} file (bad magic: expected {expected}, found {found})", .path.display())]
    BadMagic {
        /// The file.
        path: PathBuf,
        /// The format it should be in (`"PFM"`, `"npy"`…).
        format: &'static str,
        /// The signature the format starts with.
        expected: String,
        /// What the file starts with instead.
        found: String,
    },

    /// The file is shorter than its header says.
    #[error("{}: truncated: the header needs {needed} bytes but the file has {actual}", .path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// The length in bytes it must have.
        needed: u64,
        /// Its actual length in bytes.
        actual: u64,
    },

    /// An image whose size differs from the one it must have.
    #[error(
        "{}: image is {}x{} but {expected_width}x{expected_height} was expected",
        .path.display(), .found_width, .found_height
    )]
    SizeMismatch {
        /// The file.
        path: PathBuf,
        /// The width it must have, in pixels.
        expected_width: usize,
        /// The height it must have, in pixels.
        expected_height: usize,
        /// Its width, in pixels.
        found_width: usize,
        /// Its height, in pixels.
        found_height: usize,
    },

    /// A header value (size, scale, tag) that is not finite or out of its range.
    #[error("{}: bad header value: {what}", .path.display())]
    NonFiniteHeader {
        /// The file.
        path: PathBuf,
        /// The value and what is wrong with it.
        what: String,
    },

    /// A valid file of a kind this crate does not read (data type, layout, channel set…).
    #[error("{}: unsupported: {reason}", .path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// What it holds that is not read.
        reason: String,
    },

    /// `sequence.json` (or another JSON file) does not parse or does not match its schema.
    #[error("{}: invalid JSON: {error}", .path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde_json reports.
        error: serde_json::Error,
    },

    /// A decoder of another crate (PNG, JPEG, EXR) rejected the file.
    #[error("{}: cannot decode: {reason}", .path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The decoder's message.
        reason: String,
    },

    /// The content parses but breaks a rule (duplicate frame names, a non-rigid pose…).
    #[error("{}: {reason}", .path.display())]
    Invalid {
        /// The file or folder.
        path: PathBuf,
        /// The rule it breaks.
        reason: String,
    },
}

impl DataError {
    /// [`DataError::Io`] about `path`.
    pub fn io(path: impl AsRef<Path>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.as_ref().to_path_buf(),
            error,
        }
    }

    /// [`DataError::Invalid`] about `path`.
    pub fn invalid(path: impl AsRef<Path>, reason: impl Into<String>) -> Self {
        Self::Invalid {
            path: path.as_ref().to_path_buf(),
            reason: reason.into(),
        }
    }

    /// [`DataError::Unsupported`] about `path`.
    pub fn unsupported(path: impl AsRef<Path>, reason: impl Into<String>) -> Self {
        Self::Unsupported {
            path: path.as_ref().to_path_buf(),
            reason: reason.into(),
        }
    }

    /// [`DataError::NonFiniteHeader`] about `path`; `what` names the value and the problem.
    pub fn bad_header(path: impl AsRef<Path>, what: impl Into<String>) -> Self {
        Self::NonFiniteHeader {
            path: path.as_ref().to_path_buf(),
            what: what.into(),
        }
    }

    /// [`DataError::Decode`] about `path`, with the decoder's message.
    pub fn decode(path: impl AsRef<Path>, reason: impl std::fmt::Display) -> Self {
        Self::Decode {
            path: path.as_ref().to_path_buf(),
            reason: reason.to_string(),
        }
    }

    /// [`DataError::Truncated`]: `path` has `actual` bytes of the `needed`.
    pub fn truncated(path: impl AsRef<Path>, needed: u64, actual: u64) -> Self {
        Self::Truncated {
            path: path.as_ref().to_path_buf(),
            needed,
            actual,
        }
    }

    /// [`DataError::SizeMismatch`]; sizes are (width, height).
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
