//! A native sequence folder (docs/method.md §4) as a data-set sequence, where `depth/` may be absent: a
//! Blender render (`datasets/blender/render.py`) or any folder with rgb, ground truth, poses and
//! intrinsics gets its `d_t` from a simulator or a folder of maps instead.

use super::{check_size, DatasetFrame, DatasetSequence, DatasetSummary};
use crate::error::DataError;
use crate::formats::flo::read_flo;
use crate::formats::rgb::read_rgb8;
use crate::formats::DepthFormat;
use crate::sequence::{SequenceMeta, DEPTH_DIR, FLOW_DIR, GT_DIR, RGB_DIR, SEQUENCE_FILE};
use std::path::{Path, PathBuf};
use tcod_geometry::{Intrinsics, Pose};

/// A native folder read through [`DatasetSequence`].
#[derive(Clone, Debug)]
pub struct NativeFolder {
    dir: PathBuf,
    meta: SequenceMeta,
    poses: Vec<Pose>,
    depth_format: Option<DepthFormat>,
    gt_format: Option<DepthFormat>,
    has_flow: bool,
    summary: DatasetSummary,
}

impl NativeFolder {
    /// Reads and validates `sequence.json`; `rgb/` is required, `depth/` and `gt/` each
    /// optional (a caller that needs one says so).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DataError> {
        let dir = dir.as_ref().to_path_buf();
        let json_path = dir.join(SEQUENCE_FILE);
        let text = std::fs::read_to_string(&json_path).map_err(|e| DataError::io(&json_path, e))?;
        let meta: SequenceMeta = serde_json::from_str(&text).map_err(|error| DataError::Json {
            path: json_path.clone(),
            error,
        })?;
        let poses = meta.validate(&json_path)?;
        super::require_dir(&dir.join(RGB_DIR), "colour (rgb/)")?;
        let first = meta.frames[0].name.clone();
        let detect = |folder: &str| -> Result<Option<DepthFormat>, DataError> {
            let path = dir.join(folder);
            if !path.is_dir() {
                return Ok(None);
            }
            let found: Vec<DepthFormat> = DepthFormat::ALL
                .into_iter()
                .filter(|f| {
                    std::fs::symlink_metadata(path.join(format!("{first}.{}", f.extension())))
                        .is_ok()
                })
                .collect();
            match found.as_slice() {
                [one] => Ok(Some(*one)),
                [] => Err(DataError::invalid(
                    &path,
                    format!(
                        "no depth file {first}.exr, {first}.npy or {first}.png for the first frame"
                    ),
                )),
                _ => Err(DataError::invalid(
                    &path,
                    format!("several depth files for frame {first}; keep one format"),
                )),
            }
        };
        let depth_format = detect(DEPTH_DIR)?;
        let gt_format = detect(GT_DIR)?;
        let has_flow = dir.join(FLOW_DIR).is_dir();
        let mut summary = DatasetSummary {
            description: format!("native sequence {}", dir.display()),
            frames: meta.frames.len(),
            width: meta.width,
            height: meta.height,
            has_gt: gt_format.is_some(),
            has_depth: depth_format.is_some(),
            has_flow,
            ..DatasetSummary::default()
        };
        if depth_format.is_none() {
            summary.warnings.push(
                "no depth/: the estimated depth must come from a simulator or a folder of maps"
                    .into(),
            );
        }
        if gt_format.is_none() {
            summary
                .warnings
                .push("no gt/: no ground-truth depth".into());
        }
        Ok(Self {
            dir,
            meta,
            poses,
            depth_format,
            gt_format,
            has_flow,
            summary,
        })
    }

    /// The sequence folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Checks that every file of every frame exists (without decoding them).
    pub fn verify_files(&self) -> Result<(), DataError> {
        for i in 0..self.frame_count() {
            for path in self.paths(i) {
                if !path.is_file() {
                    return Err(super::missing_file(&path, "frame file"));
                }
            }
        }
        Ok(())
    }

    fn paths(&self, i: usize) -> Vec<PathBuf> {
        let name = &self.meta.frames[i].name;
        let mut paths = vec![self.dir.join(RGB_DIR).join(format!("{name}.png"))];
        for (folder, format) in [(DEPTH_DIR, self.depth_format), (GT_DIR, self.gt_format)] {
            if let Some(format) = format {
                paths.push(
                    self.dir
                        .join(folder)
                        .join(format!("{name}.{}", format.extension())),
                );
            }
        }
        if self.has_flow && i + 1 < self.meta.frames.len() {
            paths.push(self.dir.join(FLOW_DIR).join(format!("{name}.flo")));
        }
        paths
    }
}

impl DatasetSequence for NativeFolder {
    fn summary(&self) -> &DatasetSummary {
        &self.summary
    }

    fn frame_count(&self) -> usize {
        self.meta.frames.len()
    }

    fn size(&self) -> (usize, usize) {
        (self.meta.width, self.meta.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.meta.intrinsics
    }

    fn frame_name(&self, index: usize) -> &str {
        &self.meta.frames[index].name
    }

    fn pose(&self, index: usize) -> Pose {
        self.poses[index]
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let size = self.size();
        let name = self.frame_name(index).to_string();
        let rgb_path = self.dir.join(RGB_DIR).join(format!("{name}.png"));
        let rgb = check_size(&rgb_path, read_rgb8(&rgb_path)?, size)?;
        let read = |folder: &str, format: Option<DepthFormat>| {
            format
                .map(|format| {
                    let path = self
                        .dir
                        .join(folder)
                        .join(format!("{name}.{}", format.extension()));
                    check_size(&path, format.read(&path)?, size)
                })
                .transpose()
        };
        // Forward flow points into the next frame: every frame but the last has it, and the
        // last one's file (if any) would point past the end.
        let flow = if self.has_flow && index + 1 < self.frame_count() {
            let path = self.dir.join(FLOW_DIR).join(format!("{name}.flo"));
            super::require_file(&path, &format!("the flow of frame {name}"))?;
            Some(check_size(&path, read_flo(&path)?, size)?)
        } else {
            None
        };
        Ok(DatasetFrame {
            rgb,
            depth: read(DEPTH_DIR, self.depth_format)?,
            gt: read(GT_DIR, self.gt_format)?,
            flow,
        })
    }
}
