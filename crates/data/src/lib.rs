//! Data for tcod: file formats, native sequences and their reprojection check, synthetic scenes.
//! No burn here.

pub mod check;
pub mod error;
pub mod formats;
pub mod sequence;
pub mod synth;

pub use check::{check_sequence, CheckOptions, CheckReport};
pub use error::{DataError, DataResult};
pub use formats::{read_depth, write_depth, DepthFormat};
pub use sequence::{FrameData, Sequence, SequenceMeta, SequenceWriter};
