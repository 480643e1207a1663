//! `tcod eval` end to end on the reference room sequence (skips without ../shared).

use tcod_e2e::{shared_dir, tcod};

#[test]
fn eval_reproduces_the_reference_numbers_as_json() {
    let Some(shared) = shared_dir() else {
        eprintln!("note: ../shared is absent; skipping");
        return;
    };
    let reference = shared.join("reference/metrics");
    let room = reference.join("room");
    let output = tcod(&[
        "eval",
        "--sequence",
        room.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).expect("stdout is JSON");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reference.join("expected.json")).unwrap())
            .unwrap();
    assert_eq!(report["frames"], expected["frames"]);
    for (key, tolerance) in [
        ("opw", 0.01),
        ("sc", 0.01),
        ("rtc", 0.01),
        ("tcc", 0.01),
        ("sd_l1", 0.001),
        ("rae", 0.001),
        ("rms", 0.001),
        ("rms_log", 0.001),
        ("d1", 0.001),
        ("d2", 0.001),
        ("d3", 0.001),
        ("tae", 0.01),
    ] {
        let (got, want) = (
            report[key].as_f64().unwrap(),
            expected[key].as_f64().unwrap(),
        );
        assert!(
            ((got - want) / want).abs() <= tolerance,
            "{key}: {got} vs {want}"
        );
    }
    assert!(report["tcm"].as_f64().unwrap() > 0.0);
    assert_eq!(report["flow_source"], "ground-truth");
    assert_eq!(report["tcm_flow"], "TV-L1");
    assert_eq!(report["alignment"], "none");
}

#[test]
fn compare_and_epi_and_errors() {
    let Some(shared) = shared_dir() else {
        eprintln!("note: ../shared is absent; skipping");
        return;
    };
    let room = shared.join("reference/metrics/room");
    let out = tempfile::tempdir().unwrap();
    let epi = out.path().join("epi.png");
    let gt = room.join("gt");
    let output = tcod(&[
        "eval",
        "--sequence",
        room.to_str().unwrap(),
        "--compare",
        gt.to_str().unwrap(),
        "--format",
        "json",
        "--epi-row",
        "36",
        "--epi-out",
        epi.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let list: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(list.as_array().unwrap().len(), 2);
    assert_eq!(list[0]["name"], "input (depth/)");
    assert_eq!(list[1]["rms"], 0.0);
    assert_eq!(list[1]["change_pct"]["rms"], -100.0);
    // Three labelled bands of 8 frames × 4 rows (a 22-px caption above each, 4 px apart and
    // from the border) under 28-px title lines, the room's 96 columns stretched 3× to 288,
    // a colour bar to their right.
    let picture = std::fs::read(&epi).unwrap();
    assert_eq!(&picture[1..4], b"PNG");
    let (w, h) = (
        u32::from_be_bytes(picture[16..20].try_into().unwrap()),
        u32::from_be_bytes(picture[20..24].try_into().unwrap()),
    );
    let bands = 3 * (22 + 32) + 4 * 4;
    assert!(h > bands && (h - bands).is_multiple_of(28), "{w}x{h}");
    assert!(
        (2..=6).contains(&((h - bands) / 28)),
        "title lines of {w}x{h}"
    );
    assert!(w > 4 + 288 + 4 + 60 && w < 4 + 288 + 4 + 200, "{w}x{h}");

    let nowhere = out.path().join("no-such-predictions");
    let output = tcod(&[
        "eval",
        "--sequence",
        room.to_str().unwrap(),
        "--pred",
        nowhere.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("no-such-predictions"));
    let output = tcod(&[
        "eval",
        "--sequence",
        room.to_str().unwrap(),
        "--epi-row",
        "80",
        "--epi-out",
        epi.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("row 80"),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}
