//! Native sequences (docs/method.md §4): what `tcod` reads and writes for custom, synthetic and Blender data.
//!
//! ```text
//! SEQ/sequence.json         {"format": "tcod-sequence/1", "width": W, "height": H,
//!                            "intrinsics": {"fx", "fy", "cx", "cy"},
//!                            "frames": [{"name": "000000", "world_to_camera": [16 numbers, row-major]}, …]}
//! SEQ/rgb/<name>.png        8-bit RGB
//! SEQ/depth/<name>.EXT      estimated (input) depth, metres; 0 or non-finite = invalid
//! SEQ/gt/<name>.EXT         optional ground-truth depth
//!                           (depth/ may be absent when gt/ exists: renders whose estimated
//!                           depth is made later, e.g. by the simulator at training time)
//! SEQ/flow/<name>.flo       optional forward optical flow t→t+1 (none for the last frame)
//! SEQ/dynamic/<name>.png    optional mask of moving objects (non-zero = moving)
//! ```
//! `EXT` is one of [`DepthFormat`]'s extensions, found by looking at the first frame's files.
//!
//! [`Sequence::open`] reads and validates `sequence.json` only (frame names unique, non-empty
//! and safe as file names; poses finite, invertible and rigid, with a bottom row within 1e-9 of
//! `[0, 0, 0, 1]`; intrinsics valid) and notes which
//! optional folders exist. Frames are loaded lazily, one file per call, and every image is
//! checked against the size `sequence.json` gives. Frame indices out of range panic, like slice
//! indexing; everything that depends on the files is a [`DataError`].

use crate::error::DataError;
use crate::formats::flo::{read_flo, write_flo};
use crate::formats::rgb::{
    image_dimensions, read_mask, read_rgb, read_rgb8, write_mask, write_rgb,
};
use crate::formats::{write_staged, DepthFormat};
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// The `format` value of `sequence.json`.
pub const SEQUENCE_FORMAT: &str = "tcod-sequence/1";
/// The metadata file inside a sequence folder.
pub const SEQUENCE_FILE: &str = "sequence.json";
/// The colour folder: `rgb/<name>.png`.
pub const RGB_DIR: &str = "rgb";
/// The input depth folder: `depth/<name>.EXT`.
pub const DEPTH_DIR: &str = "depth";
/// The optional ground-truth depth folder: `gt/<name>.EXT`.
pub const GT_DIR: &str = "gt";
/// The optional forward flow folder: `flow/<name>.flo`.
pub const FLOW_DIR: &str = "flow";
/// The optional moving-object mask folder: `dynamic/<name>.png`.
pub const DYNAMIC_DIR: &str = "dynamic";

/// The contents of `sequence.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceMeta {
    /// The format tag; [`SequenceMeta::validate`] accepts only [`SEQUENCE_FORMAT`].
    pub format: String,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Pinhole intrinsics in pixels, shared by every frame.
    pub intrinsics: Intrinsics,
    /// The frames, in order.
    pub frames: Vec<FrameMeta>,
}

/// One frame of `sequence.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMeta {
    /// The frame's name, the stem of its files (see [`check_frame_name`]).
    pub name: String,
    /// The 4×4 world-to-camera matrix, row-major, OpenCV axes.
    pub world_to_camera: [f64; 16],
}

impl SequenceMeta {
    /// Checks every rule of the format; returns the poses. `path` names the JSON file in errors.
    pub fn validate(&self, path: &Path) -> Result<Vec<Pose>, DataError> {
        if self.format != SEQUENCE_FORMAT {
            return Err(DataError::unsupported(
                path,
                format!(
                    "sequence format {:?}; this build reads {SEQUENCE_FORMAT:?}",
                    self.format
                ),
            ));
        }
        if self.width == 0 || self.height == 0 {
            return Err(DataError::invalid(
                path,
                format!("image size {}x{} is empty", self.width, self.height),
            ));
        }
        if self.width > MAX_IMAGE_SIDE || self.height > MAX_IMAGE_SIDE {
            return Err(DataError::invalid(
                path,
                format!(
                    "image size {}x{} exceeds {MAX_IMAGE_SIDE} pixels a side",
                    self.width, self.height
                ),
            ));
        }
        self.intrinsics
            .validate_for_image(self.width, self.height)
            .map_err(|e| DataError::invalid(path, e.to_string()))?;
        if self.frames.is_empty() {
            return Err(DataError::invalid(path, "the sequence has no frames"));
        }
        let mut seen = HashSet::new();
        let mut poses = Vec::with_capacity(self.frames.len());
        for (i, frame) in self.frames.iter().enumerate() {
            check_frame_name(&frame.name).map_err(|reason| {
                DataError::invalid(path, format!("frame {i}: name {:?} {reason}", frame.name))
            })?;
            if !seen.insert(frame.name.as_str()) {
                return Err(DataError::invalid(
                    path,
                    format!("frame {i}: duplicate frame name {:?}", frame.name),
                ));
            }
            let pose =
                Pose::from_row_major(&snap_bottom_row(frame.world_to_camera)).map_err(|e| {
                    DataError::invalid(path, format!("frame {i} ({:?}): bad pose: {e}", frame.name))
                })?;
            poses.push(pose);
        }
        Ok(poses)
    }
}

/// How far the bottom row of a stored pose may be from `[0, 0, 0, 1]` and still count as it.
pub const BOTTOM_ROW_TOLERANCE: f64 = 1e-9;

/// Matrices inverted by other tools often end in `1.0000000000000002` or `-1e-17`: such a
/// bottom row, within [`BOTTOM_ROW_TOLERANCE`] of `[0, 0, 0, 1]`, is set to it exactly (the pose
/// checks of `tcod_geometry::Pose` want it exact). Anything farther is left for them to reject.
fn snap_bottom_row(mut m: [f64; 16]) -> [f64; 16] {
    let ideal = [0.0, 0.0, 0.0, 1.0];
    if (0..4).all(|c| (m[12 + c] - ideal[c]).abs() <= BOTTOM_ROW_TOLERANCE) {
        m[12..].copy_from_slice(&ideal);
    }
    m
}

/// Why a frame name cannot name files, or `Ok` when it can: non-empty, at most 200 bytes of
/// ASCII letters, digits, `_`, `-` and `.`, not starting with a dot.
pub fn check_frame_name(name: &str) -> Result<(), &'static str> {
    if name.is_empty() {
        return Err("is empty");
    }
    if name.len() > 200 {
        return Err("is longer than 200 bytes");
    }
    if name.starts_with('.') {
        return Err("starts with a dot");
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.'))
    {
        return Err("may only hold ASCII letters, digits, '_', '-' and '.'");
    }
    Ok(())
}

/// The largest image side a sequence may declare (the frame readers refuse larger files too).
pub const MAX_IMAGE_SIDE: usize = 65_536;

/// An opened native sequence; frames load on demand.
#[derive(Clone, Debug)]
pub struct Sequence {
    dir: PathBuf,
    meta: SequenceMeta,
    poses: Vec<Pose>,
    depth_format: DepthFormat,
    has_depth: bool,
    gt_format: Option<DepthFormat>,
    has_flow: bool,
    has_dynamic: bool,
}

impl Sequence {
    /// Opens and validates a sequence folder.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DataError> {
        let dir = dir.as_ref().to_path_buf();
        let json_path = dir.join(SEQUENCE_FILE);
        let text =
            crate::formats::read_text_bounded(&json_path, crate::formats::MAX_TEXT_FILE_BYTES)
                .map_err(|e| DataError::io(&json_path, e))?;
        let meta: SequenceMeta = serde_json::from_str(&text).map_err(|error| DataError::Json {
            path: json_path.clone(),
            error,
        })?;
        let poses = meta.validate(&json_path)?;
        let rgb_dir = dir.join(RGB_DIR);
        if !rgb_dir.is_dir() {
            return Err(DataError::invalid(&rgb_dir, "required folder is missing"));
        }
        let first = &meta.frames[0].name;
        let gt_dir = dir.join(GT_DIR);
        let gt_format = if gt_dir.is_dir() {
            Some(detect_depth_format(&gt_dir, first)?)
        } else {
            None
        };
        let depth_dir = dir.join(DEPTH_DIR);
        let has_depth = depth_dir.is_dir();
        let depth_format = match (has_depth, gt_format) {
            (true, _) => detect_depth_format(&depth_dir, first)?,
            (false, Some(gt_format)) => gt_format,
            (false, None) => {
                return Err(DataError::invalid(
                    &depth_dir,
                    "required folder is missing (a sequence needs depth/, gt/ or both)",
                ))
            }
        };
        Ok(Self {
            has_depth,
            has_flow: dir.join(FLOW_DIR).is_dir(),
            has_dynamic: dir.join(DYNAMIC_DIR).is_dir(),
            dir,
            meta,
            poses,
            depth_format,
            gt_format,
        })
    }

    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The contents of `sequence.json`.
    pub fn meta(&self) -> &SequenceMeta {
        &self.meta
    }

    /// Number of frames.
    pub fn frame_count(&self) -> usize {
        self.meta.frames.len()
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.meta.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.meta.height
    }

    /// `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.meta.width, self.meta.height)
    }

    /// Pinhole intrinsics in pixels, shared by every frame.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.meta.intrinsics
    }

    /// The name of frame `i`, the stem of its files.
    pub fn frame_name(&self, i: usize) -> &str {
        &self.meta.frames[i].name
    }

    /// The world-to-camera pose of frame `i`.
    pub fn pose(&self, i: usize) -> &Pose {
        &self.poses[i]
    }

    /// The world-to-camera pose of every frame, in order.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// The format of the input depth files (of `gt/` when the sequence has no `depth/`).
    pub fn depth_format(&self) -> DepthFormat {
        self.depth_format
    }

    /// The format of the ground-truth depth files, when there are any.
    pub fn gt_format(&self) -> Option<DepthFormat> {
        self.gt_format
    }

    /// Whether the sequence has estimated depth (`depth/`); without it only `gt/` holds depth.
    pub fn has_depth(&self) -> bool {
        self.has_depth
    }

    /// Whether the sequence has ground-truth depth (`gt/`).
    pub fn has_gt(&self) -> bool {
        self.gt_format.is_some()
    }

    /// Whether the sequence has forward flow (`flow/`).
    pub fn has_flow(&self) -> bool {
        self.has_flow
    }

    /// Whether the sequence has moving-object masks (`dynamic/`).
    pub fn has_dynamic(&self) -> bool {
        self.has_dynamic
    }

    fn file(&self, folder: &str, i: usize, extension: &str) -> PathBuf {
        self.dir
            .join(folder)
            .join(format!("{}.{extension}", self.frame_name(i)))
    }

    /// `rgb/<name>.png` of frame `i`.
    pub fn rgb_path(&self, i: usize) -> PathBuf {
        self.file(RGB_DIR, i, "png")
    }

    /// `depth/<name>.EXT` of frame `i`.
    pub fn depth_path(&self, i: usize) -> PathBuf {
        self.file(DEPTH_DIR, i, self.depth_format.extension())
    }

    /// `gt/<name>.EXT` of frame `i`, or `None` without `gt/`.
    pub fn gt_path(&self, i: usize) -> Option<PathBuf> {
        self.gt_format
            .map(|format| self.file(GT_DIR, i, format.extension()))
    }

    /// `flow/<name>.flo` of frame `i`, or `None` without `flow/` (the last frame's may not exist).
    pub fn flow_path(&self, i: usize) -> Option<PathBuf> {
        self.has_flow.then(|| self.file(FLOW_DIR, i, "flo"))
    }

    /// `dynamic/<name>.png` of frame `i`, or `None` without `dynamic/`.
    pub fn dynamic_path(&self, i: usize) -> Option<PathBuf> {
        self.has_dynamic.then(|| self.file(DYNAMIC_DIR, i, "png"))
    }

    /// Fails with `SizeMismatch` naming the file unless `image` has the sequence's size.
    fn check_size<T>(&self, path: &Path, image: Image<T>) -> Result<Image<T>, DataError> {
        if image.size() != self.size() {
            return Err(DataError::size_mismatch(path, self.size(), image.size()));
        }
        Ok(image)
    }

    /// Colour of frame `i`: 3 channels in [0, 1].
    pub fn read_rgb(&self, i: usize) -> Result<Image<f32>, DataError> {
        let path = self.rgb_path(i);
        self.check_size(&path, read_rgb(&path)?)
    }

    /// Colour of frame `i`: 3 channels of 8 bits.
    pub fn read_rgb8(&self, i: usize) -> Result<Image<u8>, DataError> {
        let path = self.rgb_path(i);
        self.check_size(&path, read_rgb8(&path)?)
    }

    /// Input depth of frame `i`, metres. A sequence without `depth/` has none: an error that
    /// says so (the caller needs an estimator, or the ground truth through [`Self::read_gt`]).
    pub fn read_depth(&self, i: usize) -> Result<DepthMap, DataError> {
        if !self.has_depth {
            return Err(DataError::invalid(
                self.dir.join(DEPTH_DIR),
                "the sequence has no estimated depth (only gt/); make it with an estimator",
            ));
        }
        let path = self.depth_path(i);
        self.check_size(&path, self.depth_format.read(&path)?)
    }

    /// Ground-truth depth of frame `i`, or `None` when the sequence has no `gt/`.
    pub fn read_gt(&self, i: usize) -> Result<Option<DepthMap>, DataError> {
        let (Some(path), Some(format)) = (self.gt_path(i), self.gt_format) else {
            return Ok(None);
        };
        Ok(Some(self.check_size(&path, format.read(&path)?)?))
    }

    /// Forward flow `i → i+1` (2 channels, pixels), or `None` without `flow/` and for the last
    /// frame when its file is absent.
    pub fn read_flow(&self, i: usize) -> Result<Option<Image<f32>>, DataError> {
        let Some(path) = self.flow_path(i) else {
            return Ok(None);
        };
        if i + 1 == self.frame_count() && !path.exists() {
            return Ok(None);
        }
        Ok(Some(self.check_size(&path, read_flo(&path)?)?))
    }

    /// Mask of moving pixels of frame `i` (non-zero = moving), or `None` without `dynamic/`.
    pub fn read_dynamic(&self, i: usize) -> Result<Option<Image<u8>>, DataError> {
        let Some(path) = self.dynamic_path(i) else {
            return Ok(None);
        };
        Ok(Some(self.check_size(&path, read_mask(&path)?)?))
    }

    /// Checks that every file exists and has the size `sequence.json` gives: PNGs by their
    /// header, depth and flow by reading them (frames in parallel). The first problem found in
    /// frame order is returned.
    pub fn verify(&self) -> Result<(), DataError> {
        self.verify_with_progress(&ProgressBar::hidden())
    }

    /// [`Sequence::verify`], advancing `progress` by one per frame.
    pub fn verify_with_progress(&self, progress: &ProgressBar) -> Result<(), DataError> {
        self.verify_files()?;
        let problems: Vec<Result<(), DataError>> = (0..self.frame_count())
            .into_par_iter()
            .map(|i| {
                let result = self.verify_frame(i);
                progress.inc(1);
                result
            })
            .collect();
        problems.into_iter().collect()
    }

    fn verify_frame(&self, i: usize) -> Result<(), DataError> {
        // Colour is decoded in full: a cut PNG has an intact header.
        self.read_rgb8(i)?;
        let mut headers = Vec::new();
        headers.extend(self.dynamic_path(i));
        for path in headers {
            let size = image_dimensions(&path)?;
            if size != self.size() {
                return Err(DataError::size_mismatch(&path, self.size(), size));
            }
        }
        if self.has_depth {
            self.read_depth(i)?;
        }
        self.read_gt(i)?;
        self.read_flow(i)?;
        Ok(())
    }

    /// Checks that every file the sequence needs exists (without reading them).
    pub fn verify_files(&self) -> Result<(), DataError> {
        for i in 0..self.frame_count() {
            let mut needed = vec![self.rgb_path(i)];
            if self.has_depth {
                needed.push(self.depth_path(i));
            }
            needed.extend(self.gt_path(i));
            needed.extend(self.dynamic_path(i));
            if i + 1 < self.frame_count() {
                needed.extend(self.flow_path(i));
            }
            if let Some(missing) = needed.into_iter().find(|p| !p.is_file()) {
                return Err(crate::datasets::missing_file(&missing, "frame file"));
            }
        }
        Ok(())
    }
}

/// The depth format of a folder, from which `<name>.<ext>` of the first frame exists.
fn detect_depth_format(folder: &Path, name: &str) -> Result<DepthFormat, DataError> {
    let found: Vec<DepthFormat> = DepthFormat::ALL
        .into_iter()
        // Any entry under the name counts, so a link to a device is read and refused as
        // such rather than called absent.
        .filter(|f| {
            std::fs::symlink_metadata(folder.join(format!("{name}.{}", f.extension()))).is_ok()
        })
        .collect();
    match found.as_slice() {
        [format] => Ok(*format),
        [] => Err(DataError::invalid(
            folder,
            format!("no depth file {name}.exr, {name}.npy or {name}.png for the first frame"),
        )),
        several => Err(DataError::invalid(
            folder,
            format!("several depth files for frame {name} ({several:?}); keep one format"),
        )),
    }
}

/// Everything one frame brings to a [`SequenceWriter`].
#[derive(Clone, Copy, Debug)]
pub struct FrameData<'a> {
    /// The frame's name, used for its file names (see [`check_frame_name`]).
    pub name: &'a str,
    /// World-to-camera pose.
    pub pose: Pose,
    /// Colour, 3 channels in [0, 1] (written as 8-bit PNG).
    pub rgb: &'a Image<f32>,
    /// Input depth, metres.
    pub depth: &'a DepthMap,
    /// Ground-truth depth: give it for every frame or for none.
    pub gt: Option<&'a DepthMap>,
    /// Forward flow to the next frame (2 channels): every frame or none, except that the last
    /// frame may lack it.
    pub flow: Option<&'a Image<f32>>,
    /// Moving-object mask (non-zero = moving): every frame or none.
    pub dynamic: Option<&'a Image<u8>>,
}

/// Writes a native sequence frame by frame; [`SequenceWriter::finish`] writes `sequence.json`.
///
/// Until `finish` succeeds the folder has no `sequence.json`, so an interrupted run never looks
/// like a complete sequence; the JSON itself is written to a temporary file and renamed.
#[derive(Debug)]
pub struct SequenceWriter {
    dir: PathBuf,
    width: usize,
    height: usize,
    intrinsics: Intrinsics,
    depth_format: DepthFormat,
    frames: Vec<FrameMeta>,
    names: HashSet<String>,
    with_gt: Option<bool>,
    with_dynamic: Option<bool>,
    flow_frames: usize,
}

impl SequenceWriter {
    /// Starts a sequence in `dir`, which must not exist yet or be empty (so stale frames or
    /// optional folders of an earlier run can never mix in).
    pub fn create(
        dir: impl AsRef<Path>,
        width: usize,
        height: usize,
        intrinsics: Intrinsics,
        depth_format: DepthFormat,
    ) -> Result<Self, DataError> {
        let dir = dir.as_ref().to_path_buf();
        if width == 0 || height == 0 {
            return Err(DataError::invalid(
                &dir,
                format!("image size {width}x{height} is empty"),
            ));
        }
        intrinsics
            .validate_for_image(width, height)
            .map_err(|e| DataError::invalid(&dir, e.to_string()))?;
        if dir.exists() {
            let mut entries = std::fs::read_dir(&dir).map_err(|e| DataError::io(&dir, e))?;
            if entries.next().is_some() {
                return Err(DataError::invalid(
                    &dir,
                    "the output folder exists and is not empty",
                ));
            }
        }
        for folder in [RGB_DIR, DEPTH_DIR] {
            let path = dir.join(folder);
            std::fs::create_dir_all(&path).map_err(|e| DataError::io(&path, e))?;
        }
        Ok(Self {
            dir,
            width,
            height,
            intrinsics,
            depth_format,
            frames: Vec::new(),
            names: HashSet::new(),
            with_gt: None,
            with_dynamic: None,
            flow_frames: 0,
        })
    }

    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of frames written so far.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    fn check_image<T>(
        &self,
        what: &str,
        name: &str,
        image: &Image<T>,
        channels: usize,
    ) -> Result<(), DataError> {
        if image.size() != (self.width, self.height) || image.channels() != channels {
            return Err(DataError::invalid(
                &self.dir,
                format!(
                    "frame {name:?}: {what} is {}x{}x{} but the sequence needs {}x{}x{channels}",
                    image.width(),
                    image.height(),
                    image.channels(),
                    self.width,
                    self.height
                ),
            ));
        }
        Ok(())
    }

    fn folder(&self, name: &str) -> Result<PathBuf, DataError> {
        let path = self.dir.join(name);
        std::fs::create_dir_all(&path).map_err(|e| DataError::io(&path, e))?;
        Ok(path)
    }

    /// Writes the files of one frame (validated first, so a rejected frame writes nothing).
    pub fn write_frame(&mut self, frame: FrameData) -> Result<(), DataError> {
        let name = frame.name;
        check_frame_name(name).map_err(|reason| {
            DataError::invalid(&self.dir, format!("frame name {name:?} {reason}"))
        })?;
        if self.names.contains(name) {
            return Err(DataError::invalid(
                &self.dir,
                format!("duplicate frame name {name:?}"),
            ));
        }
        self.check_image("rgb", name, frame.rgb, 3)?;
        self.check_image("depth", name, frame.depth, 1)?;
        let consistent = |seen: Option<bool>, now: bool, what: &str| match seen {
            Some(before) if before != now => Err(DataError::invalid(
                &self.dir,
                format!("frame {name:?}: {what} must be given for every frame or for none"),
            )),
            _ => Ok(()),
        };
        consistent(self.with_gt, frame.gt.is_some(), "ground truth")?;
        consistent(
            self.with_dynamic,
            frame.dynamic.is_some(),
            "the dynamic mask",
        )?;
        if let Some(gt) = frame.gt {
            self.check_image("gt", name, gt, 1)?;
        }
        if let Some(dynamic) = frame.dynamic {
            self.check_image("dynamic mask", name, dynamic, 1)?;
        }
        if let Some(flow) = frame.flow {
            self.check_image("flow", name, flow, 2)?;
            if self.flow_frames < self.frames.len() {
                return Err(DataError::invalid(
                    &self.dir,
                    format!("frame {name:?} has flow but an earlier frame has none"),
                ));
            }
        }

        let extension = self.depth_format.extension();
        write_rgb(self.folder(RGB_DIR)?.join(format!("{name}.png")), frame.rgb)?;
        self.depth_format.write(
            &self.folder(DEPTH_DIR)?.join(format!("{name}.{extension}")),
            frame.depth,
        )?;
        if let Some(gt) = frame.gt {
            self.depth_format.write(
                &self.folder(GT_DIR)?.join(format!("{name}.{extension}")),
                gt,
            )?;
        }
        if let Some(flow) = frame.flow {
            write_flo(self.folder(FLOW_DIR)?.join(format!("{name}.flo")), flow)?;
            self.flow_frames += 1;
        }
        if let Some(dynamic) = frame.dynamic {
            write_mask(
                self.folder(DYNAMIC_DIR)?.join(format!("{name}.png")),
                dynamic,
            )?;
        }
        self.with_gt = Some(frame.gt.is_some());
        self.with_dynamic = Some(frame.dynamic.is_some());
        self.names.insert(name.to_string());
        self.frames.push(FrameMeta {
            name: name.to_string(),
            world_to_camera: frame.pose.to_row_major(),
        });
        Ok(())
    }

    /// Writes `sequence.json` (atomically) and opens the finished sequence.
    pub fn finish(self) -> Result<Sequence, DataError> {
        let frames = self.frames.len();
        if self.flow_frames > 0 && self.flow_frames + 1 < frames {
            return Err(DataError::invalid(
                &self.dir,
                format!(
                    "only {} of {frames} frames have flow; all but the last need it",
                    self.flow_frames
                ),
            ));
        }
        let meta = SequenceMeta {
            format: SEQUENCE_FORMAT.to_string(),
            width: self.width,
            height: self.height,
            intrinsics: self.intrinsics,
            frames: self.frames,
        };
        let json_path = self.dir.join(SEQUENCE_FILE);
        meta.validate(&json_path)?;
        let text = serde_json::to_string_pretty(&meta).map_err(|error| DataError::Json {
            path: json_path.clone(),
            error,
        })?;
        write_staged(&json_path, text.as_bytes())?;
        Sequence::open(&self.dir)
    }
}
