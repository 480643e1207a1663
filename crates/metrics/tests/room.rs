//! Acceptance test (docs/method.md §5): the worked example `reference/metrics/room` scored with its own
//! noisy estimate must reproduce `reference/metrics/expected.json` — within 1 % for the
//! temporal metrics and 0.1 % for the spatial ones. Skips when `../shared` is absent.

use std::path::{Path, PathBuf};
use tcod_metrics::evaluate::{evaluate, EvalOptions};
use tcod_metrics::frames::FrameSource;
use tcod_metrics::source::{Prediction, SequenceFrames};

fn reference_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/metrics");
    dir.join("expected.json").is_file().then_some(dir)
}

#[test]
fn room_matches_the_reference_values() {
    let Some(dir) = reference_dir() else {
        eprintln!("note: ../shared/reference/metrics is absent; skipping the acceptance test");
        return;
    };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let source = SequenceFrames::open(&dir.join("room"), Prediction::Input).unwrap();
    assert_eq!(
        source.frame_count() as u64,
        expected["frames"].as_u64().unwrap()
    );
    let report = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(report.flow_source, "ground-truth");
    let temporal = ["opw", "sc", "rtc", "tcc"];
    let spatial = ["sd_l1", "rae", "rms", "rms_log", "d1", "d2", "d3"];
    for (keys, tolerance) in [(&temporal[..], 0.01), (&spatial[..], 0.001)] {
        for &key in keys {
            let want = expected[key].as_f64().unwrap();
            let got = report.metric(key).unwrap();
            assert!(
                ((got - want) / want).abs() <= tolerance,
                "{key}: got {got}, expected {want} (tolerance {}%)",
                tolerance * 100.0
            );
        }
    }
    // TCM has no reference value (it depends on the flow estimator); it is a valid SSIM.
    assert!(report.tcm > 0.0 && report.tcm <= 1.0, "tcm {}", report.tcm);
}

#[test]
fn ground_truth_scored_as_a_prediction_is_perfect() {
    let Some(dir) = reference_dir() else {
        eprintln!("note: ../shared/reference/metrics is absent; skipping");
        return;
    };
    let source =
        SequenceFrames::open(&dir.join("room"), Prediction::Folder(dir.join("room/gt"))).unwrap();
    let report = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!((report.rae, report.rms, report.d1), (0.0, 0.0, 1.0));
    assert!((report.tcc - 1.0).abs() < 1e-9 && (report.tcm - 1.0).abs() < 1e-9);
    // OPW compares raw depths, so the camera's own motion (it turns and moves, changing every
    // point's z) leaves a floor even for exact depth; the noisy estimate sits well above it.
    let input = SequenceFrames::open(&dir.join("room"), Prediction::Input).unwrap();
    let noisy = evaluate(&input, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert!(
        report.opw < 0.8 * noisy.opw && report.rtc > noisy.rtc,
        "{report:?} vs {noisy:?}"
    );
}
