//! End-to-end tests of `tcod stereo` and `tcod bench stereo`: one pair, a synthetic stereo
//! sequence turned into a native sequence with matcher depth, and the bad inputs (mismatched
//! sizes name both files, an empty disparity range, an existing output).

use std::path::Path;
use tcod_data::formats::rgb::write_rgb8;
use tcod_e2e::{path_str, read_npy_f32, run_ok, tcod};
use tcod_geometry::Image;

/// A smooth random texture at column `x` (continuous), row `y`.
fn texture(x: f32, y: usize) -> u8 {
    let cell = |i: i64, j: i64| {
        let mut h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        h ^= h >> 31;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        ((h >> 40) & 0xFF) as f32
    };
    let (scale, v) = (2.0f32, y as f32 / 2.0);
    let u = x / scale;
    let (i, j) = (u.floor() as i64, v.floor() as i64);
    let (fu, fv) = (u - u.floor(), v - v.floor());
    let top = cell(i, j) * (1.0 - fu) + cell(i + 1, j) * fu;
    let bottom = cell(i, j + 1) * (1.0 - fu) + cell(i + 1, j + 1) * fu;
    (top * (1.0 - fv) + bottom * fv).round() as u8
}

/// A pair whose right image is the left one moved left by `disparity` pixels.
fn write_shifted_pair(
    dir: &Path,
    width: usize,
    right_width: usize,
    disparity: f32,
) -> (String, String) {
    let left = Image::from_fn(width, 48, 3, |x, y, _| texture(x as f32, y));
    let right = Image::from_fn(right_width, 48, 3, |x, y, _| {
        texture(x as f32 + disparity, y)
    });
    let (l, r) = (dir.join("L.png"), dir.join("R.png"));
    write_rgb8(&l, &left).unwrap();
    write_rgb8(&r, &right).unwrap();
    (path_str(&l).to_string(), path_str(&r).to_string())
}

#[test]
fn one_pair_gives_its_disparity_file_and_picture() {
    let dir = tempfile::tempdir().unwrap();
    let (left, right) = write_shifted_pair(dir.path(), 80, 80, 6.0);
    let out = dir.path().join("out");
    let stdout = run_ok(&[
        "stereo",
        "--left",
        &left,
        "--right",
        &right,
        "--max-disparity",
        "16",
        "--out",
        path_str(&out),
    ]);
    assert!(stdout.contains("valid"), "{stdout}");
    let disparity = read_npy_f32(&out.join("disparity.npy"));
    assert_eq!(disparity.len(), 80 * 48);
    // Columns that see their match (x ≥ 6, away from the borders) hold 6 px.
    let mut inside = Vec::new();
    for y in 4..44 {
        for x in 12..76 {
            inside.push(disparity[y * 80 + x]);
        }
    }
    let right_ones = inside.iter().filter(|&&d| (d - 6.0).abs() < 0.5).count();
    assert!(
        right_ones as f64 > 0.9 * inside.len() as f64,
        "{right_ones} of {}",
        inside.len()
    );
    assert!(out.join("disparity.png").is_file());
    // The same output again is refused without --force.
    let again = tcod(&[
        "stereo",
        "--left",
        &left,
        "--right",
        &right,
        "--max-disparity",
        "16",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(again.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

#[test]
fn mismatched_sizes_name_both_files_and_an_empty_range_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (left, right) = write_shifted_pair(dir.path(), 80, 79, 6.0);
    let out = dir.path().join("out");
    let output = tcod(&[
        "stereo",
        "--left",
        &left,
        "--right",
        &right,
        "--max-disparity",
        "16",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let message = String::from_utf8_lossy(&output.stderr);
    assert!(
        message.contains(&left) && message.contains(&right),
        "{message}"
    );
    assert!(
        message.contains("80x48") && message.contains("79x48"),
        "{message}"
    );
    assert!(!out.exists(), "nothing is written on failure");

    let (left, right) = write_shifted_pair(dir.path(), 80, 80, 6.0);
    let output = tcod(&[
        "stereo",
        "--left",
        &left,
        "--right",
        &right,
        "--max-disparity",
        "0",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--max-disparity"));
    let output = tcod(&[
        "stereo",
        "--left",
        &left,
        "--right",
        &right,
        "--paths",
        "6",
        "--out",
        path_str(&out),
    ]);
    assert_eq!(output.status.code(), Some(2), "a usage error");
}

#[test]
fn a_synthetic_stereo_sequence_becomes_a_native_sequence_with_matcher_depth() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("syn");
    run_ok(&[
        "synth",
        "--out",
        path_str(&synth),
        "--sequences",
        "1",
        "--frames",
        "2",
        "--size",
        "128x96",
        "--samples",
        "2",
        "--stereo",
        "--depth-format",
        "npy",
    ]);
    let (left, right) = (
        synth.join("quickstart_0000"),
        synth.join("quickstart_0000_right"),
    );
    let out = dir.path().join("matched");
    let stdout = run_ok(&[
        "stereo",
        "--left",
        path_str(&left),
        "--right",
        path_str(&right),
        "--out",
        path_str(&out),
        "--pictures",
    ]);
    assert!(stdout.contains("baseline 0.1000 m"), "{stdout}");
    let check = tcod(&["check", path_str(&out)]);
    assert!(
        matches!(check.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("sequence.json")).unwrap()).unwrap();
    let focal_baseline = json["intrinsics"]["fx"].as_f64().unwrap() as f32 * 0.1;
    for name in ["000000", "000001"] {
        let depth = read_npy_f32(&out.join("depth").join(format!("{name}.npy")));
        let truth = read_npy_f32(&out.join("gt").join(format!("{name}.npy")));
        // In disparity, where the matcher's error lives: f·B/z.
        let mut errors: Vec<f32> = depth
            .iter()
            .zip(&truth)
            .filter(|(&d, &t)| d > 0.0 && t > 0.0)
            .map(|(&d, &t)| (focal_baseline / d - focal_baseline / t).abs())
            .collect();
        assert!(
            errors.len() > depth.len() * 3 / 4,
            "{name}: {} valid",
            errors.len()
        );
        errors.sort_by(f32::total_cmp);
        let median = errors[errors.len() / 2];
        let within_two = errors.iter().filter(|&&e| e <= 2.0).count();
        assert!(median < 0.3, "{name}: median disparity error {median} px");
        assert!(
            within_two as f64 > 0.9 * errors.len() as f64,
            "{name}: {within_two} of {}",
            errors.len()
        );
        assert!(out.join("stereo").join(format!("{name}.png")).is_file());
    }
}

#[test]
fn the_benchmark_prints_its_median_as_json() {
    let stdout = run_ok(&[
        "bench",
        "stereo",
        "--size",
        "64x48",
        "--max-disparity",
        "16",
        "--repeats",
        "1",
        "--json",
    ]);
    let value: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(value["ms"].as_f64().unwrap() > 0.0, "{stdout}");
}

#[test]
fn convert_estimator_sgm_matches_sintels_stereo_layout() {
    use tcod_data::formats::sintel::{write_cam, write_dpt};
    use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("sintel");
    let training = root.join("training");
    let options = SynthOptions {
        sequences: 1,
        frames: 2,
        width: 96,
        height: 64,
        seed: 2,
        stereo: true,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let plans = plan_sequences(&options);
    for folder in ["final", "final_right", "depth", "camdata_left"] {
        std::fs::create_dir_all(training.join(folder).join("alley_1")).unwrap();
    }
    for i in 0..2 {
        let (left, right) = (
            synthesize_frame(&plans[0], &options, i),
            synthesize_frame(&plans[1], &options, i),
        );
        let name = format!("frame_{:04}", i + 1);
        let at = |folder: &str, ext: &str| {
            training
                .join(folder)
                .join("alley_1")
                .join(format!("{name}.{ext}"))
        };
        write_rgb8(at("final", "png"), &left.render.rgb).unwrap();
        write_rgb8(at("final_right", "png"), &right.render.rgb).unwrap();
        write_dpt(at("depth", "dpt"), &left.render.depth).unwrap();
        write_cam(
            at("camdata_left", "cam"),
            &plans[0].camera.intrinsics,
            &left.render.pose,
        )
        .unwrap();
    }
    let out = dir.path().join("alley_1");
    let output = tcod(&[
        "convert",
        "--from",
        "sintel",
        "--input",
        path_str(&root),
        "--scene",
        "alley_1",
        "--estimator",
        "sgm",
        "--out",
        path_str(&out),
    ]);
    assert!(
        matches!(output.status.code(), Some(0 | 3)),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stderr).contains("stereo matcher"));
    // d_t is the matcher's depth: close to the ground truth, not equal to it.
    for name in ["frame_0001", "frame_0002"] {
        let depth = read_npy_f32(&out.join("depth").join(format!("{name}.npy")));
        let truth = read_npy_f32(&out.join("gt").join(format!("{name}.npy")));
        let mut errors: Vec<f32> = depth
            .iter()
            .zip(&truth)
            .filter(|(&d, &t)| d > 0.0 && t > 0.0)
            .map(|(&d, &t)| (d - t).abs() / t)
            .collect();
        assert!(
            errors.len() > depth.len() / 2,
            "{name}: {} valid",
            errors.len()
        );
        errors.sort_by(f32::total_cmp);
        assert!(
            errors[errors.len() / 2] < 0.1,
            "{name}: {}",
            errors[errors.len() / 2]
        );
        assert_ne!(depth, truth);
    }
    // The data set itself is left as it was: no matcher output inside it.
    let entries: Vec<_> = std::fs::read_dir(&training).unwrap().collect();
    assert_eq!(entries.len(), 4);
}

#[test]
fn two_folders_of_pairs_give_one_map_per_pair_and_a_missing_twin_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (lefts, rights) = (dir.path().join("left"), dir.path().join("right"));
    for (folder, shift) in [(&lefts, 0.0), (&rights, 5.0)] {
        std::fs::create_dir_all(folder).unwrap();
        for name in ["a", "b"] {
            let image = Image::from_fn(64, 48, 3, |x, y, _| texture(x as f32 + shift, y));
            write_rgb8(folder.join(format!("{name}.png")), &image).unwrap();
        }
    }
    let out = dir.path().join("out");
    run_ok(&[
        "stereo",
        "--left",
        path_str(&lefts),
        "--right",
        path_str(&rights),
        "--max-disparity",
        "16",
        "--out",
        path_str(&out),
    ]);
    for name in ["a", "b"] {
        let disparity = read_npy_f32(&out.join(format!("{name}.npy")));
        let five = disparity.iter().filter(|&&d| (d - 5.0).abs() < 0.5).count();
        assert!(five > disparity.len() / 2, "{name}: {five}");
        assert!(out.join(format!("{name}.png")).is_file());
    }
    std::fs::remove_file(rights.join("b.png")).unwrap();
    let output = tcod(&[
        "stereo",
        "--left",
        path_str(&lefts),
        "--right",
        path_str(&rights),
        "--out",
        path_str(&dir.path().join("out2")),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("b.png"));
}
