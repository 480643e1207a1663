//! Φ samples `(d, c, g)`: `d` is `d_f`, the blend of a trained Θ on a Θ sample (paper §4.1:
//! Φ is trained on Θ's output), or the estimated `d_t` itself.
//!
//! Θ enters as the pipeline's [`TemporalFusion`] trait object, so this code stays burn-free,
//! and `d_f` comes from the pipeline's own blending code ([`resolve_alpha`], [`temporal_blend`]).

use serde::{Deserialize, Serialize};
use tcod_fusion::blending::{resolve_alpha, temporal_blend};
use tcod_fusion::TemporalFusion;
use tcod_geometry::{is_valid_depth, DepthMap, Image};
use tcod_nets::input::inverse_depth as networks_inverse_depth;

use super::theta::{SampleMeta, ThetaSample};
use super::SampleError;

/// What Φ is trained on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PhiInput {
    /// `d_f` of a trained Θ (the paper's choice).
    Fused,
    /// The estimated depth `d_t` (no Θ needed).
    Depth,
}

/// One Φ training sample.
#[derive(Clone, Debug, PartialEq)]
pub struct PhiSample {
    /// `d`, metres, 0 = invalid.
    pub depth: DepthMap,
    pub rgb: Image<f32>,
    pub gt: DepthMap,
    pub valid: Image<u8>,
    pub meta: SampleMeta,
}

/// The Φ sample of `sample`. With [`PhiInput::Fused`], `theta` gives α and the blend is taken
/// in inverse depth when `inverse_depth` (docs/method.md §3: the training blend lives where the losses
/// do), else in metres as at inference.
pub fn phi_sample(
    sample: ThetaSample,
    input: PhiInput,
    theta: Option<&dyn TemporalFusion>,
    inverse_depth: bool,
) -> Result<PhiSample, SampleError> {
    let depth = match input {
        PhiInput::Depth => sample.depth,
        PhiInput::Fused => {
            let theta = theta.ok_or_else(|| {
                SampleError::Config(
                    "Φ samples of d_f need a trained Θ (or set phi_input = \"depth\")".into(),
                )
            })?;
            let alpha = theta
                .alpha(
                    &sample.depth,
                    &sample.rgb,
                    &sample.prior_depth,
                    &sample.prior_rgb,
                )
                .map_err(|e| SampleError::Temporal(e.to_string()))?;
            fused_depth(alpha, &sample.depth, &sample.prior_depth, inverse_depth)
        }
    };
    Ok(PhiSample {
        depth,
        rgb: sample.rgb,
        gt: sample.gt,
        valid: sample.valid,
        meta: sample.meta,
    })
}

/// `d_f = α·d_t + (1−α)·d_p` (Eq. 1) with the pipeline's α guards, in inverse depth or depth.
pub fn fused_depth(
    mut alpha: Image<f32>,
    depth: &DepthMap,
    prior_depth: &DepthMap,
    inverse_depth: bool,
) -> DepthMap {
    resolve_alpha(&mut alpha, depth, prior_depth, false);
    if !inverse_depth {
        return temporal_blend(&alpha, depth, prior_depth);
    }
    // Into the networks' inverse depth (the space Θ is trained to blend in), and back.
    let to_inverse = |d: &DepthMap| d.map(|&v| networks_inverse_depth(v));
    let blended = temporal_blend(&alpha, &to_inverse(depth), &to_inverse(prior_depth));
    blended.map(|&v| if is_valid_depth(v) { 1.0 / v } else { 0.0 })
}
