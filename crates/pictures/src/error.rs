//! Why a picture, an animation or a video could not be made.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum PictureError {
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot write the animated PNG: {source}", .path.display())]
    Encode {
        path: PathBuf,
        source: png::EncodingError,
    },
    #[error("{}: cannot read the animated PNG: {source}", .path.display())]
    Decode {
        path: PathBuf,
        source: png::DecodingError,
    },
    #[error("{}: not an animated PNG (no acTL chunk)", .0.display())]
    NotAnimated(PathBuf),
    #[error("{}: {what}", .path.display())]
    Format { path: PathBuf, what: String },
    #[error("{}: frame {frame} is {found:?} px, the animation is {expected:?}", .path.display())]
    FrameSize {
        path: PathBuf,
        frame: usize,
        expected: (usize, usize),
        found: (usize, usize),
    },
    #[error("{}: {written} of the {announced} announced frames were written", .path.display())]
    MissingFrames {
        path: PathBuf,
        written: usize,
        announced: usize,
    },
    #[error("{}: ffmpeg failed ({status}): {stderr}", .path.display())]
    Ffmpeg {
        path: PathBuf,
        status: String,
        stderr: String,
    },
    #[error("an animation needs at least one frame and a positive frame rate, got {frames} frames at {fps} fps")]
    BadSettings { frames: usize, fps: f32 },
    #[error("frame {frame}: {what}")]
    Frame { frame: usize, what: String },
    #[error(transparent)]
    Epi(#[from] tcod_metrics::epi::EpiError),
    #[error(transparent)]
    Data(#[from] tcod_data::DataError),
    #[error(transparent)]
    Eval(#[from] tcod_metrics::frames::EvalError),
}
