//! The real pipeline with Θ and Φ replaced by test doubles, on an analytic scene.

mod support;

use std::cell::RefCell;
use support::*;
use tcod_fusion::doubles::{ConstantLogUncertainty, FixedAlpha};
use tcod_fusion::{FusionConfig, FusionError, OnlineFuser, TemporalFusion};
use tcod_geometry::{DepthMap, Image};

/// Runs `frames` frames of the scene and returns the inputs, outputs and point counts.
fn run<T: TemporalFusion>(
    fuser: &mut OnlineFuser<T, ConstantLogUncertainty>,
    count: usize,
    moving: bool,
    before_step: impl Fn(usize, &Frame),
) -> (Vec<Frame>, Vec<DepthMap>, Vec<DepthMap>, Vec<usize>) {
    let (mut frames, mut inputs, mut outputs, mut points) = (vec![], vec![], vec![], vec![]);
    for t in 0..count {
        let frame = render(t, moving);
        let depth = noisy(&frame.truth, t, 7);
        before_step(t, &frame);
        let out = fuser
            .step(&frame.rgb, &depth, &pose(t), &intrinsics())
            .unwrap();
        assert_eq!(out.point_count, fuser.point_cloud().len());
        points.push(out.point_count);
        outputs.push(out.fused);
        inputs.push(depth);
        frames.push(frame);
    }
    (frames, inputs, outputs, points)
}

#[test]
fn fusion_with_a_fixed_alpha_makes_a_static_scene_consistent_without_losing_accuracy() {
    let mut fuser = OnlineFuser::new(
        FixedAlpha(0.2),
        ConstantLogUncertainty(0.0),
        FusionConfig::default(),
    )
    .unwrap();
    let (frames, inputs, outputs, _) = run(&mut fuser, 30, false, |_, _| {});
    // Skip the first frames, where the cloud has not yet accumulated confidence.
    let skip = 5;
    let opw_in = opw(&inputs[skip..], &frames[skip..], skip);
    let opw_out = opw(&outputs[skip..], &frames[skip..], skip);
    let rae_in = rae(&inputs[skip..], &frames[skip..]);
    let rae_out = rae(&outputs[skip..], &frames[skip..]);
    eprintln!("OPW {opw_in:.4} -> {opw_out:.4}, RAE {rae_in:.4} -> {rae_out:.4}");
    assert!(
        opw_out <= 0.7 * opw_in,
        "OPW {opw_in} -> {opw_out}: less than 30 % better"
    );
    assert!(rae_out <= rae_in, "RAE grew: {rae_in} -> {rae_out}");
}

/// Θ double: α = 1 on the moving square's pixels of this frame and the last (the region that
/// changed by motion), `base` elsewhere.
/// The moving object's mask at the previous and at the current frame.
type RecentMasks = (Option<Image<f32>>, Option<Image<f32>>);

struct MaskedAlpha {
    base: f32,
    masks: RefCell<RecentMasks>,
}

impl MaskedAlpha {
    fn new(base: f32) -> Self {
        Self {
            base,
            masks: RefCell::new((None, None)),
        }
    }

    fn set_mask(&self, mask: &Image<f32>) {
        let mut masks = self.masks.borrow_mut();
        masks.0 = masks.1.take();
        masks.1 = Some(mask.clone());
    }
}

impl TemporalFusion for MaskedAlpha {
    fn alpha(
        &self,
        depth: &DepthMap,
        _: &Image<f32>,
        _: &DepthMap,
        _: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        let masks = self.masks.borrow();
        let on = |i: usize| {
            [&masks.0, &masks.1]
                .iter()
                .any(|m| m.as_ref().is_some_and(|m| m.data()[i] > 0.5))
        };
        let data = (0..depth.pixel_count())
            .map(|i| if on(i) { 1.0 } else { self.base })
            .collect();
        Ok(Image::from_vec(depth.width(), depth.height(), 1, data).unwrap())
    }
}

fn moving_square_error(alpha: MaskedAlpha, use_mask: bool) -> (f64, f64) {
    let mut fuser =
        OnlineFuser::new(alpha, ConstantLogUncertainty(0.0), FusionConfig::default()).unwrap();
    let mut errors_in = vec![];
    let mut errors_out = vec![];
    for t in 0..20 {
        let frame = render(t, true);
        let depth = noisy(&frame.truth, t, 11);
        if use_mask {
            fuser.temporal().set_mask(&frame.dynamic);
        }
        let out = fuser
            .step(&frame.rgb, &depth, &pose(t), &intrinsics())
            .unwrap();
        if t >= 5 {
            errors_in.push(masked_relative_error(&depth, &frame.truth, &frame.dynamic));
            errors_out.push(masked_relative_error(
                &out.fused,
                &frame.truth,
                &frame.dynamic,
            ));
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    (mean(&errors_in), mean(&errors_out))
}

#[test]
fn a_moving_object_marked_by_alpha_is_not_smeared() {
    let (input, output) = moving_square_error(MaskedAlpha::new(0.2), true);
    eprintln!("moving square, alpha = 1 on it: error {input:.4} -> {output:.4}");
    assert!(
        output <= 1.05 * input,
        "error on the moving object grew: {input} -> {output}"
    );
    // The control: without the mask the static prior drags the square's depth (it would fail).
    let (input, smeared) = moving_square_error(MaskedAlpha::new(0.2), false);
    eprintln!("moving square, alpha = 0.2 everywhere: error {input:.4} -> {smeared:.4}");
    assert!(
        smeared > 2.0 * input,
        "expected smearing without the mask: {input} -> {smeared}"
    );
}

#[test]
fn the_point_cloud_stays_bounded_over_a_hundred_frames() {
    let pixels = WIDTH * HEIGHT;
    let s2 = {
        let s = FusionConfig::default().match_supersampling;
        s * s
    };
    // Moving camera: each fine pixel of the association keeps at most one live point, so the
    // cloud may densify towards s² points per pixel of the (bounded) view, and must saturate.
    let mut fuser = OnlineFuser::new(
        FixedAlpha(0.2),
        ConstantLogUncertainty(0.0),
        FusionConfig::default(),
    )
    .unwrap();
    let (_, _, _, points) = run(&mut fuser, 100, false, |_, _| {});
    let max = *points.iter().max().unwrap();
    let (first_half, second_half) = (
        points[50] - points[0],
        points[99] as i64 - points[50] as i64,
    );
    eprintln!(
        "points: first {}, 50th {}, last {}, max {max}",
        points[0], points[50], points[99]
    );
    assert!(points[0] <= pixels);
    assert!(
        max as f64 <= 1.15 * (s2 * pixels) as f64,
        "cloud grew to {max} points for {pixels} pixels"
    );
    assert!(
        second_half < first_half as i64 / 2 + 1,
        "not saturating: +{first_half} then +{second_half}"
    );
    assert!(
        points[99] >= pixels * 9 / 10,
        "cloud lost the scene: {} points",
        points[99]
    );

    // Still camera: every point reprojects onto its own pixel centre, so nothing is ever added.
    let mut fuser = OnlineFuser::new(
        FixedAlpha(0.2),
        ConstantLogUncertainty(0.0),
        FusionConfig::default(),
    )
    .unwrap();
    for t in 0..100 {
        let frame = render(0, false);
        let depth = noisy(&frame.truth, t, 5);
        let out = fuser
            .step(&frame.rgb, &depth, &pose(0), &intrinsics())
            .unwrap();
        assert!(
            out.point_count <= pixels,
            "frame {t}: {} points",
            out.point_count
        );
    }
}

#[test]
fn scale_alignment_steadies_a_monocular_estimate() {
    let run_mono = |enabled: bool| {
        let mut config = FusionConfig::default();
        config.scale_alignment.enabled = enabled;
        let mut fuser =
            OnlineFuser::new(FixedAlpha(0.2), ConstantLogUncertainty(0.0), config).unwrap();
        let (mut frames, mut inputs, mut outputs) = (vec![], vec![], vec![]);
        for t in 0..20 {
            let frame = render(t, false);
            let depth = monocular(&frame.truth, t, 2);
            outputs.push(
                fuser
                    .step(&frame.rgb, &depth, &pose(t), &intrinsics())
                    .unwrap()
                    .fused,
            );
            inputs.push(depth);
            frames.push(frame);
        }
        let skip = 3;
        (
            opw(&inputs[skip..], &frames[skip..], skip),
            opw(&outputs[skip..], &frames[skip..], skip),
        )
    };
    let (input, without) = run_mono(false);
    let (_, with) = run_mono(true);
    eprintln!(
        "monocular OPW: input {input:.4}, fused {without:.4}, fused with alignment {with:.4}"
    );
    assert!(
        with < 0.6 * without,
        "alignment should remove the flicker: {without} -> {with}"
    );
}
