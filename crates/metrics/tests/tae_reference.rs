//! TAE of the worked example `reference/metrics/room` (its noisy estimate and its ground truth
//! scored as a prediction) against the independent values in `expected.json` (`tae`,
//! `tae_ground_truth`, within 1 %). Skips when `../shared` is absent, fails then under `CI`.

use std::path::{Path, PathBuf};
use tcod_metrics::masks::DepthLimits;
use tcod_metrics::source::{Prediction, SequenceFrames};
use tcod_metrics::tae::sequence_tae;

fn reference_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/metrics");
    if dir.join("expected.json").is_file() {
        return Some(dir);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is absent under CI",
        dir.display()
    );
    eprintln!("note: ../shared/reference/metrics is absent; skipping");
    None
}

#[test]
fn room_tae_matches_the_reference_values() {
    let Some(dir) = reference_dir() else {
        return;
    };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let room = dir.join("room");
    for (prediction, key) in [
        (Prediction::Input, "tae"),
        (Prediction::Folder(room.join("gt")), "tae_ground_truth"),
    ] {
        let source = SequenceFrames::open(&room, prediction).unwrap();
        let got = sequence_tae(&source, &DepthLimits::default())
            .unwrap()
            .expect("the room's frames overlap");
        let want = expected[key].as_f64().unwrap();
        eprintln!("{key}: {got:.6} (reference {want:.6})");
        assert!(
            ((got - want) / want).abs() <= 0.01,
            "{key}: got {got}, expected {want}"
        );
    }
}
