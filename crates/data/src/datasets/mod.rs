//! Readers of the data sets people have on disk, in their published layouts: FlyingThings3D,
//! MPI Sintel, ScanNet exports, COLMAP sparse models and dense workspaces, TUM RGB-D folders and
//! trajectories, and native sequence folders (with or without `depth/`); and the alignment of a
//! monocular estimate to sparse points ([`sparse_alignment`]).
//!
//! Every reader implements [`DatasetSequence`]: the same in-memory view a native
//! [`crate::Sequence`] gives (frame names, one image size, pinhole intrinsics, world-to-camera
//! poses in OpenCV axes, z-depth in metres), converted once, when the reader opens or loads a
//! frame. What a reader found (frames, size, missing parts, the decisions it took) is in its
//! [`DatasetSummary`], so a caller can print it before a long job.
//!
//! The estimated depth `d_t` comes from [`estimated::EstimatedDepth`]: the data set's own (the
//! ScanNet sensor, a native `depth/`), a folder of precomputed maps, or the simulator of
//! [`crate::synth::estimator`].

pub mod colmap;
mod colmap_binary;
pub mod colmap_points;
pub mod consistency;
pub mod estimated;
pub mod flyingthings3d;
pub mod native;
pub mod pairs;
mod resample;
pub mod scannet;
pub mod sintel;
pub mod sparse_alignment;
mod text;
pub mod tum;
pub mod write;

use crate::error::DataError;
use std::path::Path;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// One loaded frame of a data set, in our conventions.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetFrame {
    /// 8-bit RGB at the sequence's size.
    pub rgb: Image<u8>,
    /// Ground-truth z-depth in metres (0 = invalid), where the data set has it.
    pub gt: Option<DepthMap>,
    /// The data set's own estimated depth (ScanNet's sensor, a native `depth/`), if any.
    pub depth: Option<DepthMap>,
    /// Forward flow to the next frame (2 channels, pixels), where the data set has it.
    pub flow: Option<Image<f32>>,
}

/// What a reader found, to print before a long job.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DatasetSummary {
    /// The data set and scene, e.g. `FlyingThings3D TRAIN/A/0000 (clean, left)`.
    pub description: String,
    /// Number of frames.
    pub frames: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Whether the frames have ground-truth depth.
    pub has_gt: bool,
    /// Whether the data set has its own estimated depth (ScanNet's sensor, a native `depth/`).
    pub has_depth: bool,
    /// Whether the frames have forward flow.
    pub has_flow: bool,
    /// Decisions the reader took (pose convention found, resizing, scale alignment).
    pub notes: Vec<String>,
    /// Things that are missing or were skipped (named files or frames).
    pub warnings: Vec<String>,
    /// Every frame of the data set the reader left out, by name, with why (a data set known to
    /// have gaps: TUM's unmatched timestamps, ScanNet's invalid poses, FlyingThings3D's frames
    /// without an image). Never silent: the summary names each one and a command that converts
    /// the data exits with the warnings status.
    pub dropped: Vec<String>,
}

impl std::fmt::Display for DatasetSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let yes_no = |b: bool| if b { "yes" } else { "no" };
        writeln!(f, "{}", self.description)?;
        writeln!(
            f,
            "  {} frames of {}x{}; ground truth: {}, own depth: {}, flow: {}",
            self.frames,
            self.width,
            self.height,
            yes_no(self.has_gt),
            yes_no(self.has_depth),
            yes_no(self.has_flow)
        )?;
        for note in &self.notes {
            writeln!(f, "  note: {note}")?;
        }
        for warning in &self.warnings {
            writeln!(f, "  warning: {warning}")?;
        }
        if !self.dropped.is_empty() {
            writeln!(
                f,
                "  warning: {} frame(s) left out: {}",
                self.dropped.len(),
                self.dropped.join(", ")
            )?;
        }
        Ok(())
    }
}

/// One frame of a [`DatasetReader`]: its name, its pose, and the reader's own files for it.
#[derive(Clone, Debug)]
pub struct ReaderFrame<F> {
    /// The frame's name: the data set's own file stem, safe as a native frame name.
    pub name: String,
    /// World-to-camera, OpenCV axes, metres.
    pub pose: Pose,
    /// Where the frame's data lies, as this reader needs it.
    pub files: F,
}

/// What every reader knows once it has opened a sequence, before reading any frame.
#[derive(Clone, Debug)]
pub struct ReaderHeader<F> {
    /// What the reader found.
    pub summary: DatasetSummary,
    /// `(width, height)` of every frame.
    pub size: (usize, usize),
    /// The camera of every frame.
    pub intrinsics: Intrinsics,
    /// The frames, in order.
    pub frames: Vec<ReaderFrame<F>>,
}

/// A data set reader in the readers' shared shape: a [`ReaderHeader`] and a way to load a frame.
/// Every one is a [`DatasetSequence`], its accessors read from the header.
pub trait DatasetReader: Send + Sync {
    /// The reader's files of one frame.
    type Files: Send + Sync;
    /// The reader's header.
    fn header(&self) -> &ReaderHeader<Self::Files>;
    /// Loads frame `index`; errors name the file.
    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError>;
    /// See [`DatasetSequence::observed_points`].
    fn observed_points(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        None
    }
}

impl<R: DatasetReader> DatasetSequence for R {
    fn summary(&self) -> &DatasetSummary {
        &self.header().summary
    }
    fn frame_count(&self) -> usize {
        self.header().frames.len()
    }
    fn size(&self) -> (usize, usize) {
        self.header().size
    }
    fn intrinsics(&self) -> Intrinsics {
        self.header().intrinsics
    }
    fn frame_name(&self, index: usize) -> &str {
        &self.header().frames[index].name
    }
    fn pose(&self, index: usize) -> Pose {
        self.header().frames[index].pose
    }
    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        DatasetReader::read_frame(self, index)
    }
    fn observed_points(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        DatasetReader::observed_points(self)
    }
}

/// A sequence of a data set, read lazily frame by frame.
pub trait DatasetSequence: Send + Sync {
    /// What the reader found.
    fn summary(&self) -> &DatasetSummary;
    /// Number of frames.
    fn frame_count(&self) -> usize;
    /// `(width, height)` of every frame.
    fn size(&self) -> (usize, usize);
    /// The pinhole camera of every frame, in pixels.
    fn intrinsics(&self) -> Intrinsics;
    /// The frame's name: the data set's own file stem, safe as a native frame name.
    fn frame_name(&self, index: usize) -> &str;
    /// World-to-camera, OpenCV axes, metres.
    fn pose(&self, index: usize) -> Pose;
    /// Loads frame `index`; errors name the file.
    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError>;

    /// Whether the frames have ground-truth depth ([`DatasetSummary::has_gt`]).
    fn has_gt(&self) -> bool {
        self.summary().has_gt
    }

    /// Per frame, the world positions of the sparse points its image observes, where the data
    /// set has them (a COLMAP model's `points3D` tracks); see [`sparse_alignment`].
    fn observed_points(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        None
    }
}

/// Fails with an error naming `path` unless it is a folder.
pub(crate) fn require_dir(path: &Path, what: &str) -> Result<(), DataError> {
    if path.is_dir() {
        Ok(())
    } else {
        Err(DataError::invalid(
            path,
            format!("{what} folder is missing (not a directory)"),
        ))
    }
}

/// Fails with an error naming `path` unless `image` is `expected` in size.
pub(crate) fn check_size<T>(
    path: &Path,
    image: Image<T>,
    expected: (usize, usize),
) -> Result<Image<T>, DataError> {
    if image.size() != expected {
        return Err(DataError::size_mismatch(path, expected, image.size()));
    }
    Ok(image)
}

/// Error for a file a frame needs that is not there as a regular file: absent ("is missing"),
/// or something else under its name (a folder, a FIFO, a link to `/dev/zero`), said as such
/// so nobody goes looking for a file that is in plain sight.
pub(crate) fn missing_file(path: &Path, what: &str) -> DataError {
    let reason = match std::fs::symlink_metadata(path) {
        Err(_) => format!("{what} is missing"),
        Ok(_) => match crate::formats::regular_file_length(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                format!("{what} is a link to nothing (dangling symbolic link)")
            }
            Err(e) => format!("{what} {e}"),
            Ok(_) => format!("{what} is unreadable"),
        },
    };
    DataError::io(
        path,
        std::io::Error::new(std::io::ErrorKind::NotFound, reason),
    )
}

/// [`missing_file`] unless `path` is a regular file.
pub(crate) fn require_file(path: &Path, what: &str) -> Result<(), DataError> {
    if path.is_file() {
        Ok(())
    } else {
        Err(missing_file(path, what))
    }
}
