//! `tcod samples`, `tcod train temporal|spatial` and `tcod export` of the trained run folders,
//! end to end through the binary, at tiny sizes.

use std::path::Path;

use tcod_e2e::tcod;

fn run_ok(args: &[&str]) -> String {
    let output = tcod(args);
    assert!(
        output.status.success(),
        "tcod {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&output.stderr),
        String::from_utf8_lossy(&output.stdout)
    );
    String::from_utf8(output.stdout).unwrap()
}

fn tiny_recipe(dir: &Path, network: &str) -> std::path::PathBuf {
    let text = format!(
        r#"network = "{network}"
stage = "pretrain"
learning_rate = 1e-3
batch_size = 2
crop = [32, 48]
epochs = 1
steps = 2
checkpoint_every = 2

[temporal_loss]
l1 = 10.0
bce = 0.1
gradient = 0.05
vgg = 0.0

[data.synthetic]
preset = "quickstart"
sequences = 1
validation_sequences = 1
frames = 3
width = 48
height = 32
"#
    );
    let path = dir.join(format!("{network}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn samples_are_written_with_their_maps_meta_and_contact_sheet() {
    let dir = tempfile::tempdir().unwrap();
    let synth = dir.path().join("synth");
    run_ok(&[
        "synth",
        "--preset",
        "quickstart",
        "--sequences",
        "1",
        "--frames",
        "4",
        "--size",
        "64x48",
        "--out",
        synth.to_str().unwrap(),
    ]);
    let out = dir.path().join("samples");
    let sequence = synth.join("quickstart_0000");
    let text = run_ok(&[
        "samples",
        "--sequence",
        sequence.to_str().unwrap(),
        "--count",
        "3",
        "--no-augment",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(text.contains("wrote 3 samples"), "{text}");
    for i in 0..3 {
        let sample = out.join(i.to_string());
        for file in [
            "depth.npy",
            "prior_depth.npy",
            "gt.npy",
            "rgb.png",
            "prior_rgb.png",
            "valid.png",
            "sheet.png",
        ] {
            assert!(sample.join(file).is_file(), "{file} of sample {i}");
        }
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sample.join("meta.json")).unwrap())
                .unwrap();
        // Without augmentation: the whole frame, scale 1, an offset in range.
        assert_eq!(meta["crop"], serde_json::json!([0, 0, 64, 48]));
        assert_eq!(meta["depth_scale"].as_f64(), Some(1.0));
        let k = meta["k"].as_i64().unwrap();
        assert!(k != 0 && k.abs() <= 7, "k = {k}");
        // npy: 128-byte header + 64·48 float32.
        let bytes = std::fs::read(sample.join("prior_depth.npy")).unwrap();
        assert_eq!(bytes.len(), 128 + 64 * 48 * 4);
    }
    assert!(out.join("contact_sheet.png").is_file());

    // Both or neither: a recipe or sequences.
    let output = tcod(&["samples", "--out", out.to_str().unwrap()]);
    assert!(!output.status.success());
}

#[test]
fn trained_run_folders_export_to_a_bundle() {
    let dir = tempfile::tempdir().unwrap();
    let temporal_run = dir.path().join("temporal");
    let spatial_run = dir.path().join("spatial");
    let text = run_ok(&[
        "train",
        "temporal",
        "--config",
        tiny_recipe(dir.path(), "temporal").to_str().unwrap(),
        "--out",
        temporal_run.to_str().unwrap(),
    ]);
    assert!(text.contains("2 steps"), "{text}");
    assert!(temporal_run.join("final/temporal.safetensors").is_file());
    let config = std::fs::read_to_string(temporal_run.join("config.toml")).unwrap();
    assert!(
        config.contains("[augmentation]") && config.contains("checkpoint_every = 2"),
        "{config}"
    );

    run_ok(&[
        "train",
        "spatial",
        "--config",
        tiny_recipe(dir.path(), "spatial").to_str().unwrap(),
        "--out",
        spatial_run.to_str().unwrap(),
        "--temporal",
        temporal_run.to_str().unwrap(),
    ]);
    let bundle = dir.path().join("bundle");
    run_ok(&[
        "export",
        "--temporal",
        temporal_run.to_str().unwrap(),
        "--spatial",
        spatial_run.to_str().unwrap(),
        "--out",
        bundle.to_str().unwrap(),
    ]);
    assert!(bundle.join("manifest.json").is_file());

    // The wrong network's recipe is refused by name.
    let output = tcod(&[
        "train",
        "spatial",
        "--config",
        tiny_recipe(dir.path(), "temporal").to_str().unwrap(),
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("tcod train temporal"));
}
