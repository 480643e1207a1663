//! Data that reads but is silently wrong (units, intrinsics, a frame at another scale) and frames too small to run: each is named or refused cleanly.

use super::*;

/// Runs tcod with stdin closed; (exit status, stdout, stderr).
fn tcod_output(args: &[&str]) -> (Option<i32>, String, String) {
    let output = std::process::Command::new(tcod_binary())
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    (
        output.status.code(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn scale_depth(path: &Path, factor: f32) {
    let depth = tcod_data::read_depth(path).unwrap();
    tcod_data::write_depth(path, &depth.map(|d| d * factor)).unwrap();
}

/// Silently wrong data that still reads: `tcod check` names wrong units, a wrong focal length
/// and the one frame at another scale; `tcod eval` names a frame it could not score.
#[test]
fn wrong_units_intrinsics_and_unscorable_frames_are_named() {
    let fixture = fixture();
    let copy = |dir: &Path| {
        let seq = dir.join("seq");
        copy_dir(&fixture.sequence, &seq);
        seq
    };
    let dir = tempfile::tempdir().unwrap();

    // Every input frame in millimetres against metres of ground truth.
    let seq = copy(&dir.path().join("mm"));
    for i in 0..FRAMES {
        scale_depth(&seq.join(format!("depth/{i:06}.npy")), 1000.0);
    }
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(stdout.contains("millimetres"), "{stdout}");

    // One frame of four in millimetres: that frame is named, the others are not.
    let seq = copy(&dir.path().join("one"));
    scale_depth(&seq.join("depth/000002.npy"), 1000.0);
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    let warning = stdout
        .lines()
        .find(|l| l.contains("another scale"))
        .unwrap_or_else(|| panic!("no outlier warning: {stdout}"));
    assert!(
        warning.contains("000002") && !warning.contains("000001"),
        "{warning}"
    );

    // fx, fy stored twice too large.
    let seq = copy(&dir.path().join("focal"));
    edit_json(&seq.join("sequence.json"), |v| {
        for key in ["fx", "fy"] {
            v["intrinsics"][key] = (v["intrinsics"][key].as_f64().unwrap() * 2.0).into();
        }
    });
    let (code, stdout, _) = tcod_output(&["check", seq.to_str().unwrap()]);
    assert_eq!(code, Some(3), "{stdout}");
    assert!(stdout.contains("focal length looks half"), "{stdout}");

    // A prediction frame that is all NaN is reported as skipped, not silently dropped.
    let seq = copy(&dir.path().join("eval"));
    let pred = dir.path().join("pred");
    copy_dir(&seq.join("depth"), &pred);
    write(&pred.join("000001.npy"), &f32_frame(f32::NAN));
    let (code, stdout, stderr) = tcod_output(&[
        "eval",
        "--sequence",
        seq.to_str().unwrap(),
        "--pred",
        pred.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("000001") && stderr.contains("left out"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["scored_frames"], 3, "{report}");
    let fraction = report["scored_pixel_fraction"].as_f64().unwrap();
    assert!(
        (0.5..0.76).contains(&fraction),
        "one frame of four unscored: {fraction}"
    );
}

/// Frames as small as one pixel: `check` and `infer` both refuse frames under two pixels a side
/// (the fusion's minimum) and fuse 3x2 into finite depth; `eval` never panics on them.
#[test]
fn tiny_frames_run_or_are_refused_cleanly() {
    let fixture = fixture();
    let dir = tempfile::tempdir().unwrap();
    for (width, height) in [(1usize, 1usize), (3, 2), (1, 17)] {
        let seq = dir.path().join(format!("seq{width}x{height}"));
        let k = tcod_geometry::Intrinsics::new(2.0, 2.0, 0.0, 0.0).unwrap();
        let mut writer =
            tcod_data::SequenceWriter::create(&seq, width, height, k, tcod_data::DepthFormat::Npy)
                .unwrap();
        let depth = tcod_geometry::Image::from_fn(width, height, 1, |_, _, _| 2.0f32);
        let rgb = tcod_geometry::Image::from_fn(width, height, 3, |x, _, c| (x + c) as f32 / 9.0);
        for i in 0..3 {
            let pose = tcod_geometry::Pose::from_row_major(&[
                1.0,
                0.0,
                0.0,
                0.01 * i as f64,
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                0.0,
                1.0,
            ])
            .unwrap();
            writer
                .write_frame(tcod_data::FrameData {
                    name: &format!("{i:06}"),
                    pose,
                    rgb: &rgb,
                    depth: &depth,
                    gt: Some(&depth),
                    flow: None,
                    dynamic: None,
                })
                .unwrap();
        }
        writer.finish().unwrap();
        let out = dir.path().join(format!("out{width}x{height}"));
        let seq_arg = seq.to_str().unwrap();
        let runs: Vec<Vec<&str>> = vec![
            vec!["check", seq_arg],
            vec![
                "infer",
                "--input",
                seq_arg,
                "--model",
                fixture.bundle.to_str().unwrap(),
                "--output",
                out.to_str().unwrap(),
                "--save",
                "npy",
            ],
            vec!["eval", "--sequence", seq_arg],
        ];
        for args in runs {
            let (code, stdout, stderr) = tcod_output(&args);
            assert!(
                !stderr.contains("panicked") && matches!(code, Some(0) | Some(1) | Some(3)),
                "{width}x{height} {args:?}: {code:?} {stderr}"
            );
            if code == Some(1) {
                assert!(
                    stderr.contains(seq_arg),
                    "{width}x{height} {args:?}: {stderr}"
                );
            }
            // The fusion needs two pixels per side; check and infer agree on it.
            let fusable = width >= 2 && height >= 2;
            if args[0] != "eval" {
                assert_eq!(
                    code == Some(1),
                    !fusable,
                    "{width}x{height} {args:?}: {stderr}"
                );
            }
            if !fusable && code == Some(1) && args[0] != "eval" {
                assert!(stderr.contains("too small"), "{stderr}");
            }
            if args[0] == "infer" && fusable {
                assert_eq!(code, Some(0), "{width}x{height}: {stderr}{stdout}");
                let fused = tcod_data::read_depth(out.join("depth/000002.npy")).unwrap();
                assert_eq!(fused.size(), (width, height));
                assert!(fused.data().iter().all(|d| d.is_finite()));
            }
        }
    }
}
