//! Test doubles of the networks: the pipeline stays real, the learned maps are fixed.
//! Used by the tests and benchmarks that must not depend on trained weights.

use crate::error::FusionError;
use crate::networks::{SpatialFusion, TemporalFusion};
use tcod_geometry::{DepthMap, Image};

/// Θ that answers the same α everywhere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixedAlpha(pub f32);

impl TemporalFusion for FixedAlpha {
    fn alpha(
        &self,
        depth: &DepthMap,
        _rgb: &Image<f32>,
        _prior_depth: &DepthMap,
        _prior_rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        Ok(Image::filled(depth.width(), depth.height(), 1, self.0))
    }
}

/// Φ that answers the same log-uncertainty s everywhere (confidence exp(−s)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConstantLogUncertainty(pub f32);

impl SpatialFusion for ConstantLogUncertainty {
    fn log_uncertainty(
        &self,
        depth: &DepthMap,
        _rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        Ok(Image::filled(depth.width(), depth.height(), 1, self.0))
    }
}
