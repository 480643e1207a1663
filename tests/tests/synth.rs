//! End-to-end tests of `tcod synth`: layout, determinism, presets, stereo and bad input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tcod_e2e::tcod;

fn synth(out: &Path, extra: &[&str]) {
    let out_text = out.to_str().unwrap();
    let mut args = vec!["synth", "--out", out_text];
    args.extend_from_slice(extra);
    let output = tcod(&args);
    assert!(
        output.status.success(),
        "tcod synth failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Every file under `dir`, by relative path, with its bytes.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(
                    path.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&path).unwrap(),
                );
            }
        }
    }
    out
}

fn sequence_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("sequence.json")).unwrap()).unwrap()
}

const SMALL: [&str; 8] = [
    "--sequences",
    "2",
    "--frames",
    "3",
    "--size",
    "64x48",
    "--samples",
    "2",
];

#[test]
fn writes_native_sequences_with_every_kind_of_file() {
    let dir = tempfile::tempdir().unwrap();
    synth(dir.path(), &SMALL);
    for name in ["quickstart_0000", "quickstart_0001"] {
        let seq = dir.path().join(name);
        let json = sequence_json(&seq);
        assert_eq!(json["format"], "tcod-sequence/1");
        assert_eq!(
            (json["width"].as_u64(), json["height"].as_u64()),
            (Some(64), Some(48))
        );
        assert_eq!(json["frames"].as_array().unwrap().len(), 3);
        let fx = json["intrinsics"]["fx"].as_f64().unwrap();
        assert!((fx - 0.8 * 64.0).abs() < 1e-9);
        for (folder, ext, count) in [
            ("rgb", "png", 3),
            ("depth", "npy", 3),
            ("gt", "npy", 3),
            ("flow", "flo", 2),
            ("dynamic", "png", 3),
        ] {
            let entries: Vec<_> = std::fs::read_dir(seq.join(folder))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            assert_eq!(entries.len(), count, "{name}/{folder}");
            assert!(entries.iter().all(|p| p.extension().unwrap() == ext));
        }
        // A .flo of 64×48: 12-byte header and two float32 per pixel.
        assert_eq!(
            std::fs::metadata(seq.join("flow/000000.flo"))
                .unwrap()
                .len(),
            12 + 64 * 48 * 8
        );
    }
}

#[test]
fn the_same_seed_gives_identical_files_and_another_seed_does_not() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let mut args = SMALL.to_vec();
    args.extend_from_slice(&["--seed", "7", "--stereo"]);
    synth(a.path(), &args);
    synth(b.path(), &args);
    let (files_a, files_b) = (files(a.path()), files(b.path()));
    assert!(
        files_a.len() >= 2 * 2 * (1 + 3 * 4 + 2),
        "{} files",
        files_a.len()
    );
    assert_eq!(
        files_a.keys().collect::<Vec<_>>(),
        files_b.keys().collect::<Vec<_>>()
    );
    for (path, bytes) in &files_a {
        assert!(
            bytes == &files_b[path],
            "{} differs between two runs",
            path.display()
        );
    }
    let seed_at = args.len() - 2;
    args[seed_at] = "8";
    synth(c.path(), &args);
    let rgb = Path::new("quickstart_0000/rgb/000000.png");
    assert_ne!(
        files_a[rgb],
        files(c.path())[rgb],
        "another seed gave the same image"
    );
}

#[test]
fn train_and_eval_scenes_differ_for_the_same_seed() {
    let (train, eval) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let args = [
        "--sequences",
        "1",
        "--frames",
        "1",
        "--size",
        "32x24",
        "--samples",
        "1",
    ];
    let mut train_args = args.to_vec();
    train_args.extend_from_slice(&["--preset", "train"]);
    let mut eval_args = args.to_vec();
    eval_args.extend_from_slice(&["--preset", "eval"]);
    synth(train.path(), &train_args);
    synth(eval.path(), &eval_args);
    let a = std::fs::read(train.path().join("train_0000/gt/000000.npy")).unwrap();
    let b = std::fs::read(eval.path().join("eval_0000/gt/000000.npy")).unwrap();
    assert_ne!(a, b);
}

#[test]
fn the_right_camera_sits_one_baseline_along_the_left_x_axis() {
    let dir = tempfile::tempdir().unwrap();
    synth(
        dir.path(),
        &[
            "--sequences",
            "1",
            "--frames",
            "2",
            "--size",
            "32x24",
            "--samples",
            "1",
            "--stereo",
        ],
    );
    let left = sequence_json(&dir.path().join("quickstart_0000"));
    let right = sequence_json(&dir.path().join("quickstart_0000_right"));
    for k in 0..2 {
        let l: Vec<f64> = left["frames"][k]["world_to_camera"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let r: Vec<f64> = right["frames"][k]["world_to_camera"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // Same rotation; translation differs by −baseline along x: t_r = t_l − (0.1, 0, 0).
        for i in [0, 1, 2, 4, 5, 6, 8, 9, 10] {
            assert!((l[i] - r[i]).abs() < 1e-12);
        }
        assert!(
            (l[3] - r[3] - 0.1).abs() < 1e-9
                && (l[7] - r[7]).abs() < 1e-12
                && (l[11] - r[11]).abs() < 1e-12
        );
    }
}

#[test]
fn bad_options_fail_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let output = tcod(&["synth", "--out", out, "--size", "64by48"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("WIDTHxHEIGHT"));
    let output = tcod(&["synth", "--out", out, "--frames", "0"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("--frames"));
    // A file where the output folder should be.
    let file = dir.path().join("taken");
    std::fs::write(&file, b"x").unwrap();
    let output = tcod(&[
        "synth",
        "--out",
        file.to_str().unwrap(),
        "--sequences",
        "1",
        "--frames",
        "1",
        "--size",
        "16x16",
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("taken"));
}

fn check_json(seq: &Path) -> (Option<i32>, serde_json::Value) {
    let output = tcod(&["check", seq.to_str().unwrap(), "--format", "json"]);
    let json = serde_json::from_slice(&output.stdout).unwrap_or_else(|e| {
        panic!(
            "tcod check printed no JSON ({e}): {}{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output.status.code(), json)
}

#[test]
fn tcod_check_finds_exact_geometry_and_flags_corrupted_poses() {
    let dir = tempfile::tempdir().unwrap();
    synth(
        dir.path(),
        &[
            "--sequences",
            "1",
            "--frames",
            "6",
            "--size",
            "64x48",
            "--samples",
            "1",
            "--seed",
            "3",
        ],
    );
    let seq = dir.path().join("quickstart_0000");
    let (code, report) = check_json(&seq);
    let error = report["median_reprojection_error"].as_f64().unwrap();
    assert!(error < 1e-3, "static reprojection error {error}");
    assert_eq!(code, Some(0), "warnings: {}", report["warnings"]);

    // A copy whose camera drifts 0.2 m per frame along its optical axis.
    let corrupted = dir.path().join("corrupted");
    for (relative, bytes) in files(&seq) {
        let path = corrupted.join(relative);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, bytes).unwrap();
    }
    let mut json = sequence_json(&corrupted);
    for (k, frame) in json["frames"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .enumerate()
    {
        let tz = frame["world_to_camera"][11].as_f64().unwrap();
        frame["world_to_camera"][11] = serde_json::json!(tz + 0.2 * k as f64);
    }
    std::fs::write(
        corrupted.join("sequence.json"),
        serde_json::to_vec(&json).unwrap(),
    )
    .unwrap();
    let (code, report) = check_json(&corrupted);
    let error = report["median_reprojection_error"].as_f64().unwrap();
    assert!(error > 1e-2, "corrupted poses give only {error}");
    assert_eq!(code, Some(3), "a large error is a warning");
}
