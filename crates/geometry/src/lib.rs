//! Geometry for tcod: cameras and conventions, projection, sampling, the splat renderer,
//! image filters, depth alignment (tiled, and robust over sparse samples) and the run-time
//! choice of instruction set the CPU kernels share. No burn here; everything is plain Rust on
//! the CPU.

pub mod alignment;
pub mod association;
pub mod camera;
pub mod filters;
pub mod flow;
mod hole_filling;
pub mod image;
pub mod isa;
pub mod projection;
mod raster;
pub mod robust_fit;
pub mod sampling;
pub mod splat;
pub mod splat_bench;

pub use association::{associate, Association, NO_POINT};
/// The linear algebra of this crate's API (poses, points), re-exported so that callers use
/// the same version.
pub use nalgebra;

pub use camera::{CameraError, Intrinsics, Pose};
pub use image::{is_valid_depth, DepthMap, Image, ImageError};
pub use splat::{splat, SplatConfig, SplatError, SplatOutput, SplatPoints};
