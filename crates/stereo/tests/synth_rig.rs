//! The matcher on tcod synth's stereo rig: the left and right cameras of one synthetic scene
//! (ray cast, anti-aliased, lit), scored against the exact ground-truth depth turned into
//! disparity with the rig's focal length and baseline.

use tcod_data::synth::generate::Preset;
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, SynthOptions, STEREO_BASELINE};
use tcod_stereo::{baseline_from_poses, depth_to_disparity, match_pair, score, Config, Paths};

#[test]
fn a_synthetic_rig_pair_matches_its_exact_disparity() {
    let mut options = SynthOptions::from_preset(Preset::Quickstart);
    options.width = 128;
    options.height = 96;
    options.frames = 1;
    options.sequences = 1;
    options.stereo = true;
    let plans = plan_sequences(&options);
    let (left_plan, right_plan) = (&plans[0], &plans[1]);
    let left = synthesize_frame(left_plan, &options, 0);
    let right = synthesize_frame(right_plan, &options, 0);
    let baseline = baseline_from_poses(&left.render.pose, &right.render.pose).unwrap();
    assert!((baseline - STEREO_BASELINE).abs() < 1e-9, "{baseline}");
    let focal = left_plan.camera.intrinsics.fx;
    let truth = depth_to_disparity(&left.render.depth, focal, baseline).unwrap();
    let largest = truth.data().iter().copied().fold(0.0f32, f32::max);
    let max_disparity = (largest.ceil() as usize + 8).div_ceil(16) * 16;
    for paths in [Paths::Four, Paths::Eight] {
        let config = Config {
            paths,
            ..Config::with_max_disparity(max_disparity)
        };
        let disparity = match_pair(&left.render.rgb, &right.render.rgb, &config).unwrap();
        let scores = score(&disparity, &truth, 2.0, None);
        // Every pixel with ground truth counts, occlusions and the left border included.
        assert!(scores.bad < 0.2, "{paths:?}: {scores:?}");
        assert!(scores.mean_abs_error < 0.6, "{paths:?}: {scores:?}");
        // Swapped views search the wrong direction and find almost nothing right.
        let swapped = match_pair(&right.render.rgb, &left.render.rgb, &config).unwrap();
        assert!(
            score(&swapped, &truth, 2.0, None).bad > 0.6,
            "{paths:?} swapped"
        );
    }
}
