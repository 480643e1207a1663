//! Byte-level helpers shared by the binary formats: whole-file reads and writes with the path in
//! every error, and a cursor that turns running past the end into [`DataError::Truncated`].
//!
//! Readers load the whole file first and compare every size a header claims with the bytes that
//! are really there before allocating anything of that size.

use crate::error::DataError;
use std::path::{Path, PathBuf};

/// The bytes of a file.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, DataError> {
    std::fs::read(path).map_err(|e| DataError::io(path, e))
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
