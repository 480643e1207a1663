//! The bundle the repository ships (`checkpoints/tcod-synth-blender`, trained by tcod: see
//! `checkpoints/README.md`) loads, runs `tcod infer` on a sequence it never saw and removes most
//! of the input's flicker there. It is committed, so its absence is a failure, not a skip.

use std::path::{Path, PathBuf};

use tcod_e2e::{path_str, run_ok};

/// The shipped bundle's folder.
fn shipped_bundle() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../checkpoints/tcod-synth-blender")
}

/// OPW and RAE of `tcod eval` on `sequence`, of `pred` or of the input estimate.
fn scores(sequence: &Path, pred: Option<&Path>) -> (f64, f64) {
    let mut args = vec!["eval", "--sequence", path_str(sequence), "--format", "json"];
    if let Some(pred) = pred {
        args.extend(["--pred", path_str(pred)]);
    }
    let report: serde_json::Value = serde_json::from_str(&run_ok(&args)).expect("eval prints JSON");
    (
        report["opw"].as_f64().expect("an OPW"),
        report["rae"].as_f64().expect("an RAE"),
    )
}

#[test]
fn the_shipped_bundle_fuses_an_unseen_sequence_and_removes_most_of_its_flicker() {
    let bundle = shipped_bundle();
    assert!(
        bundle.join("manifest.json").is_file(),
        "{} is committed with the repository and must be there",
        bundle.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("eval");
    // The eval preset: a seed space the training scenes (preset train) never draw from.
    run_ok(&[
        "synth",
        "--out",
        path_str(&root),
        "--preset",
        "eval",
        "--sequences",
        "1",
        "--frames",
        "10",
        "--size",
        "128x96",
        "--seed",
        "23",
    ]);
    let sequence = std::fs::read_dir(&root)
        .unwrap()
        .map(|entry| entry.unwrap().path())
        .find(|path| path.join("sequence.json").is_file())
        .expect("synth wrote a sequence");
    let fused = dir.path().join("fused");
    run_ok(&[
        "infer",
        "--input",
        path_str(&sequence),
        "--model",
        path_str(&bundle),
        "--output",
        path_str(&fused),
        "--save",
        "npy",
    ]);
    let (opw_input, rae_input) = scores(&sequence, None);
    let (opw_fused, rae_fused) = scores(&sequence, Some(&fused));
    eprintln!(
        "input OPW {opw_input:.4} RAE {rae_input:.4}; fused OPW {opw_fused:.4} RAE {rae_fused:.4}"
    );
    // Measured with the manifest's fusion settings: OPW 0.2445 → 0.0922, RAE 0.0482 → 0.0411
    // (with the release's settings 0.1084 and 0.0408).
    assert!(
        opw_fused <= 0.5 * opw_input,
        "the shipped bundle left OPW at {opw_fused:.4} of the input's {opw_input:.4}"
    );
    assert!(
        rae_fused < rae_input,
        "the shipped bundle made RAE worse: {rae_fused:.4} against {rae_input:.4}"
    );
}
