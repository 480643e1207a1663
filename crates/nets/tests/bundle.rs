//! Model bundles: import, load, and unknown manifest fields survive a round trip.

mod common;

use common::{max_abs_diff, parity_dir, read_io, to_tensor, to_vec};
use tcod_nets::bundle::{BundleManifest, MANIFEST_FILE};
use tcod_nets::{
    AlphaConvention, Device, ModelBundle, NetError, NormKind, Precision, WeightSource,
};

#[test]
fn imported_release_bundle_reproduces_the_reference() {
    let Some(dir) = parity_dir() else { return };
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let manifest = ModelBundle::import_release(
        &dir.join("temporal_release_layout.pt"),
        &dir.join("spatial_release_layout.pt"),
        out.path(),
        Precision::F32,
        &device,
    )
    .unwrap();
    assert_eq!(manifest.temporal.norm, NormKind::Layer);
    assert_eq!(manifest.temporal.convention, AlphaConvention::Paper);
    assert_eq!(
        manifest.spatial.source,
        WeightSource::ReleaseImport {
            files: vec!["spatial_release_layout.pt".into()]
        }
    );

    let (temporal, spatial, loaded) = ModelBundle::load(out.path(), &device).unwrap();
    assert_eq!(loaded, manifest);
    let io = read_io(&dir.join("temporal_io.safetensors"));
    let alpha = temporal.forward(
        to_tensor(&io["obv_depth"], &device),
        to_tensor(&io["obv_rgb"], &device),
        to_tensor(&io["prior_depth"], &device),
        to_tensor(&io["prior_rgb"], &device),
    );
    assert!(max_abs_diff(&to_vec(alpha), &io["alpha"].data) <= 1e-4);
    let io = read_io(&dir.join("spatial_io.safetensors"));
    let s = spatial.forward(to_tensor(&io["input"], &device));
    assert!(max_abs_diff(&to_vec(s), &io["uncertainty"].data) <= 1e-4);
}

#[test]
fn unknown_manifest_fields_round_trip_and_bad_manifests_fail() {
    let device = Device::flex();
    let out = tempfile::tempdir().unwrap();
    let temporal = tcod_nets::TemporalFusionNet::new(NormKind::Layer, &device);
    let spatial = tcod_nets::SpatialFusionNet::new(NormKind::Instance, &device);
    let train = || WeightSource::TcodTrain { checkpoint: None };
    let mut manifest = BundleManifest::new(
        tcod_nets::NetEntry::new(
            "temporal.safetensors",
            NormKind::Layer,
            train(),
            Precision::F32,
        ),
        tcod_nets::NetEntry::new(
            "spatial.safetensors",
            NormKind::Instance,
            train(),
            Precision::F16,
        ),
    );
    manifest.extra.insert(
        "fusion".into(),
        serde_json::json!({"max_confidence": 5.0, "median_filter": true}),
    );
    ModelBundle::write(out.path(), &temporal, &spatial, &manifest).unwrap();
    let (_, spatial_loaded, loaded) = ModelBundle::load(out.path(), &device).unwrap();
    assert_eq!(loaded, manifest);
    assert_eq!(spatial_loaded.norm(), NormKind::Instance);

    // A manifest of another format is refused, naming the manifest.
    let path = out.path().join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("tcod-bundle/1", "tcod-bundle/9")).unwrap();
    let error = ModelBundle::load(out.path(), &device).unwrap_err();
    assert!(matches!(error, NetError::Manifest { .. }), "{error}");
    assert!(error.to_string().contains("manifest.json"), "{error}");

    // A manifest whose norm disagrees with the weights file is refused.
    std::fs::write(
        &path,
        text.replace("\"norm\": \"instance\"", "\"norm\": \"layer\""),
    )
    .unwrap();
    let error = ModelBundle::load(out.path(), &device).unwrap_err();
    assert!(matches!(error, NetError::Manifest { .. }), "{error}");

    // Writing a net under a manifest that says another norm is refused.
    manifest.spatial.norm = NormKind::Layer;
    assert!(ModelBundle::write(out.path(), &temporal, &spatial, &manifest).is_err());
}
