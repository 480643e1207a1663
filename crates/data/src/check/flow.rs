//! The flow part of the check: does `flow/` agree with the rigid motion the poses and depth give?
//!
//! For up to [`FlowCheckOptions::max_frames`] frames `t` (spread evenly), the rigid flow
//! `t → t+1` of the static scene is computed with [`rigid_flow`] from the depth the reprojection
//! check uses and the stored poses, and compared with the stored flow on static pixels whose
//! rigid target lies inside frame `t+1` and whose stored flow is known (finite, below 10⁹ in
//! magnitude, the Middlebury "unknown" mark). The endpoint error is the length of the difference
//! in pixels; its median is reported. The same is done with the stored flow negated: when that
//! fits much better, the file holds backward flow `t+1 → t`.

use super::load_frame_depth;
use crate::error::DataError;
use crate::sequence::Sequence;
use serde::Serialize;
use tcod_geometry::flow::rigid_flow;

/// Stored flow at or above this magnitude means "unknown" (Middlebury convention).
pub const UNKNOWN_FLOW_THRESHOLD: f32 = 1e9;

/// Settings of the flow comparison.
#[derive(Clone, Debug)]
pub struct FlowCheckOptions {
    /// Most frames whose flow is compared (16).
    pub max_frames: usize,
    /// Median endpoint error in pixels above which to warn (1.0).
    pub max_error_px: f64,
    /// Median rigid motion in pixels below which the direction of the flow is not judged (0.5).
    pub min_motion_px: f64,
}

impl Default for FlowCheckOptions {
    fn default() -> Self {
        Self {
            max_frames: 16,
            max_error_px: 1.0,
            min_motion_px: 0.5,
        }
    }
}

/// What the flow comparison found.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlowReport {
    /// Number of frames whose flow was compared.
    pub frames_compared: usize,
    /// Number of pixels compared, over all frames.
    pub pixels_compared: usize,
    /// Median endpoint error between the stored and the rigid flow, pixels.
    pub median_endpoint_error: Option<f64>,
    /// The same with the stored flow negated.
    pub median_endpoint_error_negated: Option<f64>,
    /// Median length of the rigid flow, pixels: how much there was to see.
    pub median_rigid_motion: Option<f64>,
}

impl FlowReport {
    /// The warning this comparison calls for, if any.
    pub fn warning(&self, options: &FlowCheckOptions) -> Option<String> {
        let error = self.median_endpoint_error?;
        let moving = self
            .median_rigid_motion
            .is_some_and(|m| m >= options.min_motion_px);
        if let (true, Some(negated)) = (moving, self.median_endpoint_error_negated) {
            if negated * 2.0 < error && error > options.max_error_px {
                return Some(format!(
                    "flow looks like backward flow (t+1 -> t): negated it matches the static scene's \
                     motion within {negated:.2} px, as stored it is {error:.2} px off; flow/<name>.flo \
                     must hold the forward flow t -> t+1"
                ));
            }
        }
        (error > options.max_error_px).then(|| {
            format!(
                "flow does not match the rigid motion of the static scene: median endpoint error \
                 {error:.2} px (above {:.1} px) over {} pixels of {} frames",
                options.max_error_px, self.pixels_compared, self.frames_compared
            )
        })
    }
}

/// Compares `flow/` with the rigid flow of the static scene (see the module docs); `None` when
/// the sequence has no flow.
pub(super) fn compare_flow(
    seq: &Sequence,
    options: &FlowCheckOptions,
) -> Result<Option<FlowReport>, DataError> {
    if !seq.has_flow() || seq.frame_count() < 2 {
        return Ok(None);
    }
    let candidates = seq.frame_count() - 1;
    let count = options.max_frames.min(candidates);
    let mut frames: Vec<usize> = (0..count).map(|k| k * candidates / count.max(1)).collect();
    frames.dedup();
    let (width, height) = seq.size();
    let intrinsics = seq.intrinsics();
    let mut errors = Vec::new();
    let mut negated_errors = Vec::new();
    let mut motions = Vec::new();
    let mut frames_compared = 0;
    for &t in &frames {
        let Some(flow) = seq.read_flow(t)? else {
            continue;
        };
        let frame = load_frame_depth(seq, t)?;
        let rigid = rigid_flow(
            &frame.depth,
            intrinsics,
            seq.pose(t),
            intrinsics,
            seq.pose(t + 1),
        );
        frames_compared += 1;
        for y in 0..height {
            for x in 0..width {
                if rigid.valid.get(x, y, 0) == 0 || !frame.is_static(x, y) {
                    continue;
                }
                let (ru, rv) = (
                    rigid.flow.get(x, y, 0) as f64,
                    rigid.flow.get(x, y, 1) as f64,
                );
                let (tu, tv) = (x as f64 + ru, y as f64 + rv);
                let inside =
                    tu > -0.5 && tv > -0.5 && tu < width as f64 - 0.5 && tv < height as f64 - 0.5;
                let (fu, fv) = (flow.get(x, y, 0), flow.get(x, y, 1));
                let known = fu.is_finite()
                    && fv.is_finite()
                    && fu.abs() < UNKNOWN_FLOW_THRESHOLD
                    && fv.abs() < UNKNOWN_FLOW_THRESHOLD;
                if !inside || !known {
                    continue;
                }
                let (fu, fv) = (fu as f64, fv as f64);
                errors.push((fu - ru).hypot(fv - rv) as f32);
                negated_errors.push((-fu - ru).hypot(-fv - rv) as f32);
                motions.push(ru.hypot(rv) as f32);
            }
        }
    }
    Ok(Some(FlowReport {
        frames_compared,
        pixels_compared: errors.len(),
        median_endpoint_error: super::median(&mut errors),
        median_endpoint_error_negated: super::median(&mut negated_errors),
        median_rigid_motion: super::median(&mut motions),
    }))
}
