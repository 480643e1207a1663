//! A native sequence and a prediction folder as a [`FrameSource`] for [`crate::evaluate`].
//!
//! The prediction is either the sequence's own `depth/` (the input estimate) or a folder of
//! `<frame name>.exr|npy|png` files — the folder itself or its `depth/` subfolder, as
//! `tcod infer` writes it. Every file is checked against the sequence's size, and a missing or
//! ambiguous frame is an error naming the folder and the frame.

use crate::frames::{EvalError, EvalFrame, FrameSource};
use std::path::{Path, PathBuf};
use tcod_data::formats::DepthFormat;
use tcod_data::sequence::Sequence;
use tcod_data::DataError;
use tcod_geometry::{DepthMap, Intrinsics};

/// Which depth is scored.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Prediction {
    /// The sequence's own `depth/`.
    Input,
    /// A folder of predicted depth maps (or its `depth/` subfolder).
    Folder(PathBuf),
}

impl Prediction {
    /// A short name for tables and messages.
    pub fn describe(&self) -> String {
        match self {
            Prediction::Input => "input (depth/)".to_string(),
            Prediction::Folder(dir) => dir.display().to_string(),
        }
    }
}

/// A sequence with ground truth and the prediction to score.
#[derive(Clone, Debug)]
pub struct SequenceFrames {
    sequence: Sequence,
    /// `None` for the input estimate.
    folder: Option<PathBuf>,
}

/// The files `<name>.<ext>` of a folder, one per depth format that exists.
fn candidates(dir: &Path, name: &str) -> Vec<PathBuf> {
    DepthFormat::ALL
        .iter()
        .map(|f| dir.join(format!("{name}.{}", f.extension())))
        .filter(|p| p.is_file())
        .collect()
}

impl SequenceFrames {
    /// Opens the sequence (which must have `gt/`) and finds the prediction folder.
    pub fn open(sequence_dir: &Path, prediction: Prediction) -> Result<Self, EvalError> {
        let sequence = Sequence::open(sequence_dir)?;
        if !sequence.has_gt() {
            return Err(EvalError::NoGroundTruth(sequence_dir.to_path_buf()));
        }
        let folder = match prediction {
            Prediction::Input => None,
            Prediction::Folder(dir) => {
                if !dir.is_dir() {
                    return Err(DataError::invalid(&dir, "prediction folder does not exist").into());
                }
                let first = sequence.frame_name(0);
                let nested = dir.join("depth");
                // `tcod infer` writes DIR/depth; accept DIR itself when it holds the frames.
                if candidates(&dir, first).is_empty() && nested.is_dir() {
                    Some(nested)
                } else {
                    Some(dir)
                }
            }
        };
        Ok(Self { sequence, folder })
    }

    pub fn sequence(&self) -> &Sequence {
        &self.sequence
    }

    /// The sequence's input depth of frame `index`.
    pub fn read_input_depth(&self, index: usize) -> Result<DepthMap, EvalError> {
        Ok(self.sequence.read_depth(index)?)
    }

    /// Ground truth of frame `index`.
    pub fn read_truth(&self, index: usize) -> Result<DepthMap, EvalError> {
        self.sequence
            .read_gt(index)?
            .ok_or_else(|| EvalError::NoGroundTruth(self.sequence.dir().to_path_buf()))
    }

    /// The predicted depth of frame `index`, checked against the sequence's size.
    pub fn read_prediction(&self, index: usize) -> Result<DepthMap, EvalError> {
        let Some(dir) = &self.folder else {
            return self.read_input_depth(index);
        };
        let name = self.sequence.frame_name(index);
        let path = match candidates(dir, name).as_slice() {
            [path] => path.clone(),
            [] => {
                return Err(EvalError::MissingPrediction {
                    dir: dir.clone(),
                    frame: name.to_string(),
                })
            }
            several => {
                let found = several
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ");
                return Err(EvalError::AmbiguousPrediction {
                    dir: dir.clone(),
                    frame: name.to_string(),
                    found,
                });
            }
        };
        let depth = DepthFormat::from_path(&path)?.read(&path)?;
        if depth.size() != self.sequence.size() {
            return Err(DataError::size_mismatch(&path, self.sequence.size(), depth.size()).into());
        }
        if depth.channels() != 1 {
            return Err(DataError::unsupported(
                &path,
                format!(
                    "a depth map has one channel, this file has {}",
                    depth.channels()
                ),
            )
            .into());
        }
        Ok(depth)
    }
}

impl FrameSource for SequenceFrames {
    fn frame_count(&self) -> usize {
        self.sequence.frame_count()
    }

    fn intrinsics(&self) -> Intrinsics {
        *self.sequence.intrinsics()
    }

    fn has_flow(&self) -> bool {
        self.sequence.has_flow()
    }

    fn frame(&self, index: usize) -> Result<EvalFrame, EvalError> {
        let last = index + 1 == self.sequence.frame_count();
        Ok(EvalFrame {
            name: self.sequence.frame_name(index).to_string(),
            colour: self.sequence.read_rgb(index)?,
            prediction: self.read_prediction(index)?,
            truth: self.read_truth(index)?,
            flow: if last {
                None
            } else {
                self.sequence.read_flow(index)?
            },
            pose: *self.sequence.pose(index),
        })
    }
}
