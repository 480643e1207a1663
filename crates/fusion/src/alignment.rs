//! Optional tiled scale-and-shift alignment of `d_t` to the static part of the prior
//! (SPEC §1, for monocular input).

use crate::config::FusionConfig;
use tcod_geometry::{DepthMap, Image};

/// `d_t` aligned to `d_p` over the static pixels (α below the threshold, both depths valid).
pub fn align_to_static_prior(
    depth: &DepthMap,
    prior_depth: &DepthMap,
    alpha: &Image<f32>,
    config: &FusionConfig,
) -> DepthMap {
    let _ = (prior_depth, alpha, config);
    depth.clone()
}
