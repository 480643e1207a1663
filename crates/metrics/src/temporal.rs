//! Temporal consistency of a depth video (paper §4.4, docs/method.md §5): OPW, RTC, SC, TCC and TCM,
//! each computed per frame pair (t, t+1); a sequence's value is the mean over its pairs.

use crate::masks::{occlusion_mask, DepthLimits};
use crate::ssim::{ssim, SsimError};
use tcod_geometry::flow::rigid_flow;
use tcod_geometry::sampling::sample_depth;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// RTC counts a pixel as consistent when `max(d_w/d, d/d_w)` is below this.
pub const RTC_TAU: f64 = 1.01;

/// What one frame pair contributes to OPW (or SC) and RTC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairWarpStats {
    /// Masked mean of `|d_w^{t+1} − d_t|`, metres.
    pub mean_abs_change: f64,
    /// Masked fraction with `max(d_w/d_t, d_t/d_w) < τ`.
    pub consistent_fraction: f64,
    /// How many pixels the mask kept.
    pub pixels: usize,
}

/// Warps `depth_next` back into frame t along `flow` (two channels on frame t's grid, pointing
/// into frame t+1; non-finite = no correspondence) and compares it with `depth_t` over the
/// pair's mask: occlusion by colour, flow ≤ 250 px, valid `d_t` and a valid bilinear `d_w`
/// (all four depths of its support valid, the support inside the image) and, when a depth
/// limit is set and `truth_t` is given, frame t's ground truth inside the limit. `None` when
/// the mask is empty.
#[allow(clippy::too_many_arguments)]
pub fn warp_consistency(
    depth_t: &DepthMap,
    depth_next: &DepthMap,
    colour_t: &Image<f32>,
    colour_next: &Image<f32>,
    flow: &Image<f32>,
    truth_t: Option<&DepthMap>,
    limits: &DepthLimits,
) -> Option<PairWarpStats> {
    let in_region = |x: usize, y: usize| match (limits.max_depth, truth_t) {
        (Some(_), Some(truth)) => limits.accepts_truth(truth.get(x, y, 0)),
        _ => true,
    };
    assert_eq!(
        depth_t.size(),
        flow.size(),
        "depth and flow share frame t's grid"
    );
    let mask = occlusion_mask(colour_t, colour_next, flow);
    let (width, height) = depth_t.size();
    let (mut abs_sum, mut consistent, mut pixels) = (0.0f64, 0usize, 0usize);
    for y in 0..height {
        for x in 0..width {
            if mask.get(x, y, 0) == 0 {
                continue;
            }
            let d = depth_t.get(x, y, 0);
            if !limits.accepts_prediction(d) || !in_region(x, y) {
                continue;
            }
            let u = x as f64 + flow.get(x, y, 0) as f64;
            let v = y as f64 + flow.get(x, y, 1) as f64;
            let Some(warped) =
                sample_depth(depth_next, u, v).filter(|&w| limits.accepts_prediction(w))
            else {
                continue;
            };
            let (d, warped) = (d as f64, warped as f64);
            abs_sum += (warped - d).abs();
            if (warped / d).max(d / warped) < RTC_TAU {
                consistent += 1;
            }
            pixels += 1;
        }
    }
    (pixels > 0).then(|| PairWarpStats {
        mean_abs_change: abs_sum / pixels as f64,
        consistent_fraction: consistent as f64 / pixels as f64,
        pixels,
    })
}

/// The correspondence field that `depth_t` and the poses imply: pixel x of frame t lifted to
/// 3-D with its own depth and projected into frame t+1 (`tcod_geometry::flow::rigid_flow`), as
/// a displacement with NaN where the depth is invalid or the point falls behind the next
/// camera, so the masks drop those pixels. SC is OPW with this field in place of the flow.
pub fn pose_induced_flow(
    depth_t: &DepthMap,
    intrinsics: &Intrinsics,
    pose_t: &Pose,
    pose_next: &Pose,
) -> Image<f32> {
    let rigid = rigid_flow(depth_t, intrinsics, pose_t, intrinsics, pose_next);
    let mut flow = rigid.flow;
    for (pixel, &valid) in flow.data_mut().chunks_mut(2).zip(rigid.valid.data()) {
        if valid == 0 {
            pixel.fill(f32::NAN);
        }
    }
    flow
}

/// `|a − b|` per pixel, 0 wherever either frame's prediction or ground truth is invalid.
fn masked_change(a: &DepthMap, b: &DepthMap, valid: &[bool]) -> Image<f32> {
    let mut out = Image::new(a.width(), a.height(), 1);
    for (i, value) in out.data_mut().iter_mut().enumerate() {
        if valid[i] {
            *value = (a.data()[i] - b.data()[i]).abs();
        }
    }
    out
}

/// TCC of one pair: `SSIM(|d_t − d_{t+1}|, |g_t − g_{t+1}|)`, both maps set to 0 wherever any
/// of the four depths is invalid (or a ground truth lies beyond the depth limit).
pub fn temporal_change_consistency(
    depth_t: &DepthMap,
    depth_next: &DepthMap,
    truth_t: &DepthMap,
    truth_next: &DepthMap,
    limits: &DepthLimits,
) -> Result<f64, SsimError> {
    let valid: Vec<bool> = (0..depth_t.pixel_count())
        .map(|i| {
            limits.accepts_prediction(depth_t.data()[i])
                && limits.accepts_prediction(depth_next.data()[i])
                && limits.accepts_truth(truth_t.data()[i])
                && limits.accepts_truth(truth_next.data()[i])
        })
        .collect();
    ssim(
        &masked_change(depth_t, depth_next, &valid),
        &masked_change(truth_t, truth_next, &valid),
    )
}

/// TCM of one pair: the SSIM of the flow estimated between the predicted depths and the flow
/// estimated between the ground-truth depths (two channels, averaged).
pub fn temporal_motion_consistency(
    predicted_flow: &Image<f32>,
    truth_flow: &Image<f32>,
) -> Result<f64, SsimError> {
    ssim(predicted_flow, truth_flow)
}

/// A depth pair as grey images for a flow estimator: both frames scaled by one common range of
/// their valid depths into [0, 1], invalid pixels 0, so equal depths stay equal across frames.
/// Depths beyond the limit count as invalid (a far sky would otherwise flatten the rest).
pub fn depth_pair_as_intensity(
    depth_t: &DepthMap,
    depth_next: &DepthMap,
    limits: &DepthLimits,
) -> (Image<f32>, Image<f32>) {
    let valid = || {
        depth_t
            .data()
            .iter()
            .chain(depth_next.data())
            .copied()
            .filter(|&d| limits.accepts_truth(d))
    };
    let low = valid().fold(f32::INFINITY, f32::min);
    let high = valid().fold(f32::NEG_INFINITY, f32::max);
    let span = if high > low { high - low } else { 1.0 };
    let scale = |map: &DepthMap| {
        map.map(|&d| {
            if limits.accepts_truth(d) {
                (d - low) / span
            } else {
                0.0
            }
        })
    };
    (scale(depth_t), scale(depth_next))
}

/// Mean of per-pair values, `None` for no pairs.
pub fn mean_over_pairs(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn textured_colour(width: usize, height: usize, shift: f64) -> Image<f32> {
        Image::from_fn(width, height, 3, |x, y, c| {
            let x = x as f64 + shift;
            (0.5 + 0.02 * (0.3 * x + 0.2 * y as f64 + c as f64).sin()) as f32
        })
    }

    fn zero_flow(width: usize, height: usize) -> Image<f32> {
        Image::filled(width, height, 2, 0.0)
    }

    #[test]
    fn a_sequence_against_itself_under_exact_flow_is_perfectly_consistent() {
        // A ramp moving one and a half pixels left per frame, with the matching exact flow.
        let depth = |t: f64| {
            Image::from_fn(24, 16, 1, |x, y, _| {
                (2.0 + 0.05 * (x as f64 + 1.5 * t) + 0.01 * y as f64) as f32
            })
        };
        let colour = |t: f64| textured_colour(24, 16, 1.5 * t);
        let flow = Image::from_fn(24, 16, 2, |_, _, c| if c == 0 { -1.5 } else { 0.0 });
        let stats = warp_consistency(
            &depth(0.0),
            &depth(1.0),
            &colour(0.0),
            &colour(1.0),
            &flow,
            None,
            &DepthLimits::default(),
        )
        .unwrap();
        assert!(stats.mean_abs_change < 1e-6, "{stats:?}");
        assert_eq!(stats.consistent_fraction, 1.0);
        // The 2×2 support leaves the image for x < 2: those columns are not scored.
        assert_eq!(stats.pixels, (24 - 2) * 16);
    }

    #[test]
    fn a_known_depth_change_gives_a_known_opw_and_rtc() {
        let colour = textured_colour(10, 8, 0.0);
        let depth_t = Image::filled(10, 8, 1, 2.0f32);
        // Half the pixels move by 1 cm (ratio 1.005 < τ), the other half by 10 cm (1.05 > τ).
        let depth_next = Image::from_fn(10, 8, 1, |x, _, _| if x < 5 { 2.01 } else { 2.1 });
        // A zero flow samples exactly at pixel centres, so no blending across the step.
        let stats = warp_consistency(
            &depth_t,
            &depth_next,
            &colour,
            &colour,
            &zero_flow(10, 8),
            None,
            &DepthLimits::default(),
        )
        .unwrap();
        assert!((stats.mean_abs_change - 0.055).abs() < 1e-6);
        assert!((stats.consistent_fraction - 0.5).abs() < 1e-12);
        // The max-depth limit drops the half whose ground truth is far.
        let near = DepthLimits::new(Some(2.05));
        let stats = warp_consistency(
            &depth_t,
            &depth_next,
            &colour,
            &colour,
            &zero_flow(10, 8),
            Some(&depth_next),
            &near,
        )
        .unwrap();
        assert_eq!(stats.pixels, 40);
        assert!((stats.mean_abs_change - 0.01).abs() < 1e-6);
    }

    #[test]
    fn occluded_pixels_and_holes_are_not_scored() {
        let colour = textured_colour(10, 8, 0.0);
        let mut colour_next = colour.clone();
        for y in 0..8 {
            colour_next
                .pixel_mut(0, y)
                .copy_from_slice(&[1.0, 0.0, 0.0]);
        }
        let depth_t = Image::from_fn(10, 8, 1, |x, _, _| if x == 9 { 0.0 } else { 1.0 });
        let depth_next = Image::from_fn(10, 8, 1, |x, _, _| if x == 0 { 5.0 } else { 1.0 });
        let stats = warp_consistency(
            &depth_t,
            &depth_next,
            &colour,
            &colour_next,
            &zero_flow(10, 8),
            None,
            &DepthLimits::default(),
        )
        .unwrap();
        assert_eq!(stats.pixels, 8 * 8);
        assert_eq!(stats.mean_abs_change, 0.0);
        let empty = Image::filled(10, 8, 1, 0.0f32);
        assert!(warp_consistency(
            &empty,
            &depth_next,
            &colour,
            &colour,
            &zero_flow(10, 8),
            None,
            &DepthLimits::default()
        )
        .is_none());
    }

    #[test]
    fn pose_induced_flow_matches_a_sideways_camera_move() {
        // A fronto-parallel wall at 2 m; the camera moves 0.1 m right, so the wall moves
        // fx·0.1/2 px left.
        let k = Intrinsics::new(40.0, 40.0, 11.5, 7.5).unwrap();
        let depth = Image::filled(24, 16, 1, 2.0f32);
        let next = Pose::from_rotation_translation(
            nalgebra::Matrix3::identity(),
            nalgebra::Vector3::new(-0.1, 0.0, 0.0),
        );
        let flow = pose_induced_flow(&depth, &k, &Pose::identity(), &next);
        for y in 0..16 {
            for x in 0..24 {
                assert!((flow.get(x, y, 0) + 2.0).abs() < 1e-5 && flow.get(x, y, 1).abs() < 1e-5);
            }
        }
        let mut holed = depth.clone();
        holed.set(3, 3, 0, 0.0);
        assert!(pose_induced_flow(&holed, &k, &Pose::identity(), &next)
            .get(3, 3, 0)
            .is_nan());
    }

    #[test]
    fn tcc_is_one_for_matching_changes_and_lower_otherwise() {
        let truth_t = Image::from_fn(16, 16, 1, |x, _, _| 1.0 + 0.01 * x as f32);
        let truth_next = Image::from_fn(16, 16, 1, |x, y, _| {
            1.0 + 0.01 * x as f32 + if y > 8 { 0.2 } else { 0.0 }
        });
        let limits = DepthLimits::default();
        let same =
            temporal_change_consistency(&truth_t, &truth_next, &truth_t, &truth_next, &limits)
                .unwrap();
        assert!((same - 1.0).abs() < 1e-12);
        // A constant offset changes nothing in the temporal differences.
        let offset = |m: &DepthMap| m.map(|&d| d + 0.3);
        let shifted = temporal_change_consistency(
            &offset(&truth_t),
            &offset(&truth_next),
            &truth_t,
            &truth_next,
            &limits,
        )
        .unwrap();
        assert!((shifted - 1.0).abs() < 1e-6);
        // A static prediction of a moving scene scores lower.
        let frozen =
            temporal_change_consistency(&truth_t, &truth_t, &truth_t, &truth_next, &limits)
                .unwrap();
        assert!(frozen < 0.5, "{frozen}");
    }

    #[test]
    fn tcc_ignores_ground_truth_beyond_the_depth_limit() {
        // The right half is "sky" (100 m) whose ground truth changes; the prediction there is
        // static. Without a limit that costs TCC; with a 30 m limit both maps are 0 there.
        let truth_t = Image::from_fn(
            16,
            16,
            1,
            |x, y, _| if x < 8 { 1.0 + 0.02 * y as f32 } else { 100.0 },
        );
        let truth_next = Image::from_fn(16, 16, 1, |x, y, _| {
            if x < 8 {
                1.2 + 0.02 * y as f32
            } else {
                100.0 + (x * y) as f32
            }
        });
        let prediction_next =
            Image::from_fn(
                16,
                16,
                1,
                |x, y, _| if x < 8 { 1.2 + 0.02 * y as f32 } else { 100.0 },
            );
        let unlimited = temporal_change_consistency(
            &truth_t,
            &prediction_next,
            &truth_t,
            &truth_next,
            &DepthLimits::default(),
        )
        .unwrap();
        let limited = temporal_change_consistency(
            &truth_t,
            &prediction_next,
            &truth_t,
            &truth_next,
            &DepthLimits::new(Some(30.0)),
        )
        .unwrap();
        assert!(
            (limited - 1.0).abs() < 1e-9 && unlimited < 0.9,
            "{limited} {unlimited}"
        );
    }

    #[test]
    fn depth_pairs_share_one_intensity_scale() {
        let a = Image::from_fn(4, 1, 1, |x, _, _| 1.0 + x as f32);
        let b = a.map(|&d| if d == 4.0 { 0.0 } else { d + 1.0 });
        let (ia, ib) = depth_pair_as_intensity(&a, &b, &DepthLimits::default());
        let close =
            |got: &[f32], want: [f32; 4]| got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-6);
        assert!(
            close(ia.data(), [0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0]),
            "{:?}",
            ia.data()
        );
        assert!(
            close(ib.data(), [1.0 / 3.0, 2.0 / 3.0, 1.0, 0.0]),
            "{:?}",
            ib.data()
        );
    }
}
