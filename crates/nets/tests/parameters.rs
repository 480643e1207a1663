//! The networks have exactly the release's parameters, and the key table covers every tensor.

use std::collections::BTreeMap;
use std::path::Path;

use tcod_nets::spatial::SPATIAL_PARAMETERS;
use tcod_nets::temporal::TEMPORAL_PARAMETERS;
use tcod_nets::weights::{key_table, module_shapes, KeyRole};
use tcod_nets::{Device, NetKind, NormKind, SpatialFusionNet, TemporalFusionNet};

#[test]
fn parameter_counts_are_exact_for_both_norms() {
    let device = Device::flex();
    for norm in [NormKind::Layer, NormKind::Instance] {
        assert_eq!(
            TemporalFusionNet::new(norm, &device).parameter_count(),
            TEMPORAL_PARAMETERS
        );
        assert_eq!(
            SpatialFusionNet::new(norm, &device).parameter_count(),
            SPATIAL_PARAMETERS
        );
    }
    assert_eq!(TEMPORAL_PARAMETERS, 4_454_049);
    assert_eq!(SPATIAL_PARAMETERS, 4_439_857);
}

/// Every module tensor has exactly one release key and vice versa.
fn check_table_covers(net: NetKind, shapes: BTreeMap<String, Vec<usize>>) {
    let table = key_table(net);
    let mapped: Vec<&str> = table
        .iter()
        .filter(|e| e.role != KeyRole::Ignored)
        .map(|e| e.module.as_str())
        .collect();
    let mut sorted = mapped.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), mapped.len(), "a module path is mapped twice");
    let module: Vec<&str> = shapes.keys().map(String::as_str).collect();
    assert_eq!(sorted, module, "{net}: key table and module disagree");
}

#[test]
fn key_tables_cover_every_module_tensor() {
    let device = Device::flex();
    check_table_covers(
        NetKind::Temporal,
        module_shapes(&TemporalFusionNet::new(NormKind::Layer, &device)),
    );
    check_table_covers(
        NetKind::Spatial,
        module_shapes(&SpatialFusionNet::new(NormKind::Layer, &device)),
    );
}

/// Against `state_dict_keys.json`: same keys, and the module shape of every key is the
/// release's shape.
#[test]
fn key_tables_match_the_release_state_dicts() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/parity/state_dict_keys.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        eprintln!("note: {} not found, skipping", path.display());
        return;
    };
    let release: BTreeMap<String, BTreeMap<String, Vec<usize>>> =
        serde_json::from_str(&text).unwrap();
    let device = Device::flex();
    for net in [NetKind::Temporal, NetKind::Spatial] {
        let shapes = match net {
            NetKind::Temporal => module_shapes(&TemporalFusionNet::new(NormKind::Layer, &device)),
            NetKind::Spatial => module_shapes(&SpatialFusionNet::new(NormKind::Layer, &device)),
        };
        let keys = &release[net.name()];
        let table = key_table(net);
        assert_eq!(table.len(), keys.len(), "{net}: key count");
        for entry in table {
            let shape = keys
                .get(&entry.release)
                .unwrap_or_else(|| panic!("{net}: release has no `{}`", entry.release));
            if entry.role != KeyRole::Ignored {
                assert_eq!(&shapes[&entry.module], shape, "{net}: `{}`", entry.release);
            }
        }
    }
}
