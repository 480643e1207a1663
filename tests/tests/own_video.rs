//! Own video through the binary: a synthetic sequence rewritten as a COLMAP dense workspace
//! (its estimate made monocular) and as a TUM RGB-D copy converts back; `--align sparse`
//! brings the monocular estimate within 1.1× of its per-frame alignment to the ground truth;
//! `tcod eval` reports TAE.

use std::path::Path;
use tcod_data::synth::layouts::{
    write_colmap_workspace, write_monocular_estimate, write_tum_layout, SparseModelOptions,
};
use tcod_data::Sequence;
use tcod_e2e::{path_str, random_bundle, run_ok, synth_sequence, tcod};

fn eval_json(sequence: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["eval", "--sequence", path_str(sequence), "--format", "json"];
    args.extend_from_slice(extra);
    serde_json::from_str(&run_ok(&args)).expect("eval prints JSON")
}

/// Runs a conversion that must write the sequence (exit 0, or 3 for check warnings).
fn convert(args: &[&str]) -> String {
    let output = tcod(args);
    assert!(
        matches!(output.status.code(), Some(0 | 3)),
        "tcod {args:?}: {}\n{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    )
}

#[test]
fn sparse_points_scale_a_monocular_estimate_of_a_dense_workspace() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let original = Sequence::open(synth_sequence(root, 6, "96x64", 21)).unwrap();
    let workspace = root.join("ws/dense");
    write_colmap_workspace(&original, &workspace, &SparseModelOptions::default()).unwrap();
    let mono = root.join("mono");
    write_monocular_estimate(&original, &mono, 4).unwrap();

    // The dense workspace itself: its geometric maps are the truth.
    let dense = root.join("dense-seq");
    let log = convert(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&workspace),
        "--out",
        path_str(&dense),
    ]);
    assert!(
        log.contains("dense workspace: the geometric depth maps"),
        "{log}"
    );
    let exact = eval_json(&dense, &[]);
    assert!(exact["rae"].as_f64().unwrap() < 1e-5, "{exact}");

    let sparse = root.join("sparse-seq");
    let log = convert(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&workspace),
        "--estimated",
        path_str(&mono),
        "--inverse",
        "--align",
        "sparse",
        "--out",
        path_str(&sparse),
    ]);
    assert!(
        log.contains("sparse alignment: 6 of 6 frames fitted"),
        "{log}"
    );
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(sparse.join("sparse_alignment.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["frames"].as_array().unwrap().len(), 6);
    assert!(
        report["frames"][0]["median_relative_residual"]
            .as_f64()
            .unwrap()
            < 0.1
    );

    // The same estimate without the sparse fit, aligned per frame to the truth by eval.
    let raw = root.join("raw-seq");
    convert(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&workspace),
        "--estimated",
        path_str(&mono),
        "--inverse",
        "--no-scale-alignment",
        "--out",
        path_str(&raw),
    ]);
    let scaled = eval_json(&sparse, &[]);
    let oracle = eval_json(&raw, &["--align", "scale-shift"]);
    let (rae_sparse, rae_oracle) = (
        scaled["rae"].as_f64().unwrap(),
        oracle["rae"].as_f64().unwrap(),
    );
    eprintln!(
        "RAE after --align sparse {rae_sparse:.5}, aligned per frame to the truth {rae_oracle:.5} (ratio {:.3}); TAE {} vs {}",
        rae_sparse / rae_oracle,
        scaled["tae"],
        oracle["tae"]
    );
    assert!(
        rae_sparse <= 1.1 * rae_oracle,
        "{rae_sparse} vs {rae_oracle}"
    );
    assert!(scaled["tae"].as_f64().unwrap() > 0.0);

    // The fusion keeps the scale the points gave.
    let bundle = random_bundle(root);
    let fused = root.join("fused");
    run_ok(&[
        "infer",
        "--input",
        path_str(&sparse),
        "--model",
        path_str(&bundle),
        "--output",
        path_str(&fused),
        "--save",
        "npy",
    ]);
    let fused_scores = eval_json(&sparse, &["--pred", path_str(&fused.join("depth"))]);
    let rae_fused = fused_scores["rae"].as_f64().unwrap();
    eprintln!(
        "RAE of the fused output {rae_fused:.5} (ratio to the per-frame alignment {:.3}); TAE {}",
        rae_fused / rae_oracle,
        fused_scores["tae"]
    );
    assert!(rae_fused <= 1.1 * rae_oracle, "{rae_fused} vs {rae_oracle}");

    // A frame below the minimum is named; dropped on request.
    let dropped = root.join("dropped-seq");
    let output = tcod(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&workspace),
        "--estimated",
        path_str(&mono),
        "--inverse",
        "--align",
        "sparse",
        "--min-points",
        "100000",
        "--below-min",
        "drop",
        "--out",
        path_str(&dropped),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("every frame would be dropped"));
    // --align sparse without points of the data set's own, and with the simulator, is refused.
    let output = tcod(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&workspace),
        "--estimator",
        "mono",
        "--align",
        "sparse",
        "--out",
        path_str(&dropped),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("without ground truth"));
}

#[test]
fn a_tum_copy_converts_back_to_its_poses_and_passes_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let original = Sequence::open(synth_sequence(root, 5, "96x64", 22)).unwrap();
    let tum = root.join("tum");
    write_tum_layout(&original, &tum, None, 9).unwrap();
    let k = original.intrinsics();
    let intrinsics = format!("{},{},{},{}", k.fx, k.fy, k.cx, k.cy);
    let out = root.join("tum-seq");
    // The trajectory by name, as beside any image + depth folder.
    let poses = tum.join("groundtruth.txt");
    let output = tcod(&[
        "convert",
        "--from",
        "tum",
        "--input",
        path_str(&tum),
        "--intrinsics",
        &intrinsics,
        "--poses",
        path_str(&poses),
        "--out",
        path_str(&out),
    ]);
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    let converted = Sequence::open(&out).unwrap();
    assert_eq!(converted.frame_count(), original.frame_count());
    let worst = (0..converted.frame_count())
        .map(|i| {
            (converted.pose(i).world_to_camera() - original.pose(i).world_to_camera())
                .abs()
                .max()
        })
        .fold(0.0, f64::max);
    eprintln!("TUM round trip: largest pose entry error {worst:.3e}");
    assert!(worst < 1e-6, "{worst}");
    let check = tcod(&["check", path_str(&out)]);
    assert_eq!(
        check.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );
    // Without --intrinsics: a usage error naming the option.
    let output = tcod(&[
        "convert",
        "--from",
        "tum",
        "--input",
        path_str(&tum),
        "--out",
        path_str(&root.join("x")),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--intrinsics"));
}

#[test]
fn eval_reports_tae_in_tables_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let sequence = synth_sequence(dir.path(), 3, "64x48", 23);
    let table = run_ok(&["eval", "--sequence", path_str(&sequence)]);
    assert!(table.contains("TAE↓"), "{table}");
    let gt = eval_json(&sequence, &["--pred", path_str(&sequence.join("gt"))]);
    let input = eval_json(&sequence, &[]);
    let (tae_gt, tae_input) = (gt["tae"].as_f64().unwrap(), input["tae"].as_f64().unwrap());
    eprintln!(
        "TAE of a synthetic sequence: ground truth {tae_gt:.4}, simulated estimate {tae_input:.4}"
    );
    assert!(tae_gt < tae_input, "{tae_gt} vs {tae_input}");
}
