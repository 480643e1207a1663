//! Byte-level helpers shared by the binary formats: whole-file reads and writes with the path in
//! every error, a cursor that turns running past the end into [`DataError::Truncated`], and the
//! one way tcod replaces a file ([`StagedFile`]).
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

/// A file written under a temporary name beside its final path and renamed into place once
/// complete, so a reader (or a later run) sees the old file or the whole new one, never half of
/// one: write to [`StagedFile::path`], then [`StagedFile::commit`]. Dropped uncommitted, the
/// temporary file is removed.
///
/// The temporary name is `.PID.partial.NAME`: hidden, unique to the process (two writers of one
/// file do not write into each other's temporary), ending in the final name so that writers
/// which choose a format by extension pick the same one, and cut to the 255-byte name limit
/// of common filesystems.
#[derive(Debug)]
pub struct StagedFile {
    target: PathBuf,
    temporary: PathBuf,
    committed: bool,
}

use super::lock::MAX_NAME_BYTES;

impl StagedFile {
    /// Stages a write of `target` (nothing is created yet).
    pub fn new(target: &Path) -> Self {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let prefix = format!(".{}.partial", std::process::id());
        let room = MAX_NAME_BYTES - prefix.len() - 1;
        let temporary_name = if name.len() <= room {
            format!("{prefix}.{name}")
        } else {
            // Keep the extension, which is what format-by-extension writers read, and shorten
            // the rest with a hash of the whole name, so two long names stay two temporaries.
            let extension = target
                .extension()
                .map(|e| format!(".{}", e.to_string_lossy()))
                .filter(|e| e.len() + 32 <= room)
                .unwrap_or_default();
            let stem = &name[..name.len() - extension.len()];
            let short = super::lock::fitted(stem, room - extension.len());
            format!("{prefix}.{short}{extension}")
        };
        Self {
            target: target.to_path_buf(),
            temporary: target.with_file_name(temporary_name),
            committed: false,
        }
    }

    /// Where to write the contents.
    pub fn path(&self) -> &Path {
        &self.temporary
    }

    /// The final path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes the temporary file to disk, renames it over the target and flushes the folder,
    /// so the new name survives a power cut. Errors name the file they concern.
    pub fn commit(mut self) -> Result<(), (PathBuf, std::io::Error)> {
        std::fs::File::open(&self.temporary)
            .and_then(|file| file.sync_all())
            .map_err(|e| (self.temporary.clone(), e))?;
        std::fs::rename(&self.temporary, &self.target).map_err(|e| (self.target.clone(), e))?;
        self.committed = true;
        sync_folder_of(&self.target);
        Ok(())
    }
}

impl Drop for StagedFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temporary);
        }
    }
}

/// Flushes the folder holding `path` (its entries, i.e. a rename into it). Best effort: not
/// every platform can open a folder for this.
fn sync_folder_of(path: &Path) {
    let folder = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    if let Ok(folder) = std::fs::File::open(folder) {
        let _ = folder.sync_all();
    }
}

/// Writes `bytes` to `path` through a [`StagedFile`].
pub fn write_staged(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let staged = StagedFile::new(path);
    std::fs::write(staged.path(), bytes).map_err(|e| DataError::io(staged.path(), e))?;
    staged.commit().map_err(|(path, e)| DataError::io(&path, e))
}

/// Byte order of multi-byte values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_committed_file_replaces_the_old_one_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frame.json");
        std::fs::write(&path, "old").unwrap();
        write_staged(&path, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "only the target remains");
    }

    #[test]
    fn an_uncommitted_file_is_removed_and_the_old_one_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("curves.png");
        std::fs::write(&path, "old").unwrap();
        let staged = StagedFile::new(&path);
        std::fs::write(staged.path(), "half").unwrap();
        assert!(staged.path().exists());
        let temporary = staged.path().to_path_buf();
        drop(staged);
        assert!(!temporary.exists());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    }

    #[test]
    fn temporary_names_are_hidden_keep_the_extension_and_fit_the_name_limit() {
        let short = StagedFile::new(Path::new("run/curves.png"));
        let name = short
            .path()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert!(
            name.starts_with('.') && name.ends_with(".curves.png"),
            "{name}"
        );
        assert_eq!(short.path().parent(), Some(Path::new("run")));
        let long_name = format!("{}.safetensors", "x".repeat(240));
        let long = StagedFile::new(&Path::new("final").join(&long_name));
        let name = long
            .path()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert!(
            name.len() <= MAX_NAME_BYTES && name.ends_with(".safetensors"),
            "{name}"
        );
        assert_ne!(long.path(), long.target());
        let other =
            StagedFile::new(&Path::new("final").join(format!("{}.safetensors", "y".repeat(240))));
        assert_ne!(other.path(), long.path(), "two long names, two temporaries");
    }
}
