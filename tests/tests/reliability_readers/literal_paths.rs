//! A sequence folder whose name holds glob characters (`seq[1]`) is read as written: the
//! pattern it would be (`seq1`) is expanded only when no such folder exists.

use std::path::Path;

use tcod_e2e::{path_str, run_ok, synth_sequence, tcod};

/// `tcod samples --no-augment` of one sample of `sequence`; returns the sample's crop, which
/// is the whole frame of the sequence it read.
fn sampled_frame(sequence: &str, out: &Path) -> serde_json::Value {
    run_ok(&[
        "samples",
        "--sequence",
        sequence,
        "--count",
        "1",
        "--no-augment",
        "--out",
        path_str(out),
    ]);
    let meta = std::fs::read_to_string(out.join("0/meta.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&meta).unwrap()["crop"].clone()
}

#[test]
fn a_folder_named_like_a_pattern_is_taken_literally() {
    let dir = tempfile::tempdir().unwrap();
    // Two sequences told apart by their size: `seq[1]` is 64x48, `seq1` (what the pattern
    // `seq[1]` matches) is 48x32.
    let literal = dir.path().join("seq[1]");
    std::fs::rename(
        synth_sequence(&dir.path().join("a"), 3, "64x48", 3),
        &literal,
    )
    .unwrap();
    let lookalike = dir.path().join("seq1");
    std::fs::rename(
        synth_sequence(&dir.path().join("b"), 3, "48x32", 4),
        &lookalike,
    )
    .unwrap();

    let crop = sampled_frame(path_str(&literal), &dir.path().join("literal"));
    assert_eq!(
        crop,
        serde_json::json!([0, 0, 64, 48]),
        "read another folder"
    );

    // Without the literal folder the same text is a pattern again, matching `seq1`.
    std::fs::remove_dir_all(&literal).unwrap();
    let crop = sampled_frame(path_str(&literal), &dir.path().join("pattern"));
    assert_eq!(crop, serde_json::json!([0, 0, 48, 32]));

    // And a pattern matching nothing names itself.
    std::fs::remove_dir_all(&lookalike).unwrap();
    let output = tcod(&[
        "samples",
        "--sequence",
        path_str(&literal),
        "--out",
        path_str(&dir.path().join("none")),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("seq[1]") && stderr.contains("matches no sequence folder"),
        "{stderr}"
    );
}
