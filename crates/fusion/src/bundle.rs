//! Inference bundles with their fusion settings: the networks crate's model bundle
//! (`manifest.json` + two safetensors) plus the [`FusionConfig`] the pipeline runs with.
//!
//! The settings live in the manifest under `"fusion"` (the manifest keeps fields it does not
//! know), or in a `fusion.toml` beside it (handy for bundles imported from the release, whose
//! manifest has none). A bundle with neither runs with the defaults; one with both is refused,
//! since it is not clear which one is meant.

use crate::config::{ConfigError, FusionConfig};
use std::path::{Path, PathBuf};
use tcod_nets::{
    BundleManifest, Device, ModelBundle, NetError, SpatialFusionNet, TemporalFusionNet,
};

/// The manifest key of the fusion settings.
pub const MANIFEST_FUSION_KEY: &str = "fusion";
/// The optional settings file beside the manifest.
/// The optional settings file of a bundle, beside its manifest.
pub const FUSION_FILE: &str = "fusion.toml";

/// Why a bundle could not be used.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// A network or the manifest could not be loaded.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The fusion settings are unusable.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The manifest's `fusion` table does not parse as [`FusionConfig`].
    #[error("{}: the `fusion` settings of the manifest are not a valid FusionConfig: {message}", path.display())]
    ManifestConfig {
        /// The manifest.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// Settings in both places: which to use would be a guess.
    #[error("{} holds fusion settings in manifest.json and in fusion.toml; keep one", dir.display())]
    TwoConfigs {
        /// The bundle.
        dir: PathBuf,
    },
}

/// Where a bundle's fusion settings came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ConfigSource {
    /// The `fusion` table of `manifest.json`.
    Manifest,
    /// A `fusion.toml` (or the file given instead).
    File(PathBuf),
    /// Neither: the release's defaults.
    Defaults,
}

/// A loaded bundle, ready for an [`crate::OnlineFuser`].
pub struct LoadedBundle {
    /// Θ, on the device it was loaded to.
    pub temporal: TemporalFusionNet,
    /// Φ, on the same device.
    pub spatial: SpatialFusionNet,
    /// The bundle's `manifest.json` as read.
    pub manifest: BundleManifest,
    /// The fusion settings to use.
    pub config: FusionConfig,
    /// Where [`LoadedBundle::config`] came from.
    pub config_source: ConfigSource,
}

/// Loads both networks of the bundle in `dir` onto `device`, with its fusion settings.
pub fn load_bundle(dir: &Path, device: &Device) -> Result<LoadedBundle, BundleError> {
    let (temporal, spatial, manifest) = ModelBundle::load(dir, device)?;
    let (config, config_source) = bundle_config(dir, &manifest)?;
    Ok(LoadedBundle {
        temporal,
        spatial,
        manifest,
        config,
        config_source,
    })
}

/// The fusion settings a bundle carries (validated).
pub fn bundle_config(
    dir: &Path,
    manifest: &BundleManifest,
) -> Result<(FusionConfig, ConfigSource), BundleError> {
    let file = dir.join(FUSION_FILE);
    match (manifest.extra.get(MANIFEST_FUSION_KEY), file.is_file()) {
        (Some(_), true) => Err(BundleError::TwoConfigs {
            dir: dir.to_path_buf(),
        }),
        (Some(value), false) => {
            let path = dir.join(tcod_nets::bundle::MANIFEST_FILE);
            let config: FusionConfig = serde_json::from_value(value.clone()).map_err(|error| {
                BundleError::ManifestConfig {
                    path: path.clone(),
                    message: error.to_string(),
                }
            })?;
            config.validate()?;
            Ok((config, ConfigSource::Manifest))
        }
        (None, true) => Ok((FusionConfig::load(&file)?, ConfigSource::File(file))),
        (None, false) => Ok((FusionConfig::default(), ConfigSource::Defaults)),
    }
}

/// Stores `config` in the manifest (replacing any earlier settings).
pub fn set_manifest_config(manifest: &mut BundleManifest, config: &FusionConfig) {
    let value = serde_json::to_value(config).expect("FusionConfig serialises to JSON");
    manifest
        .extra
        .insert(MANIFEST_FUSION_KEY.to_string(), value);
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_nets::{NetEntry, NormKind, Precision, WeightSource};

    fn manifest() -> BundleManifest {
        let source = WeightSource::TcodTrain { checkpoint: None };
        BundleManifest::new(
            NetEntry::new(
                "temporal.safetensors",
                NormKind::Layer,
                source.clone(),
                Precision::F32,
            ),
            NetEntry::new(
                "spatial.safetensors",
                NormKind::Instance,
                source,
                Precision::F32,
            ),
        )
    }

    #[test]
    fn settings_come_from_the_manifest_the_file_or_the_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = manifest();
        assert_eq!(
            bundle_config(dir.path(), &m).unwrap(),
            (FusionConfig::default(), ConfigSource::Defaults)
        );

        let custom = FusionConfig {
            no_global_pc: true,
            max_confidence: 7.0,
            ..FusionConfig::default()
        };
        set_manifest_config(&mut m, &custom);
        // Through the manifest's JSON text, as a bundle on disk would be read.
        m.write(dir.path()).unwrap();
        let read = BundleManifest::read(dir.path()).unwrap();
        assert_eq!(
            bundle_config(dir.path(), &read).unwrap(),
            (custom.clone(), ConfigSource::Manifest)
        );

        std::fs::write(dir.path().join(FUSION_FILE), "z_near = 0.2\n").unwrap();
        assert!(matches!(
            bundle_config(dir.path(), &read),
            Err(BundleError::TwoConfigs { .. })
        ));
        let (config, source) = bundle_config(dir.path(), &manifest()).unwrap();
        assert_eq!(config.z_near, 0.2);
        assert!(matches!(source, ConfigSource::File(_)));

        let mut broken = manifest();
        broken.extra.insert(
            MANIFEST_FUSION_KEY.into(),
            serde_json::json!({"z_near": "near"}),
        );
        std::fs::remove_file(dir.path().join(FUSION_FILE)).unwrap();
        assert!(matches!(
            bundle_config(dir.path(), &broken),
            Err(BundleError::ManifestConfig { .. })
        ));
    }
}
