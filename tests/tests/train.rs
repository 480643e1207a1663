//! `tcod samples`, `tcod train temporal|spatial` and `tcod export` of the trained run folders,
//! end to end through the binary, at tiny sizes.

use std::path::Path;

use tcod_e2e::{run_ok, tcod};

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

    let theta_before = std::fs::read(temporal_run.join("final/temporal.safetensors")).unwrap();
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
    // Φ trains on d_f of the frozen Θ: Θ's weights are untouched.
    let theta_after = std::fs::read(temporal_run.join("final/temporal.safetensors")).unwrap();
    assert!(
        theta_before == theta_after,
        "training Φ changed Θ's weights"
    );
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

    // The bundle of trained weights runs the online fusion.
    let synth = dir.path().join("synth");
    run_ok(&[
        "synth",
        "--preset",
        "eval",
        "--sequences",
        "1",
        "--frames",
        "3",
        "--size",
        "48x32",
        "--out",
        synth.to_str().unwrap(),
    ]);
    let fused = dir.path().join("fused");
    run_ok(&[
        "infer",
        "--input",
        synth.join("eval_0000").to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        fused.to_str().unwrap(),
        "--save",
        "npy",
    ]);
    assert_eq!(std::fs::read_dir(fused.join("depth")).unwrap().count(), 3);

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

fn losses(log: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(log)
        .unwrap()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("loss").is_some())
        .map(|v| (v["step"].as_u64().unwrap(), v["loss"].as_f64().unwrap()))
        .collect()
}

/// Ctrl-C (SIGINT) stops after the current step with a checkpoint; `--resume` then gives the
/// losses of the uninterrupted run.
#[cfg(unix)]
#[test]
fn ctrl_c_checkpoints_and_resume_reproduces_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let recipe = tiny_recipe(dir.path(), "temporal");
    let text = std::fs::read_to_string(&recipe)
        .unwrap()
        .replace(
            "steps = 2\ncheckpoint_every = 2",
            "steps = 8\ncheckpoint_every = 8",
        )
        .replace("frames = 3", "frames = 5");
    std::fs::write(&recipe, text).unwrap();
    let whole = dir.path().join("whole");
    run_ok(&[
        "train",
        "temporal",
        "--config",
        recipe.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
    ]);
    let expected = losses(&whole.join("log.jsonl"));
    assert_eq!(expected.len(), 8);

    let stopped = dir.path().join("stopped");
    let mut child = std::process::Command::new(tcod_e2e::tcod_binary())
        .args([
            "train",
            "temporal",
            "--config",
            recipe.to_str().unwrap(),
            "--out",
            stopped.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let log = stopped.join("log.jsonl");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !(log.is_file() && losses(&log).len() >= 2) {
        assert!(
            std::time::Instant::now() < deadline,
            "no training step within 2 minutes"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    assert!(std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let status = child.wait().unwrap();
    assert_eq!(
        status.code(),
        Some(130),
        "an interrupted run exits with 130"
    );
    let done = losses(&log).len();
    assert!((2..8).contains(&done), "{done} steps before the stop");
    let steps: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(stopped.join("checkpoints/steps-1.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        steps["steps"].as_u64(),
        Some(done as u64),
        "the checkpoint is at the stop"
    );
    assert!(!stopped.join("final").exists());

    let text = run_ok(&[
        "train",
        "temporal",
        "--config",
        recipe.to_str().unwrap(),
        "--out",
        stopped.to_str().unwrap(),
        "--resume",
    ]);
    assert!(text.contains(&format!("resumed at step {done}")), "{text}");
    let resumed = losses(&log);
    assert_eq!(resumed.len(), 8);
    for ((step, a), (_, b)) in resumed.iter().zip(&expected) {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "step {step}: {a} vs {b}"
        );
    }
}
