//! `tcod export` + `tcod infer` end to end on a synthetic sequence with random-weight networks.

use std::path::Path;

use tcod_e2e::{random_bundle, run_ok, synth_sequence, tcod};

/// Checks a binary little-endian PLY by hand (header, then 19-byte records: xyz f32, rgb u8,
/// confidence f32) and returns its vertex count and confidences.
fn read_ply(path: &Path) -> (usize, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap();
    let end = b"end_header\n";
    let header_end = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a PLY header")
        + end.len();
    let header = std::str::from_utf8(&bytes[..header_end]).unwrap();
    let mut lines = header.lines();
    assert_eq!(lines.next(), Some("ply"));
    assert_eq!(lines.next(), Some("format binary_little_endian 1.0"));
    let count: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .expect("a vertex element")
        .parse()
        .unwrap();
    let properties: Vec<&str> = header
        .lines()
        .filter(|l| l.starts_with("property"))
        .collect();
    assert_eq!(
        properties,
        [
            "property float x",
            "property float y",
            "property float z",
            "property uchar red",
            "property uchar green",
            "property uchar blue",
            "property float confidence"
        ]
    );
    let body = &bytes[header_end..];
    assert_eq!(
        body.len(),
        19 * count,
        "body holds exactly the announced vertices"
    );
    let confidences = body
        .chunks_exact(19)
        .map(|r| {
            let xyz: Vec<f32> = (0..3)
                .map(|k| f32::from_le_bytes(r[4 * k..4 * k + 4].try_into().unwrap()))
                .collect();
            assert!(xyz.iter().all(|v| v.is_finite()));
            f32::from_le_bytes(r[15..19].try_into().unwrap())
        })
        .collect();
    (count, confidences)
}

/// The shape of a `.npy` file (from its header dictionary).
fn npy_shape(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    let header = String::from_utf8_lossy(&bytes[10..]);
    let start = header.find("'shape': (").unwrap() + "'shape': (".len();
    header[start..start + header[start..].find(')').unwrap()].to_string()
}

#[test]
fn infer_writes_every_requested_output_and_a_valid_point_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let sequence = synth_sequence(root, 5, "64x48", 9);
    let bundle = random_bundle(root);
    let out = root.join("out");
    let stdout = run_ok(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--save",
        "exr,npy,png16,ply,vis",
    ]);

    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sequence.join("sequence.json")).unwrap())
            .unwrap();
    let names: Vec<&str> = meta["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 5);
    for name in &names {
        for file in [
            format!("depth/{name}.exr"),
            format!("depth/{name}.npy"),
            format!("depth/{name}.png"),
            format!("vis/{name}.png"),
            format!("vis/{name}_weights.png"),
        ] {
            assert!(out.join(&file).is_file(), "missing {file}");
        }
        assert_eq!(npy_shape(&out.join(format!("depth/{name}.npy"))), "48, 64");
    }

    let (count, confidences) = read_ply(&out.join("pointcloud.ply"));
    let reported: usize = stdout
        .lines()
        .find_map(|l| l.strip_prefix("point cloud: "))
        .and_then(|l| l.strip_suffix(" points"))
        .expect("the run reports its point count")
        .parse()
        .unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(count, reported);
    assert_eq!(summary["point_count"].as_u64(), Some(count as u64));
    assert_eq!(summary["frames"].as_u64(), Some(5));
    assert!(
        count >= 64 * 48 / 2,
        "a 64x48 scene gives thousands of points, got {count}"
    );
    // Every surviving point has ε ≤ ρ ≤ max_w.
    assert!(
        confidences.iter().all(|&c| (0.03..=5.0).contains(&c)),
        "confidence out of range"
    );
}

#[test]
fn the_bundle_settings_are_used_and_bad_inputs_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let syn = root.join("syn");
    run_ok(&[
        "synth",
        "--out",
        syn.to_str().unwrap(),
        "--sequences",
        "1",
        "--frames",
        "3",
        "--size",
        "64x48",
        "--seed",
        "4",
    ]);
    let sequence = syn.join("quickstart_0000");
    let config = root.join("fusion.toml");
    std::fs::write(&config, "no_global_pc = true\n").unwrap();
    let bundle = root.join("bundle");
    run_ok(&[
        "export",
        "--random-init",
        "--config",
        config.to_str().unwrap(),
        "--out",
        bundle.to_str().unwrap(),
    ]);
    let out = root.join("out");
    run_ok(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--save",
        "npy",
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["config"]["no_global_pc"], true);
    // Without a global cloud, the cloud is one frame's output: at most one point per pixel.
    assert!(summary["point_count"].as_u64().unwrap() <= 64 * 48);
    assert!(
        !out.join("pointcloud.ply").exists(),
        "ply was not requested"
    );

    let missing = root.join("no-such-bundle");
    let output = tcod(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        missing.to_str().unwrap(),
        "--output",
        root.join("out2").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("no-such-bundle"), "{stderr}");

    std::fs::write(&config, "no_global_pcc = true\n").unwrap();
    let output = tcod(&[
        "export",
        "--random-init",
        "--config",
        config.to_str().unwrap(),
        "--out",
        bundle.to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("fusion.toml"));
}

fn infer_point_count(sequence: &Path, bundle: &Path, out: &Path) -> u64 {
    run_ok(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--save",
        "npy",
    ]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    summary["point_count"].as_u64().unwrap()
}

#[test]
fn export_packages_checkpoints_in_half_precision() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let sequence = synth_sequence(root, 2, "64x48", 5);
    let random = root.join("random");
    run_ok(&["export", "--random-init", "--out", random.to_str().unwrap()]);
    // The random bundle's safetensors stand in for trained checkpoints.
    let half = root.join("half");
    run_ok(&[
        "export",
        "--temporal",
        random.join("temporal.safetensors").to_str().unwrap(),
        "--spatial",
        random.join("spatial.safetensors").to_str().unwrap(),
        "--half",
        "--out",
        half.to_str().unwrap(),
    ]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(half.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["temporal"]["precision"], "f16");
    assert_eq!(manifest["spatial"]["norm"], "instance");
    assert_eq!(manifest["fusion"]["max_confidence"], 5.0);
    let size = |b: &Path| {
        std::fs::metadata(b.join("temporal.safetensors"))
            .unwrap()
            .len()
    };
    assert!(
        size(&half) * 10 < size(&random) * 6,
        "f16 weights are about half the size"
    );
    assert!(infer_point_count(&sequence, &half, &root.join("out")) > 0);
    // Both checkpoints are required unless --random-init.
    assert!(
        !tcod(&["export", "--out", root.join("x").to_str().unwrap()])
            .status
            .success()
    );
}

#[test]
fn infer_accepts_a_bundle_imported_from_the_release_layout() {
    let Some(shared) = tcod_e2e::shared_dir() else {
        eprintln!("note: ../shared is absent; skipping the release-layout bundle test");
        return;
    };
    let parity = shared.join("reference/parity");
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let sequence = synth_sequence(root, 2, "64x48", 5);
    let bundle = root.join("release");
    run_ok(&[
        "model",
        "import-release",
        "--temporal",
        parity.join("temporal_release_layout.pt").to_str().unwrap(),
        "--spatial",
        parity.join("spatial_release_layout.pt").to_str().unwrap(),
        "--out",
        bundle.to_str().unwrap(),
    ]);
    // No fusion settings in an imported bundle: the defaults apply.
    assert!(infer_point_count(&sequence, &bundle, &root.join("out")) > 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("out/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["config"]["match_supersampling"], 2);

    // `tcod export` takes release checkpoints too, and says where they came from.
    let exported = root.join("exported");
    run_ok(&[
        "export",
        "--temporal",
        parity.join("temporal_release_layout.pt").to_str().unwrap(),
        "--spatial",
        parity.join("spatial_release_layout.pt").to_str().unwrap(),
        "--out",
        exported.to_str().unwrap(),
    ]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exported.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["temporal"]["source"]["kind"], "release-import");
    assert_eq!(manifest["spatial"]["norm"], "layer");
    assert!(infer_point_count(&sequence, &exported, &root.join("out3")) > 0);
}
