//! Which pixels a metric may look at (docs/method.md §5).
//!
//! A temporal pair (t, t+1) keeps pixel x of frame t when the colour of frame t+1 warped back
//! along the correspondence matches `c_t` (`exp(−κ·‖c_t − c_w^{t+1}‖₂) > 1e-2`, κ = 50, colours
//! in [0, 1]), the correspondence is no longer than 250 px, and the depths involved are valid.
//!
//! The optional maximum depth (Sintel evaluations use 30 m) bounds the *ground truth*, as the
//! evaluation region: spatial metrics and TCC drop pixels whose ground truth lies beyond it, and
//! the warp metrics (OPW, RTC, SC) drop pixels whose frame-t ground truth does. Predictions are
//! never dropped for being far, which would reward wrong far predictions.

use tcod_geometry::sampling::sample_into;
use tcod_geometry::{is_valid_depth, Image};

/// κ of the colour occlusion test `exp(−κ·‖c_t − c_w^{t+1}‖₂)`.
pub const OCCLUSION_KAPPA: f64 = 50.0;
/// The occlusion test keeps pixels whose weight exceeds this.
pub const OCCLUSION_THRESHOLD: f64 = 1e-2;
/// Correspondences longer than this (pixels) are discarded.
pub const MAX_FLOW_MAGNITUDE: f64 = 250.0;
/// The deepest ground truth of the Sintel evaluation region (paper §4.4), metres.
pub const SINTEL_MAX_DEPTH: f32 = 30.0;

/// Which depths count: predictions must be finite and positive; ground truth must be too and,
/// optionally, no farther than a limit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DepthLimits {
    pub max_depth: Option<f32>,
}

impl DepthLimits {
    pub fn new(max_depth: Option<f32>) -> Self {
        Self { max_depth }
    }

    /// The Sintel evaluation region: ground truth no deeper than [`SINTEL_MAX_DEPTH`] (the
    /// 250 px flow limit applies to every evaluation).
    pub fn sintel() -> Self {
        Self::new(Some(SINTEL_MAX_DEPTH))
    }

    /// True for a usable predicted depth: finite and positive.
    #[inline]
    pub fn accepts_prediction(&self, depth: f32) -> bool {
        is_valid_depth(depth)
    }

    /// True for a ground-truth depth inside the evaluation region: finite, positive and within
    /// the limit.
    #[inline]
    pub fn accepts_truth(&self, depth: f32) -> bool {
        is_valid_depth(depth) && self.max_depth.is_none_or(|limit| depth <= limit)
    }
}

/// The colour occlusion weight `exp(−κ·‖a − b‖₂)` of two colours in [0, 1].
#[inline]
pub fn colour_weight(a: &[f32], b: &[f32]) -> f64 {
    let squared: f64 = a
        .iter()
        .zip(b)
        .map(|(&p, &q)| {
            let d = p as f64 - q as f64;
            d * d
        })
        .sum();
    (-OCCLUSION_KAPPA * squared.sqrt()).exp()
}

/// True when a correspondence vector is usable: finite and at most 250 px long.
#[inline]
pub fn flow_is_acceptable(dx: f32, dy: f32) -> bool {
    dx.is_finite() && dy.is_finite() && ((dx as f64).hypot(dy as f64)) <= MAX_FLOW_MAGNITUDE
}

/// The occlusion mask of a pair: 1 where the correspondence `flow` (two channels, frame t's
/// grid, pointing into frame t+1; non-finite = none) is acceptable, the warped colour of frame
/// t+1 exists (its 2×2 support lies inside the image) and passes the colour test.
pub fn occlusion_mask(
    colour_t: &Image<f32>,
    colour_next: &Image<f32>,
    flow: &Image<f32>,
) -> Image<u8> {
    assert_eq!(flow.channels(), 2, "a flow field has two channels");
    assert_eq!(
        colour_t.size(),
        flow.size(),
        "colour and flow share frame t's grid"
    );
    assert_eq!(
        colour_t.channels(),
        colour_next.channels(),
        "both colours have the same channels"
    );
    let (width, height) = flow.size();
    let mut mask = Image::new(width, height, 1);
    let mut warped = vec![0.0f32; colour_next.channels()];
    for y in 0..height {
        for x in 0..width {
            let (dx, dy) = (flow.get(x, y, 0), flow.get(x, y, 1));
            if !flow_is_acceptable(dx, dy) {
                continue;
            }
            let (u, v) = (x as f64 + dx as f64, y as f64 + dy as f64);
            if !sample_into(colour_next, u, v, &mut warped) {
                continue;
            }
            if colour_weight(colour_t.pixel(x, y), &warped) > OCCLUSION_THRESHOLD {
                mask.set(x, y, 0, 1);
            }
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_threshold_sits_at_the_documented_distance() {
        // exp(−50·r) > 0.01 ⇔ r < ln(100)/50 ≈ 0.0921.
        let limit = (100.0f64).ln() / 50.0;
        let just_inside = (limit * 0.99) as f32;
        let just_outside = (limit * 1.01) as f32;
        assert!(
            colour_weight(&[0.5, 0.5, 0.5], &[0.5 + just_inside, 0.5, 0.5]) > OCCLUSION_THRESHOLD
        );
        assert!(
            colour_weight(&[0.5, 0.5, 0.5], &[0.5 + just_outside, 0.5, 0.5]) < OCCLUSION_THRESHOLD
        );
        // The distance is Euclidean over channels, not per channel.
        let per_channel = just_inside / 3f32.sqrt() * 1.2;
        assert!(colour_weight(&[0.0; 3], &[per_channel; 3]) < OCCLUSION_THRESHOLD);
    }

    #[test]
    fn mask_drops_occluded_long_and_outside_correspondences() {
        let colour = Image::from_fn(8, 6, 3, |x, _, c| {
            (x as f32 * 0.01 + c as f32 * 0.1).min(1.0)
        });
        let mut next = colour.clone();
        // Pixel (4, 2) of frame t+1 turns bright: everything sampling it is occluded.
        next.pixel_mut(4, 2).copy_from_slice(&[1.0, 1.0, 1.0]);
        let mut flow = Image::filled(8, 6, 2, 0.0f32);
        flow.set(1, 1, 0, 300.0); // too long
        flow.set(2, 1, 0, f32::NAN); // no correspondence
        flow.set(7, 0, 0, 0.5); // leaves the image
        let mask = occlusion_mask(&colour, &next, &flow);
        assert_eq!(mask.get(0, 0, 0), 1);
        assert_eq!(mask.get(4, 2, 0), 0);
        assert_eq!(mask.get(1, 1, 0), 0);
        assert_eq!(mask.get(2, 1, 0), 0);
        assert_eq!(mask.get(7, 0, 0), 0);
        let kept = mask.data().iter().filter(|&&m| m == 1).count();
        assert_eq!(kept, 48 - 4);
    }

    #[test]
    fn depth_limits() {
        let limits = DepthLimits::new(Some(30.0));
        assert!(limits.accepts_truth(30.0));
        assert!(!limits.accepts_truth(30.5));
        assert!(!limits.accepts_truth(0.0));
        assert!(limits.accepts_prediction(30.5));
        assert!(!limits.accepts_prediction(f32::NAN));
        assert!(DepthLimits::default().accepts_truth(1e6));
        let sintel = DepthLimits::sintel();
        assert!(sintel.accepts_truth(29.9) && !sintel.accepts_truth(30.1));
        assert!(sintel.accepts_prediction(100.0));
    }
}
