//! The online pipeline of SPEC §1: render the prior from the global point cloud, temporal
//! fusion (Θ, Eq. 1), spatial fusion (Φ, Eqs. 2–4) and the point-cloud update, with the
//! release's refinements and the paper's ablations as settings of [`FusionConfig`].
//!
//! The networks enter through the [`TemporalFusion`] and [`SpatialFusion`] traits, implemented
//! for the burn networks of `tcod_nets` and by the test doubles of [`doubles`].

pub mod alignment;
pub mod animation;
pub mod blending;
pub mod bundle;
pub mod colour_bar;
pub mod config;
pub mod contact_sheet;
pub mod doubles;
pub mod error;
pub mod font;
pub mod fuser;
mod nets_adapter;
pub mod networks;
pub mod picture_error;
pub mod pictures;
pub mod plot_canvas;
pub mod point_cloud;
pub mod prior;
pub mod update;
pub mod video;

pub use config::{ConfigError, FusionConfig, ScaleAlignmentConfig};
pub use error::FusionError;
pub use fuser::{FrameOutput, OnlineFuser, StepTimings};
pub use networks::{SpatialFusion, TemporalFusion};
pub use point_cloud::GlobalPointCloud;
pub use update::UpdateStats;
