//! `tcod convert` end to end: the real ScanNet sample in ../shared (skipped when absent) becomes
//! a native sequence of 11 metric 640×480 frames whose static scene reprojects within 1 %; bad
//! input is an error naming the file or the missing option.

use serde_json::Value;
use tcod_e2e::{read_npy_f32, shared_dir, tcod};

#[test]
fn the_scannet_sample_converts_to_a_sequence_that_passes_the_check() {
    let Some(sample) = shared_dir()
        .map(|d| d.join("data/scannet-sample"))
        .filter(|d| d.is_dir())
    else {
        eprintln!("skipped: ../shared/data/scannet-sample is not in this checkout");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scannet");
    let output = tcod(&[
        "convert",
        "--from",
        "scannet",
        "--input",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    println!("{stderr}{stdout}");
    assert_eq!(output.status.code(), Some(0), "{stderr}{stdout}");
    assert!(
        stderr.contains("11 frames of 640x480"),
        "the reader reports what it found: {stderr}"
    );
    assert!(
        stdout.contains("median relative reprojection error"),
        "{stdout}"
    );

    let meta: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sequence.json")).unwrap()).unwrap();
    assert_eq!(meta["frames"].as_array().unwrap().len(), 11);
    assert_eq!(
        (meta["width"].as_u64(), meta["height"].as_u64()),
        (Some(640), Some(480))
    );
    let depth = read_npy_f32(&out.join("gt/0.npy"));
    assert_eq!(depth.len(), 640 * 480);
    let mut valid: Vec<f32> = depth.into_iter().filter(|&d| d > 0.0).collect();
    valid.sort_by(f32::total_cmp);
    let median = valid[valid.len() / 2];
    assert!(valid.len() > 640 * 480 / 2, "most pixels hold depth");
    assert!(
        (0.3..8.0).contains(&median) && valid[valid.len() - 1] < 15.0,
        "indoor metres: median {median}"
    );

    let check = tcod(&["check", out.to_str().unwrap(), "--format", "json"]);
    let report: Value = serde_json::from_slice(&check.stdout).unwrap();
    let error = report["median_reprojection_error"].as_f64().unwrap();
    println!(
        "tcod check on the converted ScanNet sample: median relative reprojection error {:.3}%",
        error * 100.0
    );
    assert!(error < 0.01, "{error}");
    assert_eq!(report["warnings"].as_array().unwrap().len(), 0, "{report}");

    // The written sequence is an output like any other: not replaced without --force.
    let before = std::fs::read(out.join("sequence.json")).unwrap();
    let again = tcod(&[
        "convert",
        "--from",
        "scannet",
        "--input",
        sample.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--force"), "{stderr}");
    assert_eq!(std::fs::read(out.join("sequence.json")).unwrap(), before);
}

#[test]
fn missing_folders_and_missing_estimates_are_errors_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("scene");
    std::fs::create_dir_all(&empty).unwrap();
    let out = dir.path().join("out");
    let output = tcod(&[
        "convert",
        "--from",
        "scannet",
        "--input",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("scene/color") && stderr.contains("missing"),
        "{stderr}"
    );
    assert!(!out.join("sequence.json").exists());

    let inside = empty.join("converted");
    let output = tcod(&[
        "convert",
        "--from",
        "scannet",
        "--input",
        empty.to_str().unwrap(),
        "--out",
        inside.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--out") && stderr.contains("inside the input --input"),
        "{stderr}"
    );
    assert!(!inside.exists(), "nothing is written into an input");

    let output = tcod(&[
        "convert",
        "--from",
        "sintel",
        "--input",
        empty.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--scene"), "{stderr}");

    let output = tcod(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        empty.to_str().unwrap(),
        "--estimator",
        "stereo",
        "--estimated",
        "x",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        output.status.code(),
        Some(2),
        "clap refuses two sources of d_t"
    );
}

/// `tcod eval --sintel` is the paper's Sintel mask: the report of `--max-depth 30`.
#[test]
fn eval_sintel_is_max_depth_30() {
    let Some(room) = shared_dir()
        .map(|d| d.join("reference/metrics/room"))
        .filter(|d| d.is_dir())
    else {
        eprintln!("skipped: ../shared/reference/metrics/room is not in this checkout");
        return;
    };
    let room = room.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["eval", "--sequence", room, "--format", "json"];
        args.extend_from_slice(extra);
        tcod(&args)
    };
    let sintel = run(&["--sintel"]);
    let limited = run(&["--max-depth", "30"]);
    assert_eq!(
        sintel.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&sintel.stderr)
    );
    let a: Value = serde_json::from_slice(&sintel.stdout).unwrap();
    let b: Value = serde_json::from_slice(&limited.stdout).unwrap();
    assert_eq!(a, b);
    let both = run(&["--sintel", "--max-depth", "5"]);
    assert_eq!(both.status.code(), Some(2), "clap refuses both");
}
