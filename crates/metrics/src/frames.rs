//! What the evaluation reads: a sequence as [`FrameSource`], frame by frame ([`EvalFrame`]),
//! and why it could not be scored ([`EvalError`]). Shared by `evaluate` and `tae`.

use crate::align::AlignError;
use crate::optical_flow::FlowError;
use crate::ssim::SsimError;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// Everything the metrics need of one frame.
#[derive(Clone, Debug)]
pub struct EvalFrame {
    /// The frame's name (used in error messages).
    pub name: String,
    /// RGB in [0, 1].
    pub colour: Image<f32>,
    /// The depth being scored, metres.
    pub prediction: DepthMap,
    /// Ground-truth depth, metres.
    pub truth: DepthMap,
    /// Forward optical flow to the next frame (two channels), when the source has it.
    pub flow: Option<Image<f32>>,
    /// World-to-camera pose.
    pub pose: Pose,
}

/// A sequence to score, read frame by frame.
pub trait FrameSource {
    /// Number of frames.
    fn frame_count(&self) -> usize;
    /// The camera (one for the whole sequence).
    fn intrinsics(&self) -> Intrinsics;
    /// True when every frame but the last has ground-truth forward flow.
    fn has_flow(&self) -> bool;
    /// Reads frame `index`.
    fn frame(&self, index: usize) -> Result<EvalFrame, EvalError>;
}

/// A sequence held in memory (tests, small synthetic data).
#[derive(Clone, Debug)]
pub struct InMemoryFrames {
    pub intrinsics: Intrinsics,
    pub frames: Vec<EvalFrame>,
}

impl FrameSource for InMemoryFrames {
    fn frame_count(&self) -> usize {
        self.frames.len()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn has_flow(&self) -> bool {
        let n = self.frames.len();
        self.frames
            .iter()
            .take(n.saturating_sub(1))
            .all(|f| f.flow.is_some())
    }

    fn frame(&self, index: usize) -> Result<EvalFrame, EvalError> {
        Ok(self.frames[index].clone())
    }
}

/// Why a sequence could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("the temporal metrics need at least 2 frames, the sequence has {0}")]
    TooFewFrames(usize),
    #[error("frame {frame}: {what} is {found:?} (width, height, channels) but {expected:?} was expected")]
    Shape {
        frame: String,
        what: &'static str,
        expected: (usize, usize, usize),
        found: (usize, usize, usize),
    },
    // The causes are part of these messages, so they are not also returned from `source()`.
    #[error("frame {frame}: cannot align the prediction: {error}")]
    Align { frame: String, error: AlignError },
    #[error("frame pair {frame}: {error}")]
    Ssim { frame: String, error: SsimError },
    #[error("frame pair {frame}: optical flow: {error}")]
    Flow { frame: String, error: FlowError },
    #[error("no frame has a pixel where prediction and ground truth are both valid")]
    NoValidPixels,
    #[error("no frame pair has a pixel that passes the {metric} mask")]
    EmptyMask { metric: &'static str },
    #[error("{}: the sequence has no ground truth (gt/) to score against", .0.display())]
    NoGroundTruth(std::path::PathBuf),
    #[error("{}: no prediction for frame {frame} (expected {expected})", .dir.display())]
    MissingPrediction {
        dir: std::path::PathBuf,
        frame: String,
        /// The file or files that were looked for.
        expected: String,
    },
    #[error(transparent)]
    Data(#[from] tcod_data::DataError),
}
