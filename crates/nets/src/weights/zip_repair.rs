//! A workaround for PyTorch zips that the zip crate under burn-store's reader misreads.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::NetError;
use crate::weights::Checkpoint;

/// `read`, retried on a repaired copy when a PyTorch zip fails in a known way.
///
/// PyTorch writes a ZIP64 end record and locator (76 bytes) between the central directory and
/// the plain end record even when nothing needs ZIP64. The zip crate under burn-store's reader
/// then locates the directory at `end − directory size`, 76 bytes too far; when the first
/// directory entry is exactly 76 bytes long (a 30-byte name such as
/// `vgg16_features_random/data.pkl`) a header sits there and it reads a shifted directory. A
/// copy without the redundant ZIP64 records (only when the plain end record holds every value
/// unsaturated, so nothing is lost) reads correctly. The copy lives in the temp folder only
/// while it is read; the original is never modified.
pub(crate) fn read_or_repair(
    path: &Path,
    read: impl Fn(&Path) -> Result<Checkpoint, NetError>,
) -> Result<Checkpoint, NetError> {
    let error = match read(path) {
        Ok(checkpoint) => return Ok(checkpoint),
        Err(error @ NetError::Format { .. }) => error,
        Err(error) => return Err(error),
    };
    let Ok(Some(repaired)) = copy_without_zip64_end(path) else {
        return Err(error);
    };
    let result = read(&repaired);
    let _ = std::fs::remove_file(&repaired);
    // Errors name the user's file, not the temporary copy.
    result.map_err(|_| error)
}

/// Writes `path` without its redundant ZIP64 end records to a temporary file, or `None` when
/// the archive does not have exactly that layout.
fn copy_without_zip64_end(path: &Path) -> std::io::Result<Option<PathBuf>> {
    const END_SIZE: u64 = 22;
    const ZIP64_RECORDS: u64 = 56 + 20;
    let mut file = File::open(path)?;
    let length = file.metadata()?.len();
    if length < END_SIZE + ZIP64_RECORDS {
        return Ok(None);
    }
    let end_offset = length - END_SIZE;
    let mut end = [0u8; END_SIZE as usize];
    file.seek(SeekFrom::Start(end_offset))?;
    file.read_exact(&mut end)?;
    let u16_at = |bytes: &[u8], at: usize| u16::from_le_bytes([bytes[at], bytes[at + 1]]);
    let u32_at = |bytes: &[u8], at: usize| {
        u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]])
    };
    let entries = u16_at(&end, 10);
    let (directory_size, directory_offset) = (u32_at(&end, 12), u32_at(&end, 16));
    let plain_end_is_complete = &end[..4] == b"PK\x05\x06"
        && u16_at(&end, 20) == 0
        && entries != u16::MAX
        && directory_size != u32::MAX
        && directory_offset != u32::MAX;
    let directory_end = u64::from(directory_offset) + u64::from(directory_size);
    if !plain_end_is_complete || directory_end + ZIP64_RECORDS != end_offset {
        return Ok(None);
    }
    let mut records = [0u8; ZIP64_RECORDS as usize];
    file.seek(SeekFrom::Start(directory_end))?;
    file.read_exact(&mut records)?;
    if &records[..4] != b"PK\x06\x06" || &records[56..60] != b"PK\x06\x07" {
        return Ok(None);
    }

    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let copy =
        std::env::temp_dir().join(format!("tcod-repaired-{}-{stamp}.pt", std::process::id()));
    let written = (|| {
        let mut out = File::create(&copy)?;
        file.seek(SeekFrom::Start(0))?;
        std::io::copy(&mut (&mut file).take(directory_end), &mut out)?;
        out.write_all(&end)?;
        out.flush()
    })();
    match written {
        Ok(()) => Ok(Some(copy)),
        Err(error) => {
            let _ = std::fs::remove_file(&copy);
            Err(error)
        }
    }
}
