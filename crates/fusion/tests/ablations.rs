//! The Table-4 ablation switches each do what they say, and only that.

mod support;

use support::*;
use tcod_fusion::doubles::{ConstantLogUncertainty, FixedAlpha};
use tcod_fusion::{FrameOutput, FusionConfig, OnlineFuser};
use tcod_geometry::is_valid_depth;

/// Runs `count` frames (camera still when `still`) and returns every frame's output.
fn outputs(config: FusionConfig, alpha: f32, count: usize, still: bool) -> Vec<FrameOutput> {
    let mut fuser =
        OnlineFuser::new(FixedAlpha(alpha), ConstantLogUncertainty(0.3), config).unwrap();
    (0..count)
        .map(|t| {
            let frame = render(t, false);
            let depth = noisy(&frame.truth, t, 3);
            let pose = if still { pose(0) } else { pose(t) };
            fuser
                .step(&frame.rgb, &depth, &pose, &intrinsics())
                .unwrap()
        })
        .collect()
}

fn max_abs_difference(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn no_temporal_fusion_sets_alpha_to_zero_wherever_there_is_a_prior() {
    let config = FusionConfig {
        no_temporal_fusion: true,
        ..FusionConfig::default()
    };
    // Θ says "everything moved" (α = 0.9); the ablation overrides it.
    for out in outputs(config, 0.9, 4, false).iter().skip(1) {
        let mut with_prior = 0;
        for i in 0..out.alpha.pixel_count() {
            let prior = out.prior_depth.data()[i];
            if is_valid_depth(prior) {
                with_prior += 1;
                assert_eq!(out.alpha.data()[i], 0.0);
                assert_eq!(out.blended.data()[i], prior, "d_f must be d_p");
            } else {
                assert_eq!(out.alpha.data()[i], 1.0, "no prior: α = 1");
            }
        }
        assert!(with_prior > out.alpha.pixel_count() / 2);
    }
    // Without the switch the same Θ keeps its α (the test would notice a no-op switch).
    let normal = outputs(FusionConfig::default(), 0.9, 2, false);
    assert!(normal[1].alpha.data().iter().all(|&a| a == 0.9 || a == 1.0));
}

#[test]
fn no_spatial_fusion_outputs_the_temporal_blend() {
    let config = FusionConfig {
        no_spatial_fusion: true,
        ..FusionConfig::default()
    };
    let ablated = outputs(config, 0.2, 4, false);
    let normal = outputs(FusionConfig::default(), 0.2, 4, false);
    for (a, n) in ablated.iter().zip(&normal).skip(1) {
        assert_eq!(a.fused.data(), a.blended.data());
        assert!(
            max_abs_difference(n.fused.data(), n.blended.data()) > 1e-3,
            "Eq. 2 must differ from d_f"
        );
    }
    // Φ still weights the point cloud: β and γ are computed as in the full pipeline.
    assert_eq!(ablated[1].gamma.data(), normal[1].gamma.data());
}

#[test]
fn no_global_pc_renders_the_previous_output_only() {
    // The median filter and the background removal of the splat would change the rendered
    // prior (noise outliers look like background points); leave them out to compare exactly.
    let base = FusionConfig {
        median_outlier_filter: false,
        hole_filling_iterations: 0,
        ..FusionConfig::default()
    };
    let config = FusionConfig {
        no_global_pc: true,
        ..base.clone()
    };
    // A still camera: the previous output reprojects onto its own pixels.
    let ablated = outputs(config, 0.2, 5, true);
    for pair in ablated.windows(2) {
        let (before, after) = (&pair[0], &pair[1]);
        let valid = before
            .fused
            .data()
            .iter()
            .filter(|&&d| is_valid_depth(d))
            .count();
        assert_eq!(
            before.point_count, valid,
            "the cloud is exactly the last frame's output"
        );
        assert!(max_abs_difference(after.prior_depth.data(), before.fused.data()) < 1e-4);
    }
    // The global cloud remembers more than the last output: its prior is something else.
    let normal = outputs(base, 0.2, 5, true);
    let differs = normal
        .windows(2)
        .any(|pair| max_abs_difference(pair[1].prior_depth.data(), pair[0].fused.data()) > 1e-3);
    assert!(differs);
}
