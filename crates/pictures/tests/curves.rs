//! `curves.png` from a `log.jsonl`: the series read back as logged, the picture written,
//! decoded and showing the lines; malformed logs are errors naming the line.

use tcod_pictures::curves::{read_log, render_curves, write_curves, CurvesError, CURVES_FILE};

/// A Θ run's log as `RunLog` writes it: step lines every 10 steps, a validation line at steps
/// 20 and 40, a null (non-finite) term.
fn fixture() -> String {
    let mut lines = Vec::new();
    for step in (10..=40).step_by(10) {
        let s = step as f64;
        lines.push(format!(
            r#"{{"step":{step},"epoch":0,"loss":{},"l1":{},"bce":{},"gradient":{},"lr":0.0005,"samples_per_s":{}}}"#,
            2.0 / s,
            1.5 / s,
            0.3 / s,
            if step == 30 { "null".to_string() } else { (0.05 / s).to_string() },
            if step == 10 { "null".to_string() } else { "12.5".to_string() },
        ));
        if step % 20 == 0 {
            lines.push(format!(
                r#"{{"step":{step},"val_loss":{},"val_l1_fused":{},"val_l1_depth":0.09,"val_l1_prior":{}}}"#,
                1.0 / s,
                0.5 / s,
                0.2 / s
            ));
        }
    }
    lines.join("\n") + "\n"
}

#[test]
fn the_series_are_read_as_logged() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.jsonl");
    std::fs::write(&log, fixture()).unwrap();
    let curves = read_log(&log).unwrap();
    let names: Vec<&str> = curves.training.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names[0], "loss");
    let mut terms = names[1..].to_vec();
    terms.sort();
    assert_eq!(
        terms,
        ["bce", "gradient", "l1"],
        "lr and samples_per_s are not terms"
    );
    assert_eq!(
        curves.training[0].points,
        vec![(10.0, 0.2), (20.0, 0.1), (30.0, 2.0 / 30.0), (40.0, 0.05)]
    );
    let gradient = curves
        .training
        .iter()
        .find(|s| s.name == "gradient")
        .unwrap();
    assert_eq!(gradient.points.len(), 3, "the null of step 30 is left out");
    assert_eq!(
        curves.validation_loss.as_ref().unwrap().points,
        vec![(20.0, 0.05), (40.0, 0.025)]
    );
    let l1: Vec<&str> = curves
        .validation_l1
        .iter()
        .map(|s| s.name.as_str())
        .collect();
    assert_eq!(
        l1,
        ["val_l1_fused", "val_l1_depth", "val_l1_prior"],
        "the output first"
    );
    assert_eq!(
        curves.validation_l1[1].points,
        vec![(20.0, 0.09), (40.0, 0.09)]
    );
}

#[test]
fn curves_png_is_written_and_decodes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("log.jsonl"), fixture()).unwrap();
    let path = write_curves(
        dir.path(),
        "Θ (temporal fusion) training",
        "inverse depth, 1/m",
    )
    .unwrap();
    assert_eq!(path, dir.path().join(CURVES_FILE));
    let picture = tcod_data::formats::rgb::read_rgb8(&path).unwrap();
    let curves = read_log(&dir.path().join("log.jsonl")).unwrap();
    assert_eq!(
        picture,
        render_curves(
            &curves,
            "Θ (temporal fusion) training",
            "inverse depth, 1/m"
        )
        .unwrap()
    );
    assert_eq!(picture.size(), (1120, 760));
    // The loss is drawn in the first palette colour in the top chart, the first validation
    // series in the same colour in the bottom one.
    let blue = |y0: usize, y1: usize| {
        (y0..y1)
            .flat_map(|y| (0..1120).map(move |x| (x, y)))
            .filter(|&(x, y)| picture.pixel(x, y) == [31, 119, 180])
            .count()
    };
    assert!(blue(0, 380) > 300, "training loss line: {}", blue(0, 380));
    assert!(blue(380, 760) > 300, "validation line: {}", blue(380, 760));
    if let Some(keep) = std::env::var_os("TCOD_PICTURES_DIR") {
        std::fs::copy(
            &path,
            std::path::Path::new(&keep).join("curves_fixture.png"),
        )
        .unwrap();
    }
    // No partial file is left behind.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn bad_and_empty_logs_are_errors_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log.jsonl");
    std::fs::write(&log, "{\"step\":1,\"loss\":0.5}\nnot json\n").unwrap();
    let error = read_log(&log).unwrap_err();
    assert!(
        matches!(error, CurvesError::BadLine { line: 2, .. }),
        "{error}"
    );
    assert!(error.to_string().contains("log.jsonl"), "{error}");
    std::fs::write(&log, "{\"step\":20,\"val_loss\":0.5}\n").unwrap();
    assert!(matches!(read_log(&log), Err(CurvesError::Empty(_))));
    assert!(matches!(
        read_log(&dir.path().join("missing.jsonl")),
        Err(CurvesError::Io { .. })
    ));
}
