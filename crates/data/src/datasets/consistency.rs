//! Reprojection consistency of depth between frames, used to decide what a data set leaves
//! unsaid: the pose direction and axes of FlyingThings3D, the metric scale of a COLMAP model.
//!
//! The error of a pair (a, b): back-project a subsample of frame a's valid pixels, move them
//! into frame b with the poses and compare their z with frame b's depth there (bilinear, all
//! four neighbours valid): `|z − d| / d`. The pooled median over all pairs ignores the minority
//! of occluded, disoccluded and moving pixels.

use tcod_geometry::sampling::sample_depth;
use tcod_geometry::{is_valid_depth, DepthMap, Intrinsics, Pose};

/// Points compared per pair at most (every k-th valid pixel).
pub const POINTS_PER_PAIR: usize = 20_000;
/// Fewer landed points than this and the pair says nothing.
pub const MIN_POINTS: usize = 200;
/// A hypothesis is "clearly best" when the runner-up's error is at least this many times its.
pub const CLEAR_RATIO: f64 = 1.5;

/// Relative errors of frame `a`'s depth reprojected into frame `b`.
pub fn pair_errors(
    depth_a: &DepthMap,
    depth_b: &DepthMap,
    intrinsics: &Intrinsics,
    pose_a: &Pose,
    pose_b: &Pose,
) -> Vec<f32> {
    let valid = depth_a
        .data()
        .iter()
        .filter(|&&d| is_valid_depth(d))
        .count();
    let step = valid.div_ceil(POINTS_PER_PAIR).max(1);
    let relative = pose_a.relative_to(pose_b);
    let width = depth_a.width();
    let mut errors = Vec::with_capacity(valid / step + 1);
    for (i, &z) in depth_a
        .data()
        .iter()
        .enumerate()
        .filter(|(_, &d)| is_valid_depth(d))
        .step_by(step)
    {
        let p = intrinsics.unproject((i % width) as f64, (i / width) as f64, z as f64);
        let q = relative.transform_point(&nalgebra::Point3::from(p)).coords;
        let Some((u, v, zb)) = intrinsics.project(&q) else {
            continue;
        };
        if let Some(d) = sample_depth(depth_b, u, v) {
            errors.push(((zb - d as f64).abs() / d as f64) as f32);
        }
    }
    errors
}

/// The pooled median relative error over `pairs` of frame indices, or `None` when fewer than
/// [`MIN_POINTS`] points landed in all.
pub fn median_error(
    depths: &[DepthMap],
    poses: &[Pose],
    intrinsics: &Intrinsics,
    pairs: &[(usize, usize)],
) -> Option<f64> {
    let mut all = Vec::new();
    for &(a, b) in pairs {
        all.extend(pair_errors(
            &depths[a], &depths[b], intrinsics, &poses[a], &poses[b],
        ));
    }
    median(&mut all)
}

/// The mean over `pairs` of the relative errors capped at `cap`: smoother in the poses than
/// the median (which steps from point to point), and still robust to outliers.
pub fn capped_mean_error(
    depths: &[DepthMap],
    poses: &[Pose],
    intrinsics: &Intrinsics,
    pairs: &[(usize, usize)],
    cap: f32,
) -> Option<f64> {
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for &(a, b) in pairs {
        for e in pair_errors(&depths[a], &depths[b], intrinsics, &poses[a], &poses[b]) {
            sum += e.min(cap) as f64;
            count += 1;
        }
    }
    (count >= MIN_POINTS).then(|| sum / count as f64)
}

/// The check's median, once at least [`MIN_POINTS`] points landed.
fn median(values: &mut [f32]) -> Option<f64> {
    if values.len() < MIN_POINTS {
        return None;
    }
    crate::check::median(values)
}

/// The scores of competing pose interpretations and the one chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice<H> {
    /// Every candidate with its median error (`None`: nothing landed), in the order given.
    pub scores: Vec<(H, Option<f64>)>,
    /// Index into `scores` of the lowest error.
    pub best: usize,
    /// Whether the runner-up is at least [`CLEAR_RATIO`] times worse.
    pub clear: bool,
}

/// Scores each candidate set of poses on the same depth maps and picks the most consistent;
/// `None` when no candidate could be scored at all.
pub fn choose<H: Copy>(
    candidates: &[(H, Vec<Pose>)],
    depths: &[DepthMap],
    intrinsics: &Intrinsics,
    pairs: &[(usize, usize)],
) -> Option<Choice<H>> {
    let scores: Vec<(H, Option<f64>)> = candidates
        .iter()
        .map(|(h, poses)| (*h, median_error(depths, poses, intrinsics, pairs)))
        .collect();
    let key = |s: &Option<f64>| s.unwrap_or(f64::INFINITY);
    let best =
        (0..scores.len()).min_by(|&a, &b| key(&scores[a].1).total_cmp(&key(&scores[b].1)))?;
    let best_error = scores[best].1?;
    let runner_up = scores
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != best)
        .map(|(_, s)| key(&s.1))
        .fold(f64::INFINITY, f64::min);
    // A perfect fit (error 0) beats anything that is not perfect too.
    let clear = runner_up >= CLEAR_RATIO * best_error && runner_up > best_error;
    Some(Choice {
        scores,
        best,
        clear,
    })
}

/// Multiplies the translation of every pose by `scale` (the world grows by `scale`).
pub fn scale_translations(poses: &[Pose], scale: f64) -> Vec<Pose> {
    poses
        .iter()
        .map(|p| Pose::from_rotation_translation(p.rotation(), p.translation() * scale))
        .collect()
}

/// The factor `s` on the poses' translations that makes the depth maps most consistent
/// (COLMAP models have an arbitrary scale), searched over 10⁻³…10³: a log grid, then golden
/// section on the best bracket, minimising the mean relative error capped at 5 %. Returns
/// `(s, median error at s)`, or `None` when nothing lands.
pub fn best_translation_scale(
    depths: &[DepthMap],
    poses: &[Pose],
    intrinsics: &Intrinsics,
    pairs: &[(usize, usize)],
) -> Option<(f64, f64)> {
    let error_at = |log_s: f64| {
        capped_mean_error(
            depths,
            &scale_translations(poses, 10f64.powf(log_s)),
            intrinsics,
            pairs,
            0.05,
        )
        .unwrap_or(f64::INFINITY)
    };
    let grid: Vec<f64> = (0..=48).map(|i| -3.0 + i as f64 * 0.125).collect();
    let errors: Vec<f64> = grid.iter().map(|&g| error_at(g)).collect();
    let best = (0..grid.len()).min_by(|&a, &b| errors[a].total_cmp(&errors[b]))?;
    if !errors[best].is_finite() {
        return None;
    }
    let (mut lo, mut hi) = (grid[best] - 0.125, grid[best] + 0.125);
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = hi - ratio * (hi - lo);
    let mut d = lo + ratio * (hi - lo);
    let (mut fc, mut fd) = (error_at(c), error_at(d));
    for _ in 0..30 {
        if fc <= fd {
            hi = d;
            d = c;
            fd = fc;
            c = hi - ratio * (hi - lo);
            fc = error_at(c);
        } else {
            lo = c;
            c = d;
            fc = fd;
            d = lo + ratio * (hi - lo);
            fd = error_at(d);
        }
    }
    let (log_s, error) = if fc <= fd { (c, fc) } else { (d, fd) };
    let log_s = if error <= errors[best] {
        log_s
    } else {
        grid[best]
    };
    let scale = 10f64.powf(log_s);
    let median = median_error(depths, &scale_translations(poses, scale), intrinsics, pairs)?;
    Some((scale, median))
}

/// The smallest uncertainty granted a scale estimate, in log10 (a factor of 1.0023): below it
/// a correction is never applied, as no depth map pins a scale that closely.
pub const MIN_LOG_SCALE_NOISE: f64 = 1e-3;

/// A scale estimated for the translations, with what it would change and how sure it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleEstimate {
    /// The most consistent factor, over all pairs at once.
    pub scale: f64,
    /// The median error at the data's own scale (1), `None` when nothing landed there.
    pub error_before: Option<f64>,
    /// The median error at `scale`.
    pub error_after: f64,
    /// The standard error of log10(`scale`), from the spread of the pairs' own estimates
    /// (robust: 1.4826 × their median absolute deviation / √pairs), at least
    /// [`MIN_LOG_SCALE_NOISE`]; `None` when fewer than two pairs could be estimated.
    pub log_noise: Option<f64>,
    /// The pairs that gave an estimate of their own.
    pub pairs: usize,
}

impl ScaleEstimate {
    /// Whether the estimate should replace the data's own scale: it must lie further from 1
    /// than twice its own noise (when the pairs tell it), and lower the error clearly, by
    /// [`CLEAR_RATIO`], as a model already in the depth's unit sits at the error floor of its
    /// depth maps where a slightly different factor may score a hair better. Otherwise the data's
    /// values are kept.
    pub fn improves(&self) -> bool {
        let clearly_lower = self
            .error_before
            .is_none_or(|before| CLEAR_RATIO * self.error_after < before);
        let beyond_noise = self
            .log_noise
            .is_none_or(|noise| self.scale.log10().abs() > 2.0 * noise);
        clearly_lower && beyond_noise
    }
}

/// [`best_translation_scale`] over all `pairs`, with its confidence from each pair's own
/// estimate and the error at the data's own scale; `None` when nothing lands.
pub fn estimate_translation_scale(
    depths: &[DepthMap],
    poses: &[Pose],
    intrinsics: &Intrinsics,
    pairs: &[(usize, usize)],
) -> Option<ScaleEstimate> {
    let (scale, error_after) = best_translation_scale(depths, poses, intrinsics, pairs)?;
    let logs: Vec<f64> = pairs
        .iter()
        .filter_map(|pair| best_translation_scale(depths, poses, intrinsics, &[*pair]))
        .map(|(s, _)| s.log10())
        .collect();
    let log_noise = (logs.len() >= 2).then(|| {
        let centre = scale.log10();
        let mut deviations: Vec<f64> = logs.iter().map(|l| (l - centre).abs()).collect();
        deviations.sort_by(f64::total_cmp);
        let mad = deviations[deviations.len() / 2];
        (1.4826 * mad / (logs.len() as f64).sqrt()).max(MIN_LOG_SCALE_NOISE)
    });
    Some(ScaleEstimate {
        scale,
        error_before: median_error(depths, poses, intrinsics, pairs),
        error_after,
        log_noise,
        pairs: logs.len(),
    })
}

/// Pairs of the first `frames` frames worth comparing: each with the next one and with the one
/// two later (when they exist).
pub fn leading_pairs(frames: usize) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    for a in 0..frames {
        for gap in [1, 2] {
            if a + gap < frames {
                pairs.push((a, a + gap));
            }
        }
    }
    pairs
}
