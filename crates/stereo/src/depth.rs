//! Disparity ↔ z-depth for a rectified pair: `z = f·B / d` with f the focal length in pixels
//! and B the baseline in metres; 0 stands for "no value" both ways.

use crate::error::StereoError;
use tcod_geometry::{DepthMap, Image};

fn check_rig(focal: f64, baseline: f64) -> Result<f64, StereoError> {
    if focal.is_finite() && baseline.is_finite() && focal > 0.0 && baseline > 0.0 {
        Ok(focal * baseline)
    } else {
        Err(StereoError::Rig { focal, baseline })
    }
}

/// z-depth in metres of a disparity map (pixels); invalid (≤ 0 or non-finite) stays 0.
pub fn disparity_to_depth(
    disparity: &Image<f32>,
    focal: f64,
    baseline: f64,
) -> Result<DepthMap, StereoError> {
    let product = check_rig(focal, baseline)?;
    Ok(disparity.map(|&d| {
        if d.is_finite() && d > 0.0 {
            (product / d as f64) as f32
        } else {
            0.0
        }
    }))
}

/// Disparity in pixels of a depth map (metres); invalid depth gives 0.
pub fn depth_to_disparity(
    depth: &DepthMap,
    focal: f64,
    baseline: f64,
) -> Result<Image<f32>, StereoError> {
    let product = check_rig(focal, baseline)?;
    Ok(depth.map(|&z| {
        if z.is_finite() && z > 0.0 {
            (product / z as f64) as f32
        } else {
            0.0
        }
    }))
}

/// The disparity range (`max_disparity`) that covers depths down to `min_depth` metres, rounded
/// up to a multiple of 16 (the SIMD width of the aggregation).
pub fn disparity_range_for(
    focal: f64,
    baseline: f64,
    min_depth: f64,
) -> Result<usize, StereoError> {
    let product = check_rig(focal, baseline)?;
    if !(min_depth.is_finite() && min_depth > 0.0) {
        return Err(StereoError::Setting {
            name: "min_depth",
            value: min_depth.to_string(),
            why: "a positive number of metres",
        });
    }
    let largest = (product / min_depth).ceil() as usize + 1;
    Ok(largest.div_ceil(16) * 16)
}
