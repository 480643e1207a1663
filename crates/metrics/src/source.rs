//! A native sequence and a prediction folder as a [`FrameSource`] for [`crate::evaluate`].
//!
//! The prediction is either the sequence's own `depth/` (the input estimate) or a folder of
//! `<frame name>.exr|npy|png` files — the folder itself or its `depth/` subfolder, as
//! `tcod infer` writes it. Every file is checked against the sequence's size, and a missing
//! frame is an error naming the folder and the file expected.
//!
//! `tcod infer --save exr,npy,png16` writes every frame in each format. Such a folder is scored in
//! its most precise format (float32 npy or exr before millimetre png16), chosen once from the
//! first frame so that no frame is scored in another format than the rest; [`ScoredFormat`]
//! says which, for the report.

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

/// The depth formats from the most precise down: float32 files keep the prediction as it was
/// computed, png16 rounds it to millimetres. npy before exr only so the choice is fixed.
const BY_PRECISION: [DepthFormat; 3] = [DepthFormat::Npy, DepthFormat::Exr, DepthFormat::Png16];

/// The format a prediction folder is scored in, and the others its first frame also has.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScoredFormat {
    /// The format read for every frame.
    pub scored: DepthFormat,
    /// Formats present beside it and left unread (empty for a folder of one format).
    pub ignored: Vec<DepthFormat>,
}

impl ScoredFormat {
    /// The most precise of the formats frame `name` has in `dir`; `None` when it has none.
    fn choose(dir: &Path, name: &str) -> Option<Self> {
        let mut present = BY_PRECISION
            .into_iter()
            .filter(|f| dir.join(format!("{name}.{}", f.extension())).is_file());
        let scored = present.next()?;
        Some(Self {
            scored,
            ignored: present.collect(),
        })
    }
}

/// A sequence with ground truth and the prediction to score.
#[derive(Clone, Debug)]
pub struct SequenceFrames {
    sequence: Sequence,
    /// `None` for the input estimate.
    folder: Option<PathBuf>,
    /// The folder's format, from its first frame; `None` for the input estimate, or when the
    /// first frame has no prediction (its read then says so).
    format: Option<ScoredFormat>,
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
                if ScoredFormat::choose(&dir, first).is_none() && nested.is_dir() {
                    Some(nested)
                } else {
                    Some(dir)
                }
            }
        };
        let format = folder
            .as_deref()
            .and_then(|dir| ScoredFormat::choose(dir, sequence.frame_name(0)));
        Ok(Self {
            sequence,
            folder,
            format,
        })
    }

    /// The format the prediction folder is scored in; `None` for the input estimate.
    pub fn scored_format(&self) -> Option<&ScoredFormat> {
        self.format.as_ref()
    }

    /// The prediction's name for reports: its folder, with the format scored when the folder
    /// holds several (`out/depth (npy; exr, png left unread)`).
    pub fn describe(&self) -> String {
        let Some(dir) = &self.folder else {
            return Prediction::Input.describe();
        };
        match &self.format {
            Some(format) if !format.ignored.is_empty() => {
                let ignored: Vec<&str> = format.ignored.iter().map(|f| f.extension()).collect();
                format!(
                    "{} ({}; {} left unread)",
                    dir.display(),
                    format.scored.extension(),
                    ignored.join(", ")
                )
            }
            _ => dir.display().to_string(),
        }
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
        let missing = |expected: String| EvalError::MissingPrediction {
            dir: dir.clone(),
            frame: name.to_string(),
            expected,
        };
        // Every frame in the first frame's format: a frame only in another format would be
        // scored at another precision than the rest, so it is missing.
        let Some(format) = &self.format else {
            let all: Vec<String> = BY_PRECISION
                .iter()
                .map(|f| format!("{name}.{}", f.extension()))
                .collect();
            return Err(missing(all.join(", ")));
        };
        let path = dir.join(format!("{name}.{}", format.scored.extension()));
        if !path.is_file() {
            let first = self.sequence.frame_name(0);
            return Err(missing(format!(
                "{name}.{}, the format of the first frame {first}",
                format.scored.extension()
            )));
        }
        let depth = format.scored.read(&path)?;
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
