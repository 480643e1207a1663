//! TAE, the temporal alignment error of Video Depth Anything (its `benchmark/eval/eval_tae.py`;
//! docs/method.md §5), beside the paper's metrics.
//!
//! 1. One least-squares scale and shift of the prediction's inverse depth against the ground
//!    truth's, over all pixels of the sequence with `1e-3 < g < max depth` and a valid
//!    prediction ([`TaeFitAccumulator`]); whatever alignment the other metrics use.
//! 2. The aligned inverse depth is clipped at 1e-3, inverted, and clipped to
//!    `[1e-3, max depth]` ([`TaeFit::apply`]).
//! 3. For each adjacent pair every pixel of frame i with a prediction is unprojected, moved by
//!    the relative pose into frame i+1, projected, rounded to the nearest pixel and written
//!    into an empty map with **no z-buffer**: the last write in row-major pixel order wins
//!    ([`project_into`]). `e_fwd` is the mean of `|D_{i+1} − D_proj| / D_{i+1}` where both
//!    are positive; `e_bwd` likewise from i+1 to i.
//! 4. `TAE = 100 · Σ (e_fwd + e_bwd) / (2 (N − 1))`.
//!
//! **TAE against OPW.** OPW warps along optical flow (ground truth or TV-L1) and compares the
//! prediction with the warped next prediction only where the colours agree (occlusion mask);
//! TAE moves points by the camera poses alone, with no occlusion or colour mask, so moving
//! objects and disocclusions count as error (TAE of exact ground truth is not 0 in a dynamic
//! scene), and it is relative (AbsRel) where OPW is in metres. Both compare the prediction with
//! itself, never with the ground truth, which TAE uses only to fix its one alignment.

use crate::frames::{EvalError, FrameSource};
use crate::masks::DepthLimits;
use tcod_geometry::{is_valid_depth, DepthMap, Intrinsics, Pose};

/// The smallest inverse depth and depth TAE keeps (its clipping bound).
pub const TAE_EPSILON: f64 = 1e-3;

/// Inverse depth `1/d' = scale/d + shift` of the whole sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaeFit {
    pub scale: f64,
    pub shift: f64,
    /// The upper clipping bound of the aligned depth (`--max-depth`), if any.
    pub max_depth: Option<f64>,
}

impl TaeFit {
    /// The aligned, clipped depth of a prediction; invalid predictions stay 0.
    pub fn apply(&self, prediction: &DepthMap) -> DepthMap {
        prediction.map(|&d| {
            if !is_valid_depth(d) {
                return 0.0;
            }
            let inverse = (self.scale / d as f64 + self.shift).max(TAE_EPSILON);
            let depth = (1.0 / inverse).max(TAE_EPSILON);
            self.max_depth.map_or(depth, |m| depth.min(m)) as f32
        })
    }
}

/// Running sums of the sequence-wide least-squares fit, centred on the first sample so that
/// hundreds of thousands of pixels add up without losing the small terms.
#[derive(Clone, Debug, Default)]
pub struct TaeFitAccumulator {
    count: u64,
    origin: (f64, f64),
    sx: f64,
    sy: f64,
    sxx: f64,
    sxy: f64,
}

impl TaeFitAccumulator {
    /// Adds the pixels of one frame with `1e-3 < g < max depth` and a valid prediction.
    pub fn add_frame(&mut self, prediction: &DepthMap, truth: &DepthMap, limits: &DepthLimits) {
        for (&d, &g) in prediction.data().iter().zip(truth.data()) {
            let below_limit = limits.max_depth.is_none_or(|m| g < m);
            // Compared in f32, as the reference compares its float32 maps.
            if !(is_valid_depth(d) && g > TAE_EPSILON as f32 && below_limit) {
                continue;
            }
            let (x, y) = (1.0 / d as f64, 1.0 / g as f64);
            if self.count == 0 {
                self.origin = (x, y);
            }
            let (dx, dy) = (x - self.origin.0, y - self.origin.1);
            self.count += 1;
            self.sx += dx;
            self.sy += dy;
            self.sxx += dx * dx;
            self.sxy += dx * dy;
        }
    }

    /// The fit, or `None` without pixels. Where the prediction's inverse depth is constant
    /// over them (a fronto-parallel plane) every scale and shift with `scale·x + shift = mean y`
    /// fits equally well; the scale alone is taken then.
    pub fn finish(&self, limits: &DepthLimits) -> Option<TaeFit> {
        if self.count == 0 {
            return None;
        }
        let n = self.count as f64;
        let (ox, oy) = self.origin;
        let variance = self.sxx - self.sx * self.sx / n;
        let (scale, shift) = if self.count >= 2 && variance > 1e-12 * self.sxx.max(ox * ox * n) {
            let scale = (self.sxy - self.sx * self.sy / n) / variance;
            // The shift in centred coordinates, then moved back to the origin.
            (scale, (self.sy - scale * self.sx) / n + oy - scale * ox)
        } else {
            let sum_x = n * ox + self.sx;
            let sum_y = n * oy + self.sy;
            if sum_x <= 0.0 {
                return None;
            }
            (sum_y / sum_x, 0.0)
        };
        Some(TaeFit {
            scale,
            shift,
            max_depth: limits.max_depth.map(f64::from),
        })
    }
}

/// Frame `from`'s depth moved into frame `to`: each valid pixel unprojected, transformed,
/// projected, rounded to the nearest pixel (halves to even, as `torch.round`) and written with
/// its new z, with no z-buffer (row-major order, the last write wins); 0 where nothing lands.
pub fn project_into(depth: &DepthMap, intrinsics: &Intrinsics, from: &Pose, to: &Pose) -> DepthMap {
    let (w, h) = depth.size();
    let motion = to.world_to_camera() * from.camera_to_world();
    let rotation = motion.fixed_view::<3, 3>(0, 0).into_owned();
    let translation = motion.fixed_view::<3, 1>(0, 3).into_owned();
    let mut projected = DepthMap::new(w, h, 1);
    for y in 0..h {
        for x in 0..w {
            let z = depth.get(x, y, 0);
            if !is_valid_depth(z) {
                continue;
            }
            let point = rotation * intrinsics.unproject(x as f64, y as f64, z as f64) + translation;
            let Some((u, v, new_z)) = intrinsics.project(&point) else {
                continue;
            };
            let (u, v) = (u.round_ties_even(), v.round_ties_even());
            if u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64 {
                projected.set(u as usize, v as usize, 0, new_z as f32);
            }
        }
    }
    projected
}

/// Mean `|target − projected| / target` over the pixels where both are positive; `None` when
/// there is no such pixel.
pub fn projected_abs_rel(target: &DepthMap, projected: &DepthMap) -> Option<f64> {
    let (sum, count) = target
        .data()
        .iter()
        .zip(projected.data())
        .filter(|&(&t, &p)| t > 0.0 && p > 0.0)
        .fold((0.0, 0usize), |(sum, count), (&t, &p)| {
            (sum + ((t - p) as f64).abs() / t as f64, count + 1)
        });
    (count > 0).then(|| sum / count as f64)
}

/// `e_fwd + e_bwd` of one pair of aligned depth maps; `None` when a direction has no pixel to
/// compare (the frames do not overlap).
pub fn pair_error(
    first: &DepthMap,
    second: &DepthMap,
    intrinsics: &Intrinsics,
    first_pose: &Pose,
    second_pose: &Pose,
) -> Option<f64> {
    let forward = projected_abs_rel(
        second,
        &project_into(first, intrinsics, first_pose, second_pose),
    )?;
    let backward = projected_abs_rel(
        first,
        &project_into(second, intrinsics, second_pose, first_pose),
    )?;
    Some(forward + backward)
}

/// Sums the pair errors of a sequence of aligned frames into TAE.
#[derive(Clone, Debug, Default)]
pub struct TaeAccumulator {
    sum: f64,
    pairs: usize,
    /// Pairs with nothing to compare in one direction (named by the caller).
    pub empty_pairs: usize,
}

impl TaeAccumulator {
    /// Adds one pair's `e_fwd + e_bwd` (`None`: no overlap).
    pub fn add(&mut self, pair: Option<f64>) {
        self.pairs += 1;
        match pair {
            Some(error) => self.sum += error,
            None => self.empty_pairs += 1,
        }
    }

    /// `100 · Σ (e_fwd + e_bwd) / (2 (N − 1))`; `None` without pairs or when any pair had
    /// nothing to compare (TAE is then undefined, not small).
    pub fn finish(&self) -> Option<f64> {
        (self.pairs > 0 && self.empty_pairs == 0)
            .then(|| 100.0 * self.sum / (2.0 * self.pairs as f64))
    }
}

/// TAE of a source's predictions with `fit` already found: the pass over the frame pairs.
pub fn tae_over_pairs(source: &dyn FrameSource, fit: &TaeFit) -> Result<Option<f64>, EvalError> {
    let intrinsics = source.intrinsics();
    let mut tae = TaeAccumulator::default();
    let mut previous = source.frame(0)?;
    let mut previous_depth = fit.apply(&previous.prediction);
    for index in 1..source.frame_count() {
        let current = source.frame(index)?;
        let depth = fit.apply(&current.prediction);
        tae.add(pair_error(
            &previous_depth,
            &depth,
            &intrinsics,
            &previous.pose,
            &current.pose,
        ));
        (previous, previous_depth) = (current, depth);
    }
    Ok(tae.finish())
}

/// TAE of a source's predictions alone (both passes: the fit, then the pairs); `None` when
/// the fit or a pair is undefined.
pub fn sequence_tae(
    source: &dyn FrameSource,
    limits: &DepthLimits,
) -> Result<Option<f64>, EvalError> {
    let n = source.frame_count();
    if n < 2 {
        return Err(EvalError::TooFewFrames(n));
    }
    let mut fit = TaeFitAccumulator::default();
    for index in 0..n {
        let frame = source.frame(index)?;
        if frame.prediction.size() != frame.truth.size() {
            return Err(EvalError::Shape {
                frame: frame.name,
                what: "the ground truth",
                expected: (frame.prediction.width(), frame.prediction.height(), 1),
                found: (
                    frame.truth.width(),
                    frame.truth.height(),
                    frame.truth.channels(),
                ),
            });
        }
        fit.add_frame(&frame.prediction, &frame.truth, limits);
    }
    match fit.finish(limits) {
        Some(fit) => tae_over_pairs(source, &fit),
        None => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use tcod_geometry::Image;

    fn shifted(tx: f64) -> Pose {
        Pose::from_rotation_translation(Matrix3::identity(), Vector3::new(tx, 0.0, 0.0))
    }

    /// TAE of already aligned frames, with identity fit.
    fn tae_of(frames: &[DepthMap], poses: &[Pose], k: &Intrinsics) -> Option<f64> {
        let mut tae = TaeAccumulator::default();
        for i in 1..frames.len() {
            tae.add(pair_error(
                &frames[i - 1],
                &frames[i],
                k,
                &poses[i - 1],
                &poses[i],
            ));
        }
        tae.finish()
    }

    #[test]
    fn a_fronto_parallel_plane_under_a_whole_pixel_shift_has_zero_tae() {
        // fx·t/z = 32·0.125/2 = 2 px per frame: every projection lands on a pixel centre.
        let k = Intrinsics::new(32.0, 32.0, 15.5, 11.5).unwrap();
        let frames: Vec<DepthMap> = (0..4).map(|_| Image::filled(32, 24, 1, 2.0f32)).collect();
        let poses: Vec<Pose> = (0..4).map(|t| shifted(-0.125 * t as f64)).collect();
        assert_eq!(tae_of(&frames, &poses, &k), Some(0.0));
        // The whole definition, its own (here degenerate: a constant) fit included, on exact
        // ground truth, and on a prediction off by a sequence-wide factor.
        for factor in [1.0f32, 3.0] {
            let source = crate::frames::InMemoryFrames {
                intrinsics: k,
                frames: (0..4)
                    .map(|t| crate::frames::EvalFrame {
                        name: format!("{t}"),
                        colour: Image::filled(32, 24, 3, 0.5),
                        prediction: frames[t].map(|&g| g * factor),
                        truth: frames[t].clone(),
                        flow: None,
                        pose: poses[t],
                    })
                    .collect(),
            };
            let tae = sequence_tae(&source, &DepthLimits::default()).unwrap();
            assert!(tae.is_some_and(|tae| tae.abs() < 1e-9), "{factor}: {tae:?}");
        }
        // A per-frame flicker is not: frame 1 is 10 % too far.
        let mut flicker = frames.clone();
        flicker[1] = Image::filled(32, 24, 1, 2.2f32);
        let tae = tae_of(&flicker, &poses, &k).unwrap();
        // Pairs (0,1) and (1,2) each give |2.2−2|/2.2 + |2−2.2|/2 = 0.0909 + 0.1.
        let expected = 100.0 * 2.0 * (0.2 / 2.2 + 0.1) / 6.0;
        assert!((tae - expected).abs() < 1e-5, "{tae} vs {expected}");
    }

    #[test]
    fn a_two_frame_three_by_three_case_by_hand() {
        // fx = 1, principal point at the centre pixel, the second camera 1 m to the right of
        // the first (world-to-camera translation −1): a point at depth z moves 1/z px left.
        let k = Intrinsics::new(1.0, 1.0, 1.0, 1.0).unwrap();
        let poses = [Pose::identity(), shifted(-1.0)];
        // Frame 0: column 0 at 1 m (moves a whole pixel left: off the image), columns 1 and 2
        // at 1 m, except (2, 0) at 0.5 m, which moves two pixels, onto (0, 0) — the same
        // target as nothing else; (1, 1) is invalid (0).
        #[rustfmt::skip]
        let first = Image::from_vec(3, 3, 1, vec![
            1.0, 1.0, 0.5,
            1.0, 0.0, 1.0,
            1.0, 1.0, 1.0,
        ]).unwrap();
        // Forward: (1,0)→(0,0) z 1, then (2,0)→(0,0) z 0.5: the later write wins → 0.5.
        // (2,1)→(1,1) 1; (1,2)→(0,2) 1; (2,2)→(1,2) 1; column 0 leaves the image.
        let forward = project_into(&first, &k, &poses[0], &poses[1]);
        #[rustfmt::skip]
        assert_eq!(forward.data(), &[
            0.5, 0.0, 0.0,
            0.0, 1.0, 0.0,
            1.0, 1.0, 0.0,
        ]);
        #[rustfmt::skip]
        let second = Image::from_vec(3, 3, 1, vec![
            2.0, 1.0, 1.0,
            1.0, 1.25, 1.0,
            1.0, 1.0, 1.0,
        ]).unwrap();
        // e_fwd over (0,0), (1,1), (0,2), (1,2): |2−0.5|/2, |1.25−1|/1.25, 0, 0.
        let e_forward = (0.75 + 0.2) / 4.0;
        assert_eq!(
            projected_abs_rel(&second, &forward),
            Some(e_forward),
            "forward"
        );
        // Backward the points move right by 1/z px: (0,0) at 2 m moves 0.5 px, which rounds
        // to even: x 0.5 → 0 (stays on (0,0)); z = 2 → 2 (the translation is sideways).
        // (1,0)→(2,0) 1; (2,0) leaves; (0,1)→(1,1) 1; (1,1) at 1.25 moves 0.8 → (2,1) 1.25;
        // (0,2)→(1,2) 1; (1,2)→(2,2) 1; column 2 leaves.
        let backward = project_into(&second, &k, &poses[1], &poses[0]);
        #[rustfmt::skip]
        assert_eq!(backward.data(), &[
            2.0, 0.0, 1.0,
            0.0, 1.0, 1.25,
            0.0, 1.0, 1.0,
        ]);
        // e_bwd against the first frame where both are positive: (0,0) |1−2|/1 = 1,
        // (2,0) |0.5−1|/0.5 = 1, (2,1) |1−1.25|/1 = 0.25, (1,2) 0, (2,2) 0; (1,1) is invalid.
        let e_backward = (1.0 + 1.0 + 0.25) / 5.0;
        assert_eq!(
            projected_abs_rel(&first, &backward),
            Some(e_backward),
            "backward"
        );
        let tae = tae_of(&[first, second], &poses, &k).unwrap();
        assert!((tae - 100.0 * (e_forward + e_backward) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn the_fit_undoes_a_sequence_wide_scale_and_shift_and_clips() {
        let truth = Image::from_fn(8, 6, 1, |x, y, _| 1.0 + 0.25 * x as f32 + 0.1 * y as f32);
        // Inverse depth of the prediction: (1/g − 0.05) / 2.
        let prediction = truth.map(|&g| 1.0 / ((1.0 / g - 0.05) / 2.0));
        let limits = DepthLimits::default();
        let mut fit = TaeFitAccumulator::default();
        fit.add_frame(&prediction, &truth, &limits);
        let fit = fit.finish(&limits).unwrap();
        assert!((fit.scale - 2.0).abs() < 1e-4 && (fit.shift - 0.05).abs() < 1e-5);
        let aligned = fit.apply(&prediction);
        for (a, g) in aligned.data().iter().zip(truth.data()) {
            assert!((a - g).abs() < 1e-4 * g, "{a} vs {g}");
        }
        // Clipping: a negative aligned inverse depth becomes 1/1e-3, then the depth limit.
        let wild = TaeFit {
            scale: -1.0,
            shift: 0.0,
            max_depth: Some(50.0),
        };
        assert_eq!(wild.apply(&Image::filled(1, 1, 1, 2.0)).data(), &[50.0]);
        let unlimited = TaeFit {
            max_depth: None,
            ..wild
        };
        assert_eq!(
            unlimited.apply(&Image::filled(1, 1, 1, 2.0)).data(),
            &[1000.0]
        );
        // Ground truth at or below 1e-3 and beyond the limit is left out of the fit.
        let mut none = TaeFitAccumulator::default();
        none.add_frame(
            &Image::filled(2, 1, 1, 1.0),
            &Image::from_vec(2, 1, 1, vec![1e-3, 60.0]).unwrap(),
            &DepthLimits::new(Some(50.0)),
        );
        assert!(none.finish(&limits).is_none());
    }

    #[test]
    fn frames_that_do_not_overlap_leave_tae_undefined() {
        let k = Intrinsics::new(8.0, 8.0, 3.5, 3.5).unwrap();
        let frames = [
            Image::filled(8, 8, 1, 1.0f32),
            Image::filled(8, 8, 1, 1.0f32),
        ];
        let poses = [Pose::identity(), shifted(-5.0)];
        assert_eq!(tae_of(&frames, &poses, &k), None);
    }
}
