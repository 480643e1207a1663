//! `tcod check` end to end: the reference room sequence, the same with inverted poses, and a
//! broken sequence.

use serde_json::Value;
use std::path::Path;
use tcod_e2e::{shared_dir, tcod};

fn room() -> Option<std::path::PathBuf> {
    let dir = shared_dir()?.join("reference/metrics/room");
    dir.is_dir().then_some(dir)
}

fn json_report(dir: &Path) -> (Option<i32>, Value) {
    let output = tcod(&["check", dir.to_str().unwrap(), "--format", "json"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output.status.code(), report)
}

/// A copy of the room (without flow) whose 4×4 matrices are inverted: camera-to-world stored
/// as world-to-camera.
fn inverted_copy(room: &Path, into: &Path) {
    for folder in ["rgb", "depth", "gt", "dynamic"] {
        std::fs::create_dir_all(into.join(folder)).unwrap();
        for entry in std::fs::read_dir(room.join(folder)).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(entry.path(), into.join(folder).join(entry.file_name())).unwrap();
        }
    }
    let mut meta: Value =
        serde_json::from_str(&std::fs::read_to_string(room.join("sequence.json")).unwrap())
            .unwrap();
    for frame in meta["frames"].as_array_mut().unwrap() {
        let m: Vec<f64> = frame["world_to_camera"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // [R t; 0 1]⁻¹ = [Rᵀ −Rᵀt; 0 1]
        let mut inverse = vec![0.0; 16];
        for r in 0..3 {
            for c in 0..3 {
                inverse[r * 4 + c] = m[c * 4 + r];
            }
            inverse[r * 4 + 3] = -(0..3).map(|k| m[k * 4 + r] * m[k * 4 + 3]).sum::<f64>();
        }
        inverse[15] = 1.0;
        frame["world_to_camera"] = Value::from(inverse);
    }
    std::fs::write(
        into.join("sequence.json"),
        serde_json::to_string_pretty(&meta).unwrap(),
    )
    .unwrap();
}

#[test]
fn the_reference_room_reprojects_exactly() {
    let Some(room) = room() else {
        eprintln!("note: ../shared/reference/metrics/room is absent, skipping");
        return;
    };
    let (code, report) = json_report(&room);
    assert_eq!(code, Some(0), "{report:#}");
    assert_eq!(report["frames"], 8);
    assert_eq!(report["width"], 96);
    assert_eq!(report["height"], 72);
    assert_eq!(report["warnings"], Value::Array(vec![]));
    let error = report["median_reprojection_error"].as_f64().unwrap();
    assert!(
        error < 1e-3,
        "exact ground truth reprojects within 0.1%: {error}"
    );

    let text = tcod(&["check", room.to_str().unwrap()]);
    assert_eq!(text.status.code(), Some(0));
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("gt: yes, flow: yes, dynamic: yes") && text.contains("warnings    none"),
        "{text}"
    );
}

#[test]
fn inverted_poses_give_a_large_error_and_say_so() {
    let Some(room) = room() else {
        eprintln!("note: ../shared/reference/metrics/room is absent, skipping");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    inverted_copy(&room, dir.path());
    let (code, report) = json_report(dir.path());
    assert_eq!(code, Some(3), "warnings give exit status 3: {report:#}");
    let error = report["median_reprojection_error"].as_f64().unwrap();
    assert!(error > 0.05, "{error}");
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| w
            .as_str()
            .unwrap()
            .contains("camera-to-world matrices stored as world-to-camera; invert them")),
        "{warnings:?}"
    );
    let text = tcod(&["check", dir.path().to_str().unwrap()]);
    assert_eq!(text.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&text.stdout).contains("invert them"));
}

#[test]
fn an_unreadable_sequence_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("sequence.json"),
        "{\"format\": \"tcod-sequence/1\", \"width\": 4}",
    )
    .unwrap();
    let output = tcod(&["check", dir.path().to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("sequence.json") && stderr.contains("missing field"),
        "{stderr}"
    );
}
