//! Reading COLMAP's binary model files (`cameras.bin`, `images.bin`, `points3D.bin`): the whole
//! file, then a little-endian cursor whose every count is checked against the bytes left.

use std::path::Path;

use crate::error::DataError;
use crate::formats::{read_bounded, MAX_DATA_FILE_BYTES};

/// Little-endian reader of the binary model files.
pub(super) struct Binary<'a> {
    pub(super) path: &'a Path,
    pub(super) bytes: &'a [u8],
    pub(super) at: usize,
}

impl<'a> Binary<'a> {
    pub(super) fn take(&mut self, n: usize) -> Result<&'a [u8], DataError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                DataError::truncated(self.path, (self.at + n) as u64, self.bytes.len() as u64)
            })?;
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }
    pub(super) fn u32(&mut self) -> Result<u32, DataError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    pub(super) fn u64(&mut self) -> Result<u64, DataError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    pub(super) fn f64(&mut self) -> Result<f64, DataError> {
        Ok(f64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    /// A count, bounded by what the remaining bytes could hold (`item` bytes each).
    pub(super) fn count(&mut self, item: usize) -> Result<usize, DataError> {
        let n = self.u64()?;
        let remaining = (self.bytes.len() - self.at) as u64;
        if n.saturating_mul(item as u64) > remaining {
            return Err(DataError::truncated(
                self.path,
                self.at as u64 + n.saturating_mul(item as u64),
                self.bytes.len() as u64,
            ));
        }
        Ok(n as usize)
    }
}

/// The bytes of a model file, bounded as every data file is.
pub(super) fn read_file(path: &Path) -> Result<Vec<u8>, DataError> {
    read_bounded(path, MAX_DATA_FILE_BYTES).map_err(|e| DataError::io(path, e))
}
