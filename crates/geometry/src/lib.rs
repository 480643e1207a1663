//! Geometry for tcod: cameras and conventions, projection, sampling, the splat renderer,
//! image filters and depth alignment. No burn here; everything is plain Rust on the CPU.

pub mod camera;
pub mod image;
pub mod projection;
pub mod sampling;

pub use camera::{CameraError, Intrinsics, Pose};
pub use image::{is_valid_depth, DepthMap, Image, ImageError};
