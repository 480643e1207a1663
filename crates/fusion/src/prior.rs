//! Step 1 of docs/method.md §1: the prior `(d_p, c_p, w_p)` of a frame, rendered from the global point
//! cloud with the geometry crate's splat and cleaned by the release's refinements.

use crate::config::FusionConfig;
use crate::point_cloud::GlobalPointCloud;
use tcod_geometry::filters::{box_filter_by_resampling, filter_prior_outliers};
use tcod_geometry::splat::{splat, SplatConfig};
use tcod_geometry::{is_valid_depth, DepthMap, Image, Intrinsics, Pose};

/// The prior of one frame, all H×W.
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    /// `d_p`, metres, 0 where no point landed.
    pub depth: DepthMap,
    /// `c_p`, RGB in [0, 1], 0 where empty.
    pub colour: Image<f32>,
    /// `w_p`, in the unit [`FusionConfig::normalise_prior_confidence`] selects, 0 where empty.
    pub confidence: Image<f32>,
}

impl Prior {
    /// The prior of the first frame: `d_p = d_t`, `c_p = c_t` (docs/method.md §1), and `w_p = 1` where
    /// `d_t` is valid (the release sets the first prior's confidence to one; in units of ρ that
    /// is the weight of one observation).
    pub fn of_first_frame(depth: &DepthMap, rgb: &Image<f32>) -> Self {
        let confidence = depth.map(|&d| if is_valid_depth(d) { 1.0 } else { 0.0 });
        let depth = depth.map(|&d| if is_valid_depth(d) { d } else { 0.0 });
        let colour = Image::from_fn(rgb.width(), rgb.height(), 3, |x, y, c| {
            if is_valid_depth(depth.get(x, y, 0)) {
                rgb.get(x, y, c)
            } else {
                0.0
            }
        });
        Self {
            depth,
            colour,
            confidence,
        }
    }
}

/// The splat settings of the prior render: the configured supersampling and clip planes, and
/// the confidence threshold `min_prior_confidence · max_w` (the threshold is on ρ/max_w, the
/// splat sees ρ itself).
pub fn prior_splat_config(config: &FusionConfig) -> SplatConfig {
    let mut splat_config = SplatConfig {
        supersampling: config.prior_supersampling,
        z_near: config.z_near,
        z_far: config.z_far,
        min_confidence: config.min_prior_confidence * config.max_confidence,
        hole_filling_iterations: config.hole_filling_iterations,
        ..SplatConfig::default()
    };
    if let Some(ratio) = config.background_ratio {
        splat_config.background_ratio = ratio;
    }
    splat_config
}

/// Renders the cloud into the frame (docs/method.md §1 step 1); `w_p` comes back in the configured unit.
pub fn render_prior(
    cloud: &GlobalPointCloud,
    intrinsics: &Intrinsics,
    pose: &Pose,
    width: usize,
    height: usize,
    config: &FusionConfig,
) -> Prior {
    let rendered = splat(
        &cloud.as_splat_points(),
        intrinsics,
        pose,
        width,
        height,
        &prior_splat_config(config),
    );
    let mut confidence = rendered.confidence;
    if config.normalise_prior_confidence {
        let scale = 1.0 / config.max_confidence;
        confidence.data_mut().iter_mut().for_each(|w| *w *= scale);
    }
    Prior {
        depth: rendered.depth,
        colour: rendered.colour,
        confidence,
    }
}

/// The release's outlier filter of the prior: pixels whose depth differs from their 3×3 median
/// by more than `threshold` take the median depth and colour. The release also replaces the
/// confidence by its 3×3 median everywhere; the method does not ask for it and the box filter of
/// `w_p` smooths it anyway, so the confidence is left as rendered. Returns the pixels replaced.
pub fn reject_outliers(prior: &mut Prior, threshold: f32) -> usize {
    let (depth, colour, replaced) = filter_prior_outliers(&prior.depth, &prior.colour, threshold);
    prior.depth = depth;
    prior.colour = colour;
    replaced
}

/// `box(w_p)` as the release does it: bilinear down by `factor`, then back up (0 or 1: none).
pub fn filter_confidence(confidence: &Image<f32>, factor: usize) -> Image<f32> {
    if factor <= 1 || confidence.width() < factor || confidence.height() < factor {
        return confidence.clone();
    }
    box_filter_by_resampling(confidence, factor)
}
