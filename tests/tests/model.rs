//! `tcod model`: summary figures and a forward pass on the parity fixture, through the binary.

use std::collections::BTreeMap;
use std::path::Path;

use tcod_e2e::{shared_dir, tcod};

/// The f32 tensors of a safetensors file (8-byte header length, JSON header, raw data).
fn read_safetensors(path: &Path) -> BTreeMap<String, (Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(path).unwrap();
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + header_len]).unwrap();
    let data = &bytes[8 + header_len..];
    let mut tensors = BTreeMap::new();
    for (name, info) in header.as_object().unwrap() {
        if name == "__metadata__" {
            continue;
        }
        assert_eq!(info["dtype"], "F32", "{name}");
        let shape = info["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect();
        let [start, end] = [0, 1].map(|i| info["data_offsets"][i].as_u64().unwrap() as usize);
        let values = data[start..end]
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        tensors.insert(name.clone(), (shape, values));
    }
    tensors
}

fn stdout_of(args: &[&str]) -> String {
    let output = tcod(args);
    assert!(
        output.status.success(),
        "tcod {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

#[test]
fn summary_reports_parameters_and_macs() {
    let theta: serde_json::Value = serde_json::from_str(&stdout_of(&[
        "model", "summary", "--net", "temporal", "--format", "json",
    ]))
    .unwrap();
    assert_eq!(theta["parameters"], 4_454_049);
    let phi: serde_json::Value = serde_json::from_str(&stdout_of(&[
        "model", "summary", "--net", "spatial", "--size", "512x512", "--format", "json",
    ]))
    .unwrap();
    assert_eq!(phi["parameters"], 4_439_857);
    // The paper's Table 3: Θ 35.04, Φ 37.14 GMACs at 512×512; kernel MACs are within 1 %.
    for (figures, paper) in [(&theta, 35.04e9), (&phi, 37.14e9)] {
        let macs = figures["macs"].as_f64().unwrap();
        assert!((macs / paper - 1.0).abs() < 0.01, "{macs} vs {paper}");
    }
    // A quarter of the pixels, a quarter of the MACs.
    let small: serde_json::Value = serde_json::from_str(&stdout_of(&[
        "model", "summary", "--net", "spatial", "--size", "256x256", "--format", "json",
    ]))
    .unwrap();
    assert_eq!(
        4 * small["macs"].as_u64().unwrap(),
        phi["macs"].as_u64().unwrap()
    );
}

#[test]
fn forward_reproduces_the_reference() {
    let Some(shared) = shared_dir() else {
        eprintln!("note: ../shared not found, skipping");
        return;
    };
    let parity = shared.join("reference/parity");
    if !parity.is_dir() {
        eprintln!("note: {} not found, skipping", parity.display());
        return;
    }
    let out = tempfile::tempdir().unwrap();
    for (net, weights, io, name) in [
        (
            "temporal",
            "temporal_release_layout.pt",
            "temporal_io.safetensors",
            "alpha",
        ),
        (
            "spatial",
            "spatial_release_layout.pt",
            "spatial_io.safetensors",
            "uncertainty",
        ),
    ] {
        let output = out.path().join(format!("{net}.safetensors"));
        stdout_of(&[
            "model",
            "forward",
            "--net",
            net,
            "--weights",
            parity.join(weights).to_str().unwrap(),
            "--input",
            parity.join(io).to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ]);
        let ours = read_safetensors(&output);
        let reference = read_safetensors(&parity.join(io));
        let (shape, values) = &ours[name];
        assert_eq!(shape, &reference[name].0);
        let error = values
            .iter()
            .zip(&reference[name].1)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(error <= 1e-4, "{net}: max abs error {error}");
    }

    // Wrong weights for the net: a clear error, not a result.
    let output = tcod(&[
        "model",
        "forward",
        "--net",
        "temporal",
        "--weights",
        parity.join("spatial_release_layout.pt").to_str().unwrap(),
        "--input",
        parity.join("temporal_io.safetensors").to_str().unwrap(),
        "--output",
        out.path().join("never.safetensors").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("this looks like the spatial network"),
        "{stderr}"
    );
}

#[test]
fn import_release_writes_a_bundle() {
    let Some(shared) = shared_dir() else {
        eprintln!("note: ../shared not found, skipping");
        return;
    };
    let parity = shared.join("reference/parity");
    if !parity.is_dir() {
        return;
    }
    let out = tempfile::tempdir().unwrap();
    let bundle = out.path().join("bundle");
    stdout_of(&[
        "model",
        "import-release",
        "--temporal",
        parity.join("temporal_release_layout.pt").to_str().unwrap(),
        "--spatial",
        parity.join("spatial_release_layout.pt").to_str().unwrap(),
        "--out",
        bundle.to_str().unwrap(),
    ]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(bundle.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["format"], "tcod-bundle/1");
    assert_eq!(manifest["temporal"]["norm"], "layer");
    assert_eq!(manifest["temporal"]["convention"], "paper");
    // The bundle's Θ file, run through `model forward`, still reproduces the reference.
    let output = out.path().join("alpha.safetensors");
    stdout_of(&[
        "model",
        "forward",
        "--net",
        "temporal",
        "--weights",
        bundle.join("temporal.safetensors").to_str().unwrap(),
        "--input",
        parity.join("temporal_io.safetensors").to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    let ours = read_safetensors(&output);
    let reference = read_safetensors(&parity.join("temporal_io.safetensors"));
    let error = ours["alpha"]
        .1
        .iter()
        .zip(&reference["alpha"].1)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(error <= 1e-4, "{error}");
}
