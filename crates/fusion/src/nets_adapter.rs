//! The burn networks of `tcod_nets` as the pipeline's [`TemporalFusion`] and [`SpatialFusion`].
//! They run on whatever device they were loaded on; the pipeline's geometry stays on the CPU.

use crate::error::FusionError;
use crate::networks::{SpatialFusion, TemporalFusion};
use tcod_geometry::{DepthMap, Image};
use tcod_nets::{SpatialFusionNet, TemporalFusionNet};

impl TemporalFusion for TemporalFusionNet {
    fn alpha(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
        prior_depth: &DepthMap,
        prior_rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        let (width, height) = depth.size();
        let alpha = self
            .predict_alpha(
                width,
                height,
                depth.data(),
                rgb.data(),
                prior_depth.data(),
                prior_rgb.data(),
            )
            .map_err(|error| FusionError::network("temporal", error))?;
        Image::from_vec(width, height, 1, alpha)
            .map_err(|error| FusionError::network("temporal", error))
    }
}

impl SpatialFusion for SpatialFusionNet {
    fn log_uncertainty(
        &self,
        depth: &DepthMap,
        rgb: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        let (width, height) = depth.size();
        let s = self
            .predict_log_uncertainty(width, height, depth.data(), rgb.data())
            .map_err(|error| FusionError::network("spatial", error))?;
        Image::from_vec(width, height, 1, s).map_err(|error| FusionError::network("spatial", error))
    }
}
