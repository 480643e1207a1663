//! Data for tcod: file formats, native sequences and their reprojection check, synthetic scenes.
//! No burn here.
//!
//! - [`formats`]: one module per file format (npy, 16-bit PNG, colour PNG/JPEG and masks, flo,
//!   EXR, PFM, Sintel dpt/cam, PLY), readers and writers on [`tcod_geometry::Image`], and the
//!   [`DepthFormat`] dispatch of native sequences.
//! - [`sequence`]: the native sequence folder (docs/method.md §4): [`Sequence`] reads and validates it and
//!   loads frames lazily, [`SequenceWriter`] writes one.
//! - [`check`]: the reprojection check behind `tcod check`.
//! - [`datasets`]: readers of FlyingThings3D, MPI Sintel, ScanNet and COLMAP in their published
//!   layouts, estimated-depth sources, and their conversion to native sequences.
//! - [`synth`]: ray-cast synthetic sequences with exact ground truth.
//!
//! Every fallible function returns [`DataError`], which names the file and the problem.

#![warn(missing_docs)]

pub mod check;
pub mod datasets;
pub mod error;
pub mod formats;
pub mod sequence;
pub mod synth;

pub use check::{check_sequence, CheckOptions, CheckReport};
pub use error::{DataError, DataResult};
pub use formats::{read_depth, write_depth, DepthFormat};
pub use sequence::{FrameData, Sequence, SequenceMeta, SequenceWriter};
