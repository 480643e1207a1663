//! File formats, one per module, each with a reader and a writer.
//!
//! Image-like data comes back as [`tcod_geometry::Image`]: depth, disparity and flow as
//! `Image<f32>` (1 or 2 channels), colour as `Image<f32>` in [0, 1] with 3 channels (or raw
//! `Image<u8>`), masks as one-channel `Image<u8>`. Every reader returns a [`DataError`] that
//! names the file, and checks the sizes a header claims against the file before allocating.

pub mod colmap_array;
pub mod exr;
pub mod flo;
mod io;
pub mod lock;
pub mod npy;
pub mod pfm;
pub mod ply;
pub mod png16;
mod raster;
pub mod rgb;
pub mod sintel;

pub use io::{
    read_bounded, read_text_bounded, regular_file_length, write_staged, Endian, StagedFile,
    MAX_DATA_FILE_BYTES, MAX_TEXT_FILE_BYTES,
};
pub use lock::{remove_stale_staging, staging_name, LockError, OutputLock};

use crate::error::DataError;
use std::path::Path;
use tcod_geometry::DepthMap;

/// The depth encodings of native sequences (docs/method.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DepthFormat {
    /// OpenEXR, one float channel `Z` (see [`exr`]).
    Exr,
    /// NumPy float32 H×W (see [`npy`]).
    Npy,
    /// 16-bit PNG in millimetres (see [`png16`]).
    Png16,
}

impl DepthFormat {
    /// Every depth format.
    pub const ALL: [DepthFormat; 3] = [DepthFormat::Exr, DepthFormat::Npy, DepthFormat::Png16];

    /// The file extension, without the dot: `exr`, `npy` or `png`.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Exr => "exr",
            Self::Npy => "npy",
            Self::Png16 => "png",
        }
    }

    /// The format of an extension (case-insensitive, without the dot).
    pub fn from_extension(extension: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|f| f.extension().eq_ignore_ascii_case(extension))
    }

    /// The format a file name asks for.
    pub fn from_path(path: &Path) -> Result<Self, DataError> {
        path.extension()
            .and_then(|e| e.to_str())
            .and_then(Self::from_extension)
            .ok_or_else(|| DataError::unsupported(path, "depth files end in .exr, .npy or .png"))
    }

    /// Reads a one-channel depth map in metres.
    pub fn read(self, path: &Path) -> Result<DepthMap, DataError> {
        match self {
            Self::Exr => exr::read_exr(path),
            Self::Npy => npy::read_npy(path),
            Self::Png16 => png16::read_png16_depth(path),
        }
    }

    /// Writes a one-channel depth map in metres.
    pub fn write(self, path: &Path, depth: &DepthMap) -> Result<(), DataError> {
        match self {
            Self::Exr => exr::write_exr(path, depth),
            Self::Npy => npy::write_npy(path, depth),
            Self::Png16 => png16::write_png16_depth(path, depth),
        }
    }
}

impl std::fmt::Display for DepthFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.extension())
    }
}

/// Reads a depth map, in the format its extension names.
pub fn read_depth(path: impl AsRef<Path>) -> Result<DepthMap, DataError> {
    let path = path.as_ref();
    DepthFormat::from_path(path)?.read(path)
}

/// Writes a depth map, in the format its extension names.
pub fn write_depth(path: impl AsRef<Path>, depth: &DepthMap) -> Result<(), DataError> {
    let path = path.as_ref();
    DepthFormat::from_path(path)?.write(path, depth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extensions_dispatch_to_their_format() {
        assert_eq!(DepthFormat::from_extension("NPY"), Some(DepthFormat::Npy));
        assert_eq!(DepthFormat::from_extension("png"), Some(DepthFormat::Png16));
        assert_eq!(DepthFormat::from_extension("pfm"), None);
        let dir = tempfile::tempdir().unwrap();
        let depth = tcod_geometry::Image::from_fn(6, 5, 1, |x, y, _| (1 + x + 10 * y) as f32 / 8.0);
        for format in DepthFormat::ALL {
            let path = dir.path().join(format!("d.{}", format.extension()));
            write_depth(&path, &depth).unwrap();
            assert_eq!(read_depth(&path).unwrap(), depth, "{format}");
        }
        // The dispatch really picks the format: npy bytes under a .png name do not decode.
        std::fs::copy(dir.path().join("d.npy"), dir.path().join("x.png")).unwrap();
        assert!(matches!(
            read_depth(dir.path().join("x.png")),
            Err(DataError::BadMagic { .. })
        ));
        assert!(matches!(
            read_depth(dir.path().join("d.tiff")),
            Err(DataError::Unsupported { .. })
        ));
    }
}
