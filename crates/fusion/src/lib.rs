//! The online pipeline of docs/method.md §1: render the prior from the global point cloud, temporal
//! fusion (Θ, Eq. 1), spatial fusion (Φ, Eqs. 2–4) and the point-cloud update, with the
//! release's refinements and the paper's ablations as settings of [`FusionConfig`].
//!
//! The networks enter through the [`TemporalFusion`] and [`SpatialFusion`] traits, implemented
//! for the burn networks of `tcod_nets` and by the test doubles of [`doubles`]. Pictures of
//! the fusion (frame panels, animations, EPI) are drawn by `tcod-pictures`.

#![warn(missing_docs)]

pub mod alignment;
pub mod blending;
pub mod bundle;
pub mod config;
pub mod doubles;
pub mod error;
pub mod frames;
pub mod fuser;
mod nets_adapter;
pub mod networks;
pub mod point_cloud;
pub mod prior;
pub mod update;

pub use config::{ConfigError, FusionConfig, ScaleAlignmentConfig};
pub use error::FusionError;
pub use frames::{fuse_frames, FrameError, FusionRun, InputFrame};
pub use fuser::{FrameOutput, OnlineFuser, StepTimings};
pub use networks::{SpatialFusion, TemporalFusion};
pub use point_cloud::GlobalPointCloud;
pub use update::UpdateStats;
