//! Every picture tcod draws for people, each panel named and each colour explained by a colour
//! bar with its range and unit.
//!
//! - [`panels`]: a fused frame (RGB | input | prior | fused | ground truth, and α | β | γ), the
//!   frames of the comparison video, the shared display range of depth ([`panels::DepthRange`])
//!   and the layout of labelled panels.
//! - [`colour_map`] and [`colour_bar`]: jet for depth, viridis for weights, and the bar that
//!   explains a scale.
//! - [`animation`] and [`video`]: the animated PNG and MP4 of a sequence.
//! - [`epi`]: the epipolar-plane image of one row over time.
//! - [`contact_sheet`]: captioned grids; [`sample_sheet`] the sheet of a training sample.
//! - [`curves`]: a training run's loss and validation curves, drawn with plotters on
//!   [`plot_canvas`].
//! - [`disparity`]: a stereo matcher's disparity, its invalid mask and the ground truth.
//! - [`font`]: text, from a font shipped in the binary; [`file`](mod@file): the one PNG writer.

pub mod animation;
pub mod colour_bar;
pub mod colour_map;
pub mod contact_sheet;
pub mod curves;
pub mod disparity;
pub mod epi;
pub mod error;
pub mod file;
pub mod font;
pub mod panels;
pub mod plot_canvas;
pub mod sample_sheet;
pub mod video;

pub use error::PictureError;
pub use file::write_png;
