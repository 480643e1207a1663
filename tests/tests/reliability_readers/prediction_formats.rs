//! `tcod infer --save exr,npy,png16` writes every frame three times; `tcod eval --pred` on that
//! output scores the npy files (the most precise, with exr), says so in its table, and gives
//! exactly the figures of a folder holding the npy files alone.

use std::path::Path;

use tcod_e2e::{path_str, random_bundle, run_ok, synth_sequence};

/// `tcod eval` of `pred` on `sequence` in `format` (json or table).
fn eval(sequence: &Path, pred: &Path, format: &str) -> String {
    run_ok(&[
        "eval",
        "--sequence",
        path_str(sequence),
        "--pred",
        path_str(pred),
        "--format",
        format,
    ])
}

#[test]
fn infer_output_in_three_formats_is_scored_as_its_npy() {
    let dir = tempfile::tempdir().unwrap();
    let sequence = synth_sequence(dir.path(), 3, "64x48", 21);
    let bundle = random_bundle(dir.path());
    let all = dir.path().join("all");
    run_ok(&[
        "infer",
        "--input",
        path_str(&sequence),
        "--model",
        path_str(&bundle),
        "--output",
        path_str(&all),
        "--save",
        "exr,npy,png16",
    ]);
    // The npy-only folder holds the very files infer wrote, so any difference is the choice.
    let npy_only = dir.path().join("npy_only/depth");
    std::fs::create_dir_all(&npy_only).unwrap();
    let mut frames = 0;
    for entry in std::fs::read_dir(all.join("depth")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "npy") {
            std::fs::copy(&path, npy_only.join(path.file_name().unwrap())).unwrap();
            frames += 1;
        }
    }
    assert_eq!(frames, 3, "infer wrote {frames} npy files");

    let scored: serde_json::Value = serde_json::from_str(&eval(&sequence, &all, "json")).unwrap();
    let expected: serde_json::Value =
        serde_json::from_str(&eval(&sequence, &npy_only, "json")).unwrap();
    assert_eq!(scored, expected);
    assert_eq!(scored["frames"], 3, "{scored}");

    let table = eval(&sequence, &all, "table");
    assert!(table.contains("(npy; exr, png left unread)"), "{table}");
    let table = eval(&sequence, &npy_only, "table");
    assert!(!table.contains("left unread"), "{table}");
}
