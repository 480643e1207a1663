//! The pipeline on a `tcod synth` scene (moving objects, simulated stereo estimate) with an
//! oracle Θ: α = 1 on the moving objects (this frame's and the last frame's dynamic masks,
//! grown by two pixels), a fixed low α elsewhere. Consistency must improve a lot, accuracy not
//! suffer.

use std::cell::RefCell;
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_fusion::doubles::ConstantLogUncertainty;
use tcod_fusion::{FusionConfig, FusionError, OnlineFuser, TemporalFusion};
use tcod_geometry::{DepthMap, Image};
use tcod_metrics::masks::DepthLimits;
use tcod_metrics::spatial::SpatialAccumulator;
use tcod_metrics::temporal::warp_consistency;

struct OracleAlpha {
    mask: RefCell<Image<f32>>,
}

impl TemporalFusion for OracleAlpha {
    fn alpha(
        &self,
        depth: &DepthMap,
        _: &Image<f32>,
        _: &DepthMap,
        _: &Image<f32>,
    ) -> Result<Image<f32>, FusionError> {
        let mask = self.mask.borrow();
        assert_eq!(mask.size(), depth.size());
        Ok(mask.map(|&m| if m > 0.0 { 1.0 } else { 0.2 }))
    }
}

/// The union of two masks, grown by `radius` pixels.
fn grown_union(a: &Image<u8>, b: &Image<u8>, radius: usize) -> Image<f32> {
    let (w, h) = a.size();
    Image::from_fn(w, h, 1, |x, y, _| {
        let hit = (y.saturating_sub(radius)..(y + radius + 1).min(h)).any(|v| {
            (x.saturating_sub(radius)..(x + radius + 1).min(w))
                .any(|u| a.get(u, v, 0) > 0 || b.get(u, v, 0) > 0)
        });
        if hit {
            1.0
        } else {
            0.0
        }
    })
}

#[test]
fn an_oracle_alpha_makes_a_dynamic_synthetic_sequence_consistent() {
    let options = SynthOptions {
        sequences: 1,
        frames: 16,
        width: 96,
        height: 72,
        seed: 21,
        ..SynthOptions::from_preset(Preset::Eval)
    };
    let plan = plan_sequences(&options).remove(0);
    let frames: Vec<_> = (0..options.frames)
        .map(|i| synthesize_frame(&plan, &options, i))
        .collect();
    let oracle = OracleAlpha {
        mask: RefCell::new(Image::new(96, 72, 1)),
    };
    let mut fuser =
        OnlineFuser::new(oracle, ConstantLogUncertainty(0.0), FusionConfig::default()).unwrap();
    let mut outputs = Vec::new();
    for (i, frame) in frames.iter().enumerate() {
        let previous = &frames[i.saturating_sub(1)].render.dynamic;
        *fuser.temporal().mask.borrow_mut() = grown_union(&frame.render.dynamic, previous, 2);
        let rgb = frame.render.rgb.map(|&c| c as f32 / 255.0);
        let out = fuser
            .step(
                &rgb,
                &frame.estimate,
                &frame.render.pose,
                &plan.camera.intrinsics,
            )
            .unwrap();
        outputs.push(out.fused);
    }

    let limits = DepthLimits::new(None);
    let skip = 3;
    let opw = |depths: &[DepthMap]| {
        let mut values = Vec::new();
        for t in skip..frames.len() - 1 {
            let flow =
                tcod_data::synth::generate::flow_for_file(frames[t].render.flow.as_ref().unwrap());
            let rgb = |i: usize| frames[i].render.rgb.map(|&c| c as f32 / 255.0);
            let truth = &frames[t].render.depth;
            if let Some(s) = warp_consistency(
                &depths[t],
                &depths[t + 1],
                &rgb(t),
                &rgb(t + 1),
                &flow,
                Some(truth),
                &limits,
            ) {
                values.push(s.mean_abs_change);
            }
        }
        values.iter().sum::<f64>() / values.len() as f64
    };
    let rae = |depths: &[DepthMap]| {
        let mut acc = SpatialAccumulator::new();
        for t in skip..frames.len() {
            acc.add_frame(&depths[t], &frames[t].render.depth, &limits);
        }
        acc.finish().unwrap().rae
    };
    let inputs: Vec<DepthMap> = frames.iter().map(|f| f.estimate.clone()).collect();
    let (opw_in, opw_out) = (opw(&inputs), opw(&outputs));
    let (rae_in, rae_out) = (rae(&inputs), rae(&outputs));
    eprintln!(
        "synthetic sequence: OPW {opw_in:.4} -> {opw_out:.4}, RAE {rae_in:.4} -> {rae_out:.4}"
    );
    assert!(opw_out < 0.7 * opw_in, "OPW {opw_in} -> {opw_out}");
    assert!(rae_out < 1.05 * rae_in, "RAE {rae_in} -> {rae_out}");
}
