//! The burn networks plug into the pipeline through the adapter (random weights, small frames).

mod support;

use support::*;
use tcod_fusion::{FusionConfig, OnlineFuser, SpatialFusion, TemporalFusion};
use tcod_geometry::is_valid_depth;
use tcod_nets::{default_device, NormKind, SpatialFusionNet, TemporalFusionNet};

#[test]
fn random_weight_networks_run_the_whole_pipeline() {
    let device = default_device();
    let temporal = TemporalFusionNet::new(NormKind::Layer, &device);
    let spatial = SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &device);

    // The adapter returns one map of the frame's size; 60×44 is no multiple of 16, so the nets'
    // padding and cropping are exercised.
    let frame = render(0, false);
    let crop = |image: &tcod_geometry::Image<f32>| {
        tcod_geometry::Image::from_fn(60, 44, image.channels(), |x, y, c| image.get(x, y, c))
    };
    let (rgb, truth) = (crop(&frame.rgb), crop(&frame.truth));
    let alpha = temporal.alpha(&truth, &rgb, &truth, &rgb).unwrap();
    assert_eq!((alpha.size(), alpha.channels()), ((60, 44), 1));
    assert!(alpha.data().iter().all(|a| (0.0..=1.0).contains(a)));
    let s = spatial.log_uncertainty(&truth, &rgb).unwrap();
    assert_eq!(s.size(), (60, 44));
    assert!(s.data().iter().all(|&v| v >= 0.0 && v.is_finite()));

    let mut fuser = OnlineFuser::new(temporal, spatial, FusionConfig::default()).unwrap();
    for t in 0..2 {
        let frame = render(t, false);
        let depth = noisy(&frame.truth, t, 1);
        let out = fuser
            .step(&frame.rgb, &depth, &pose(t), &intrinsics())
            .unwrap();
        assert!(out.fused.data().iter().all(|&d| is_valid_depth(d)));
        // d_o lies between d_f and d_t (a convex combination, Eq. 2).
        for ((&o, &f), &d) in out
            .fused
            .data()
            .iter()
            .zip(out.blended.data())
            .zip(depth.data())
        {
            assert!(o >= f.min(d) - 1e-4 && o <= f.max(d) + 1e-4);
        }
        assert!(out.point_count > 0);
    }
}
