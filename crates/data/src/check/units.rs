//! The units and intrinsics part of `tcod check`: what if the depth were millimetres or
//! centimetres, or the focal length twice or half the stored one? Tested like the pose
//! conventions: the reinterpretation that reprojects much better is named. And, where gt/
//! exists, the ratio of input depth to ground truth, per frame, with the outlying frames named.

use super::{median, CheckOptions};
use crate::error::DataError;
use crate::sequence::Sequence;
use nalgebra::Matrix4;
use serde::Serialize;
use tcod_geometry::{is_valid_depth, Intrinsics};

/// A reinterpretation of the stored depth units or camera.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraHypothesis {
    /// Depth stored in millimetres (the true depth is a thousandth).
    DepthInMillimetres,
    /// Depth stored in centimetres.
    DepthInCentimetres,
    /// The true focal length is twice the stored one.
    FocalTwice,
    /// The true focal length is half the stored one.
    FocalHalf,
}

impl CameraHypothesis {
    /// Every hypothesis.
    pub const ALL: [CameraHypothesis; 4] = [
        Self::DepthInMillimetres,
        Self::DepthInCentimetres,
        Self::FocalTwice,
        Self::FocalHalf,
    ];

    /// The factor from stored depth to true depth.
    fn depth_factor(self) -> f64 {
        match self {
            Self::DepthInMillimetres => 1e-3,
            Self::DepthInCentimetres => 1e-2,
            Self::FocalTwice | Self::FocalHalf => 1.0,
        }
    }

    /// The intrinsics under this hypothesis.
    pub fn intrinsics(self, stored: &Intrinsics) -> Intrinsics {
        let k = match self {
            Self::FocalTwice => 2.0,
            Self::FocalHalf => 0.5,
            Self::DepthInMillimetres | Self::DepthInCentimetres => 1.0,
        };
        Intrinsics {
            fx: stored.fx * k,
            fy: stored.fy * k,
            ..*stored
        }
    }

    /// The frame-to-frame motion under this hypothesis. Scaling all depths by `s` is the same,
    /// for relative errors, as scaling the translations by `1 / s`.
    pub fn motion(self, stored: &Matrix4<f64>) -> Matrix4<f64> {
        let mut motion = *stored;
        let scale = 1.0 / self.depth_factor();
        for row in 0..3 {
            motion[(row, 3)] *= scale;
        }
        motion
    }

    /// What to do when this hypothesis explains the data.
    pub fn advice(self) -> &'static str {
        match self {
            Self::DepthInMillimetres => {
                "the depth looks like millimetres stored as metres (or the poses' translations like \
                 metres where the depth is in millimetres); divide the depth by 1000"
            }
            Self::DepthInCentimetres => {
                "the depth looks like centimetres stored as metres; divide the depth by 100"
            }
            Self::FocalTwice => {
                "the focal length looks twice the stored fx, fy (intrinsics of a half-size image?)"
            }
            Self::FocalHalf => {
                "the focal length looks half the stored fx, fy (intrinsics of a double-size image?)"
            }
        }
    }
}

/// The median error of one camera reinterpretation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraHypothesisResult {
    /// The reinterpretation.
    pub hypothesis: CameraHypothesis,
    /// Median relative error `|z − d| / d` under it; `None` when nothing could be compared.
    pub median_reprojection_error: Option<f64>,
    /// How many points were compared under it.
    pub points_compared: usize,
}

/// The warning naming a camera reinterpretation that reprojects much better than the stored
/// values (the rule of the pose conventions) and well in itself (below `max_error`: a focal
/// length off by 1.6 is not "half", and is left to the generic warning).
pub(crate) fn named_camera_hypothesis(
    stored: Option<f64>,
    results: &[CameraHypothesisResult],
    enough_points: usize,
    max_error: f64,
    options: &CheckOptions,
) -> Option<String> {
    if stored.is_some_and(|e| e <= options.convention_floor) {
        return None;
    }
    let (best, error) = results
        .iter()
        .filter(|h| h.points_compared >= enough_points)
        .filter_map(|h| h.median_reprojection_error.map(|e| (h, e)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    if stored.is_some_and(|s| error * options.convention_ratio > s) || error > max_error {
        return None;
    }
    let stored_text = stored.map_or("nothing comparable".to_string(), |e| {
        format!("{:.2}%", e * 100.0)
    });
    Some(format!(
        "{} (median reprojection error {:.2}% that way, {stored_text} as stored)",
        best.hypothesis.advice(),
        error * 100.0
    ))
}

/// Input depth against ground truth.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GroundTruthRatio {
    /// Median over frames of each frame's median `depth / gt` (both valid).
    pub median_ratio: Option<f64>,
    /// Each frame's median ratio (`None`: no pixel valid in both).
    pub frame_ratios: Vec<Option<f64>>,
    /// Frames whose ratio is more than [`OUTLIER_FACTOR`] away from the median, with it.
    pub outlier_frames: Vec<String>,
}

/// How far (as a factor, either way) a frame's depth/gt ratio may be from the sequence's.
pub const OUTLIER_FACTOR: f64 = 1.5;
/// Most pixels sampled per frame for the ratio.
const RATIO_SAMPLES: usize = 20_000;

/// The depth/gt ratios of a sequence with gt/ (every frame), or `None` without gt/ or without
/// depth/ (a render whose estimate is made later has nothing to compare).
pub(crate) fn ground_truth_ratio(seq: &Sequence) -> Result<Option<GroundTruthRatio>, DataError> {
    if !seq.has_gt() || !seq.has_depth() {
        return Ok(None);
    }
    let mut frame_ratios = Vec::with_capacity(seq.frame_count());
    for i in 0..seq.frame_count() {
        let depth = seq.read_depth(i)?;
        let Some(gt) = seq.read_gt(i)? else {
            return Ok(None);
        };
        let step = depth.data().len().div_ceil(RATIO_SAMPLES).max(1);
        let mut ratios: Vec<f32> = depth
            .data()
            .iter()
            .zip(gt.data())
            .step_by(step)
            .filter(|(d, g)| is_valid_depth(**d) && is_valid_depth(**g))
            .map(|(d, g)| d / g)
            .filter(|r| r.is_finite())
            .collect();
        frame_ratios.push(median(&mut ratios));
    }
    let mut known: Vec<f32> = frame_ratios.iter().flatten().map(|&r| r as f32).collect();
    let median_ratio = median(&mut known);
    let outlier_frames = match median_ratio {
        Some(m) if m > 0.0 => frame_ratios
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_some_and(|r| r / m > OUTLIER_FACTOR || m / r > OUTLIER_FACTOR))
            .map(|(i, r)| format!("{} ({:.3}×)", seq.frame_name(i), r.unwrap_or(0.0)))
            .collect(),
        _ => Vec::new(),
    };
    Ok(Some(GroundTruthRatio {
        median_ratio,
        frame_ratios,
        outlier_frames,
    }))
}

/// Warnings about the depth/gt ratio: units of the whole sequence, and outlying frames.
pub(crate) fn ratio_warnings(ratio: &GroundTruthRatio) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(m) = ratio.median_ratio {
        if !(1.0 / OUTLIER_FACTOR..=OUTLIER_FACTOR).contains(&m) {
            let unit = [
                (1000.0, " (millimetres?)"),
                (100.0, " (centimetres?)"),
                (1e-3, " (the ground truth in millimetres?)"),
                (1e-2, " (the ground truth in centimetres?)"),
            ]
            .iter()
            .find(|(f, _)| (m / f).max(f / m) < 1.3)
            .map_or("", |(_, name)| name);
            warnings.push(format!(
                "the input depth is {m:.3}× the ground truth (median over frames){unit}; depth/ and \
                 gt/ must both be metres"
            ));
        }
    }
    if !ratio.outlier_frames.is_empty() {
        warnings.push(format!(
            "{} frame(s) have input depth at another scale to the ground truth than the rest \
             (depth/gt ratio more than {OUTLIER_FACTOR}× away from the median): {}",
            ratio.outlier_frames.len(),
            ratio
                .outlier_frames
                .iter()
                .take(10)
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    warnings
}
