//! The two learned stages as traits, so the pipeline runs with the burn networks or with test
//! doubles alike.
//!
//! All images are H×W row-major: depth maps in metres (0 = invalid), colours RGB in [0, 1]
//! (three interleaved channels). Each network sees inverse depth internally (docs/method.md §1); that
//! conversion belongs to the implementation, not to the caller.

use crate::error::FusionError;
use tcod_geometry::{DepthMap, Image};

/// Θ: the temporal fusion network.
pub trait TemporalFusion {
    /// α ∈ [0, 1] per pixel in the paper's convention (the weight of `depth`, i.e. of d_t, in
    /// Eq. 1): high where the scene changed by motion.
    fn alpha(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
        prior_depth: &DepthMap,
        prior_rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError>;
}

/// Φ: the spatial fusion network.
pub trait SpatialFusion {
    /// The log-uncertainty s ≥ 0 of `depth` per pixel; its confidence is exp(−s).
    fn log_uncertainty(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError>;
}

impl<T: TemporalFusion + ?Sized> TemporalFusion for &T {
    fn alpha(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
        prior_depth: &DepthMap,
        prior_rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        (**self).alpha(depth, rgb, prior_depth, prior_rgb)
    }
}

impl<S: SpatialFusion + ?Sized> SpatialFusion for &S {
    fn log_uncertainty(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        (**self).log_uncertainty(depth, rgb)
    }
}

impl<T: TemporalFusion + ?Sized> TemporalFusion for Box<T> {
    fn alpha(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
        prior_depth: &DepthMap,
        prior_rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        (**self).alpha(depth, rgb, prior_depth, prior_rgb)
    }
}

impl<S: SpatialFusion + ?Sized> SpatialFusion for Box<S> {
    fn log_uncertainty(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        (**self).log_uncertainty(depth, rgb)
    }
}
