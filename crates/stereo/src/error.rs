//! What can go wrong when matching a pair: every variant names the offending value, so the CLI
//! can put the file names in front of it.

/// Why a pair could not be matched.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum StereoError {
    #[error(
        "the left image is {left_width}x{left_height} but the right one is \
         {right_width}x{right_height}: a rectified pair has one size"
    )]
    SizeMismatch {
        left_width: usize,
        left_height: usize,
        right_width: usize,
        right_height: usize,
    },
    #[error("the {which} image is empty ({width}x{height})")]
    EmptyImage {
        which: &'static str,
        width: usize,
        height: usize,
    },
    #[error("the {which} image has {channels} channels; the matcher takes 1 (gray) or 3 (RGB)")]
    Channels {
        which: &'static str,
        channels: usize,
    },
    #[error("the disparity range is empty: max_disparity must be at least 1")]
    EmptyDisparityRange,
    #[error("max_disparity {0} is above the supported 1024")]
    DisparityRangeTooLarge(usize),
    #[error("invalid matcher setting {name} = {value}: {why}")]
    Setting {
        name: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("depth needs a positive focal length and baseline, got focal {focal} px and baseline {baseline} m")]
    Rig { focal: f64, baseline: f64 },
    #[error(
        "the cameras are not a rectified pair: the right camera centre is at ({:.4}, {:.4}, {:.4}) m \
         in the left camera's frame (a rectified rig has it on +x) and turned {rotation_degrees:.3}° \
         from the left one",
        offset[0], offset[1], offset[2]
    )]
    NotRectified {
        offset: [f64; 3],
        rotation_degrees: f64,
    },
}
