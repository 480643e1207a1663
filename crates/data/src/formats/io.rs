//! Byte-level helpers shared by the binary formats: whole-file reads and writes with the path in
//! every error, and a cursor that turns running past the end into [`DataError::Truncated`].
//!
//! Readers load the whole file first and compare every size a header claims with the bytes that
//! are really there before allocating anything of that size.

use crate::error::DataError;
use std::path::{Path, PathBuf};

/// The most bytes a frame or other data file may have (4 GiB): far beyond any real frame, but
/// a bound, so a sparse or endless file cannot exhaust memory.
pub const MAX_DATA_FILE_BYTES: u64 = 4 << 30;
/// The most bytes a metadata file (JSON, TOML) may have.
pub const MAX_TEXT_FILE_BYTES: u64 = 256 << 20;

/// The bytes of a frame or data file, through [`read_bounded`].
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, DataError> {
    read_bounded(path, MAX_DATA_FILE_BYTES).map_err(|e| DataError::io(path, e))
}

/// The whole file at `path`, refused before reading when it is not a regular file (a FIFO
/// would block forever, `/dev/zero` never ends, a directory is no file) or holds more than
/// `limit` bytes. The read itself is capped too, in case the file grows meanwhile. Errors are
/// plain I/O errors (kind `InvalidInput` for the refusals) so every crate wraps them with the
/// path in its own error type.
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Error, ErrorKind, Read};
    let length = regular_file_length(path)?;
    let too_large = |size: u64| {
        Error::new(
            ErrorKind::InvalidInput,
            format!("holds {size} bytes, more than the {limit} bytes accepted for this file"),
        )
    };
    if length > limit {
        return Err(too_large(length));
    }
    let file = std::fs::File::open(path)?;
    let mut bytes = Vec::with_capacity(length as usize);
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// The length of `path`, or an error when it is not a regular file (checked without opening
/// it: opening a FIFO blocks).
pub fn regular_file_length(path: &Path) -> std::io::Result<u64> {
    use std::io::{Error, ErrorKind};
    let metadata = std::fs::metadata(path)?;
    let kind = metadata.file_type();
    if !kind.is_file() {
        let what = if kind.is_dir() {
            "a directory"
        } else if is_fifo(&kind) {
            "a FIFO (named pipe)"
        } else {
            "a device or other special file"
        };
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("is {what}, not a regular file"),
        ));
    }
    Ok(metadata.len())
}

/// [`read_bounded`] for UTF-8 text (JSON, TOML).
pub fn read_text_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "is not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

#[cfg(unix)]
fn is_fifo(kind: &std::fs::FileType) -> bool {
    std::os::unix::fs::FileTypeExt::is_fifo(kind)
}

#[cfg(not(unix))]
fn is_fifo(_: &std::fs::FileType) -> bool {
    false
}

/// Writes `bytes` to `path`, replacing what was there.
pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    std::fs::write(path, bytes).map_err(|e| DataError::io(path, e))
}

/// Byte order of multi-byte values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

/// A read cursor over a file's bytes.
pub(crate) struct Cursor<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    position: usize,
}

impl<'a> Cursor<'a> {
    pub fn new(path: &'a Path, bytes: &'a [u8]) -> Self {
        Self {
            path,
            bytes,
            position: 0,
        }
    }

    pub fn path_buf(&self) -> PathBuf {
        self.path.to_path_buf()
    }

    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.position
    }

    /// Fails with `Truncated` unless `count` more bytes are there (the message counts from the
    /// start of the file).
    pub fn require(&self, count: u64) -> Result<(), DataError> {
        let needed = (self.position as u64).saturating_add(count);
        if needed > self.bytes.len() as u64 {
            return Err(DataError::truncated(
                self.path,
                needed,
                self.bytes.len() as u64,
            ));
        }
        Ok(())
    }

    pub fn take(&mut self, count: usize) -> Result<&'a [u8], DataError> {
        self.require(count as u64)?;
        let slice = &self.bytes[self.position..self.position + count];
        self.position += count;
        Ok(slice)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], DataError> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    pub fn f32(&mut self, endian: Endian) -> Result<f32, DataError> {
        let b = self.array::<4>()?;
        Ok(match endian {
            Endian::Little => f32::from_le_bytes(b),
            Endian::Big => f32::from_be_bytes(b),
        })
    }

    pub fn f64_le(&mut self) -> Result<f64, DataError> {
        Ok(f64::from_le_bytes(self.array::<8>()?))
    }

    pub fn i32_le(&mut self) -> Result<i32, DataError> {
        Ok(i32::from_le_bytes(self.array::<4>()?))
    }

    /// `count` f32 values; checks the length before allocating.
    pub fn f32_vec(&mut self, count: usize, endian: Endian) -> Result<Vec<f32>, DataError> {
        let byte_count = count
            .checked_mul(4)
            .ok_or_else(|| DataError::truncated(self.path, u64::MAX, self.bytes.len() as u64))?;
        let bytes = self.take(byte_count)?;
        Ok(bytes
            .chunks_exact(4)
            .map(|b| {
                let b = [b[0], b[1], b[2], b[3]];
                match endian {
                    Endian::Little => f32::from_le_bytes(b),
                    Endian::Big => f32::from_be_bytes(b),
                }
            })
            .collect())
    }

    /// Fails with `Invalid` when bytes are left over after the data a header announced.
    pub fn expect_end(&self) -> Result<(), DataError> {
        match self.remaining() {
            0 => Ok(()),
            extra => Err(DataError::invalid(
                self.path,
                format!("{extra} unexpected bytes after the data the header announces"),
            )),
        }
    }
}

/// Appends f32 values in little-endian order.
pub(crate) fn push_f32_le(out: &mut Vec<u8>, values: &[f32]) {
    out.reserve(values.len() * 4);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Width × height × channels as a sample count, or `None` if it overflows.
pub(crate) fn sample_count(width: usize, height: usize, channels: usize) -> Option<usize> {
    width.checked_mul(height)?.checked_mul(channels)
}
