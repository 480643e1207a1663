//! Model bundles: the pair of networks inference loads, with a manifest saying what they are.
//!
//! ```text
//! DIR/manifest.json          {"format": "tcod-bundle/1", "temporal": {...}, "spatial": {...}}
//! DIR/temporal.safetensors   Θ, release key names
//! DIR/spatial.safetensors    Φ, release key names
//! ```
//! Each net's entry names its file, its norm, its α convention, where the weights came from
//! and their precision. Fields the manifest does not know (another crate's `fusion` settings,
//! say) are kept and written back unchanged.

use std::fs;
use std::path::{Path, PathBuf};

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::NetError;
use crate::kind::NetKind;
use crate::layers::NormKind;
use crate::spatial::SpatialFusionNet;
use crate::temporal::TemporalFusionNet;
use crate::weights::{
    load_checkpoint, read_checkpoint, save_safetensors, AlphaConvention, CheckpointInfo,
    FusionNetWeights, Precision, SafetensorsOptions, META_CONVENTION, META_NORM,
};

/// The `format` string of the manifests this version writes and reads.
pub const BUNDLE_FORMAT: &str = "tcod-bundle/1";
/// The manifest's file name inside a bundle directory.
pub const MANIFEST_FILE: &str = "manifest.json";
/// Default file name of Θ's weights inside a bundle.
pub const TEMPORAL_FILE: &str = "temporal.safetensors";
/// Default file name of Φ's weights inside a bundle.
pub const SPATIAL_FILE: &str = "spatial.safetensors";

/// Where a network's weights came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum WeightSource {
    /// Imported from the authors' released checkpoints.
    ReleaseImport {
        /// File names of the imported checkpoints.
        files: Vec<String>,
    },
    /// Trained by tcod.
    TcodTrain {
        /// The checkpoint or run the weights were exported from, when known.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        checkpoint: Option<String>,
    },
}

/// One network of a bundle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetEntry {
    /// File name relative to the bundle directory.
    pub file: String,
    /// The U-Net normalisation the weights were trained with.
    pub norm: NormKind,
    /// What Θ's output means in the stored weights (tcod writes `paper`).
    pub convention: AlphaConvention,
    /// Where the weights came from.
    pub source: WeightSource,
    /// Element type of the stored weights.
    pub precision: Precision,
    /// Fields this version does not know, kept as they were.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl NetEntry {
    /// An entry for `file` in the paper's α convention, with no extra fields.
    pub fn new(file: &str, norm: NormKind, source: WeightSource, precision: Precision) -> Self {
        Self {
            file: file.to_string(),
            norm,
            convention: AlphaConvention::Paper,
            source,
            precision,
            extra: serde_json::Map::new(),
        }
    }
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleManifest {
    /// The manifest's format tag; this version reads only [`BUNDLE_FORMAT`].
    pub format: String,
    /// The entry of the temporal fusion network Θ.
    pub temporal: NetEntry,
    /// The entry of the spatial fusion network Φ.
    pub spatial: NetEntry,
    /// Fields this version does not know (e.g. a `fusion` configuration), kept as they were.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// The most bytes a manifest may have (a real one holds about a kilobyte).
pub const MAX_MANIFEST_BYTES: u64 = 16 << 20;

impl BundleManifest {
    /// A manifest of the current [`BUNDLE_FORMAT`] for the two entries, with no extra fields.
    pub fn new(temporal: NetEntry, spatial: NetEntry) -> Self {
        Self {
            format: BUNDLE_FORMAT.to_string(),
            temporal,
            spatial,
            extra: serde_json::Map::new(),
        }
    }

    /// Reads and checks `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Self, NetError> {
        let path = dir.join(MANIFEST_FILE);
        let text = tcod_data::formats::read_text_bounded(&path, MAX_MANIFEST_BYTES)
            .map_err(|e| NetError::io(&path, e))?;
        let manifest: BundleManifest =
            serde_json::from_str(&text).map_err(|e| NetError::Manifest {
                path: path.clone(),
                message: e.to_string(),
            })?;
        if manifest.format != BUNDLE_FORMAT {
            return Err(NetError::Manifest {
                path,
                message: format!("format `{}` is not `{BUNDLE_FORMAT}`", manifest.format),
            });
        }
        Ok(manifest)
    }

    /// Writes `DIR/manifest.json` (pretty-printed).
    pub fn write(&self, dir: &Path) -> Result<(), NetError> {
        let path = dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(self).map_err(|e| NetError::Manifest {
            path: path.clone(),
            message: e.to_string(),
        })?;
        fs::write(&path, text + "\n").map_err(|e| NetError::io(&path, e))
    }

    /// The entry of one network.
    pub fn entry(&self, net: NetKind) -> &NetEntry {
        match net {
            NetKind::Temporal => &self.temporal,
            NetKind::Spatial => &self.spatial,
        }
    }
}

/// Reading and writing bundle directories.
pub struct ModelBundle;

impl ModelBundle {
    /// Loads both networks of the bundle in `dir` onto `device`.
    pub fn load(
        dir: impl AsRef<Path>,
        device: &Device,
    ) -> Result<(TemporalFusionNet, SpatialFusionNet, BundleManifest), NetError> {
        let dir = dir.as_ref();
        let manifest = BundleManifest::read(dir)?;
        let temporal = load_entry::<TemporalFusionNet>(dir, &manifest.temporal, device)?;
        let spatial = load_entry::<SpatialFusionNet>(dir, &manifest.spatial, device)?;
        Ok((temporal, spatial, manifest))
    }

    /// Writes both networks and the manifest into `dir` (created if needed). The files, their
    /// precision and convention are the ones the manifest names; the norms must agree.
    pub fn write(
        dir: impl AsRef<Path>,
        temporal: &TemporalFusionNet,
        spatial: &SpatialFusionNet,
        manifest: &BundleManifest,
    ) -> Result<(), NetError> {
        let dir = dir.as_ref();
        fs::create_dir_all(dir).map_err(|e| NetError::io(dir, e))?;
        write_entry(dir, temporal, &manifest.temporal)?;
        write_entry(dir, spatial, &manifest.spatial)?;
        manifest.write(dir)
    }

    /// Imports the authors' two release checkpoints into a bundle in `out_dir`.
    pub fn import_release(
        temporal_pt: &Path,
        spatial_pt: &Path,
        out_dir: &Path,
        precision: Precision,
        device: &Device,
    ) -> Result<BundleManifest, NetError> {
        let temporal = TemporalFusionNet::load(temporal_pt, device)?;
        let spatial = SpatialFusionNet::load(spatial_pt, device)?;
        let source = |path: &Path| WeightSource::ReleaseImport {
            files: vec![file_name(path)],
        };
        let manifest = BundleManifest::new(
            NetEntry::new(
                TEMPORAL_FILE,
                temporal.norm(),
                source(temporal_pt),
                precision,
            ),
            NetEntry::new(SPATIAL_FILE, spatial.norm(), source(spatial_pt), precision),
        );
        Self::write(out_dir, &temporal, &spatial, &manifest)?;
        Ok(manifest)
    }
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|name| name.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

fn entry_path(dir: &Path, entry: &NetEntry) -> Result<PathBuf, NetError> {
    // Keep bundles self-contained: a file name, not a path that leaves the directory.
    let file = Path::new(&entry.file);
    if entry.file.is_empty() || file.is_absolute() || file.components().count() != 1 {
        return Err(NetError::Manifest {
            path: dir.join(MANIFEST_FILE),
            message: format!("`{}` is not a file name inside the bundle", entry.file),
        });
    }
    Ok(dir.join(file))
}

fn load_entry<N: FusionNetWeights>(
    dir: &Path,
    entry: &NetEntry,
    device: &Device,
) -> Result<N, NetError> {
    let path = entry_path(dir, entry)?;
    let checkpoint = read_checkpoint(&path)?;
    // The manifest is authoritative; a file whose own metadata disagrees is a broken bundle.
    let disagrees = |key: &str, value: &str| {
        checkpoint
            .metadata
            .get(key)
            .is_some_and(|stored| stored != value)
    };
    if disagrees(META_NORM, entry.norm.name())
        || (N::KIND == NetKind::Temporal && disagrees(META_CONVENTION, entry.convention.name()))
    {
        return Err(NetError::Manifest {
            path: dir.join(MANIFEST_FILE),
            message: format!(
                "the {} entry says norm `{}`, convention `{}`, but {} says otherwise",
                N::KIND,
                entry.norm.name(),
                entry.convention.name(),
                entry.file
            ),
        });
    }
    let info = CheckpointInfo {
        norm: entry.norm,
        convention: entry.convention,
    };
    load_checkpoint(checkpoint, info, &path, device)
}

fn write_entry<N: FusionNetWeights>(dir: &Path, net: &N, entry: &NetEntry) -> Result<(), NetError> {
    let path = entry_path(dir, entry)?;
    if net.norm_kind() != entry.norm {
        return Err(NetError::Manifest {
            path: dir.join(MANIFEST_FILE),
            message: format!(
                "the {} entry says norm `{}` but the network uses `{}`",
                N::KIND,
                entry.norm.name(),
                net.norm_kind().name()
            ),
        });
    }
    save_safetensors(
        net,
        &path,
        SafetensorsOptions {
            precision: entry.precision,
            convention: entry.convention,
        },
    )
}
