//! Bad checkpoints give clear, typed errors that name the file.

mod common;

use std::path::{Path, PathBuf};

use common::parity_dir;
use tcod_nets::weights::SafetensorsOptions;
use tcod_nets::FusionNetWeights;
use tcod_nets::{Device, NetError, NetKind, NormKind, SpatialFusionNet, TemporalFusionNet};

/// Rewrites a safetensors file through `edit` (a list of name, shape, f32 data).
fn rewrite_safetensors(
    source: &Path,
    target: &Path,
    edit: impl FnOnce(&mut Vec<(String, Vec<usize>, Vec<u8>)>),
) {
    let bytes = std::fs::read(source).unwrap();
    let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut tensors: Vec<(String, Vec<usize>, Vec<u8>)> = file
        .tensors()
        .into_iter()
        .map(|(name, view)| (name, view.shape().to_vec(), view.data().to_vec()))
        .collect();
    edit(&mut tensors);
    let views: Vec<_> = tensors
        .iter()
        .map(|(name, shape, data)| {
            (
                name.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape.clone(), data)
                    .unwrap(),
            )
        })
        .collect();
    std::fs::write(target, safetensors::serialize(views, &None).unwrap()).unwrap();
}

fn temporal_safetensors(dir: &Path) -> PathBuf {
    let path = dir.join("theta.safetensors");
    TemporalFusionNet::new(NormKind::Layer, &Device::flex())
        .save_safetensors(&path, SafetensorsOptions::default())
        .unwrap();
    path
}

#[test]
fn wrong_network_is_named() {
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    // Φ's weights given to Θ, through safetensors (always available) and the release .pt.
    let phi = out.path().join("phi.safetensors");
    SpatialFusionNet::new(NormKind::Layer, &device)
        .save_safetensors(&phi, SafetensorsOptions::default())
        .unwrap();
    let error = TemporalFusionNet::load(&phi, &device).unwrap_err();
    assert!(
        matches!(
            error,
            NetError::WrongNet {
                expected: NetKind::Temporal,
                found: NetKind::Spatial,
                ..
            }
        ),
        "{error}"
    );
    assert!(
        error
            .to_string()
            .contains("this looks like the spatial network"),
        "{error}"
    );

    let theta = temporal_safetensors(out.path());
    let error = SpatialFusionNet::load(&theta, &device).unwrap_err();
    assert!(
        error
            .to_string()
            .contains("this looks like the temporal network"),
        "{error}"
    );

    if let Some(dir) = parity_dir() {
        let pt = dir.join("spatial_release_layout.pt");
        let error = TemporalFusionNet::load(&pt, &device).unwrap_err();
        assert!(matches!(error, NetError::WrongNet { .. }), "{error}");
        assert!(
            error.to_string().contains("spatial_release_layout.pt"),
            "{error}"
        );
    }
}

#[test]
fn missing_unexpected_and_misshapen_keys() {
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let source = temporal_safetensors(out.path());

    let missing = out.path().join("missing.safetensors");
    rewrite_safetensors(&source, &missing, |tensors| {
        tensors.retain(|(name, _, _)| name != "process.process.pre.5.weight")
    });
    match TemporalFusionNet::load(&missing, &device).unwrap_err() {
        NetError::MissingKey { key, path, .. } => {
            assert_eq!(key, "process.process.pre.5.weight");
            assert_eq!(path, missing);
        }
        other => panic!("expected MissingKey, got {other}"),
    }

    let unexpected = out.path().join("unexpected.safetensors");
    rewrite_safetensors(&source, &unexpected, |tensors| {
        tensors.push(("pre.9.weight".into(), vec![2], vec![0; 8]))
    });
    match TemporalFusionNet::load(&unexpected, &device).unwrap_err() {
        NetError::UnexpectedKey { key, .. } => assert_eq!(key, "pre.9.weight"),
        other => panic!("expected UnexpectedKey, got {other}"),
    }

    let misshapen = out.path().join("misshapen.safetensors");
    rewrite_safetensors(&source, &misshapen, |tensors| {
        let entry = tensors
            .iter_mut()
            .find(|(name, _, _)| name == "post.1.bias")
            .unwrap();
        entry.1 = vec![12];
        entry.2.truncate(12 * 4);
    });
    match TemporalFusionNet::load(&misshapen, &device).unwrap_err() {
        NetError::ShapeMismatch {
            key,
            expected,
            found,
            ..
        } => {
            assert_eq!(key, "post.1.bias");
            assert_eq!((expected, found), (vec![24], vec![12]));
        }
        other => panic!("expected ShapeMismatch, got {other}"),
    }

    // DataParallel's `module.` prefix is accepted.
    let prefixed = out.path().join("prefixed.safetensors");
    rewrite_safetensors(&source, &prefixed, |tensors| {
        for (name, _, _) in tensors.iter_mut() {
            name.insert_str(0, "module.");
        }
    });
    assert!(TemporalFusionNet::load(&prefixed, &device).is_ok());
}

#[test]
fn truncated_and_corrupted_files_name_the_file() {
    let Some(dir) = parity_dir() else { return };
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let original = std::fs::read(dir.join("temporal_release_layout.pt")).unwrap();

    let truncated = out.path().join("truncated.pt");
    std::fs::write(&truncated, &original[..original.len() / 2]).unwrap();
    let error = TemporalFusionNet::load(&truncated, &device).unwrap_err();
    assert!(matches!(error, NetError::Format { .. }), "{error}");
    assert!(error.to_string().contains("truncated.pt"), "{error}");

    // Flip bytes inside the stored weights: the zip checksums catch it.
    let corrupted = out.path().join("corrupted.pt");
    let mut bytes = original.clone();
    let middle = bytes.len() / 2;
    for byte in &mut bytes[middle..middle + 64] {
        *byte ^= 0x5a;
    }
    std::fs::write(&corrupted, &bytes).unwrap();
    let error = TemporalFusionNet::load(&corrupted, &device).unwrap_err();
    assert!(matches!(error, NetError::Format { .. }), "{error}");
    assert!(error.to_string().contains("corrupted.pt"), "{error}");

    let truncated = out.path().join("truncated.safetensors");
    let source = temporal_safetensors(out.path());
    let bytes = std::fs::read(source).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() - 100]).unwrap();
    let error = TemporalFusionNet::load(&truncated, &device).unwrap_err();
    assert!(matches!(error, NetError::Format { .. }), "{error}");
    assert!(
        error.to_string().contains("truncated.safetensors"),
        "{error}"
    );
}

#[test]
fn files_of_no_known_format_are_refused() {
    let out = tempfile::tempdir().unwrap();
    let path = out.path().join("notes.txt");
    std::fs::write(&path, "not weights").unwrap();
    let error = SpatialFusionNet::load(&path, &Device::flex()).unwrap_err();
    assert!(matches!(error, NetError::Format { .. }), "{error}");
    let error = SpatialFusionNet::load(out.path().join("absent.pt"), &Device::flex()).unwrap_err();
    assert!(matches!(error, NetError::Io { .. }), "{error}");
}
