//! What a recipe's `[data]` section says: the native folders, synthetic scenes and data sets
//! to train and validate on, and how the loader reads them. `crate::recipe` holds it, and
//! [`super::open_sources`] opens it; this file imports neither, so the two do not import each
//! other.

use serde::{Deserialize, Serialize};

use super::dataset::SourceConfig;
use crate::samples::PhiInput;

/// Where the training and validation sequences come from (`[data]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataConfig {
    /// Native sequence folders or glob patterns (`datasets/train/*`), relative to the working
    /// directory. Each needs `gt/`.
    pub sequences: Vec<String>,
    /// Whole sequences held out for validation (never frames of a training sequence).
    pub validation_sequences: Vec<String>,
    /// Synthetic scenes rendered on the fly, in addition to (or instead of) `sequences`.
    pub synthetic: Option<SyntheticData>,
    /// Data sets read in their own layouts (`[[data.sources]]`: FlyingThings3D, Sintel,
    /// ScanNet, COLMAP, native and Blender folders), in addition to the above.
    pub sources: Vec<SourceConfig>,
    /// What Φ trains on: `fused` (d_f of a trained Θ, the paper's) or `depth` (d_t).
    pub phi_input: PhiInput,
    /// Loader threads making samples ahead of the training step.
    pub workers: usize,
    /// Decoded (or rendered) frames kept in memory, for all sequences together (about 6 MB a
    /// frame at 960×540, 0.2 MB at 160×128); each frame serves several samples.
    pub cache_frames: usize,
}

/// The largest loader and cache settings and synthetic scenes a recipe may ask for (the memory
/// they imply is checked against the machine's before a run).
pub mod limits {
    pub const WORKERS: usize = 256;
    pub const CACHE_FRAMES: usize = 1_000_000;
    pub const SYNTHETIC_SEQUENCES: usize = 100_000;
    pub const SYNTHETIC_FRAMES: usize = 100_000;
    pub const SYNTHETIC_SIDE: usize = 8192;
}

impl DataConfig {
    /// Checks the loader's numbers and the synthetic scenes; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.workers > limits::WORKERS {
            return Err(format!(
                "data.workers must be at most {}, got {}",
                limits::WORKERS,
                self.workers
            ));
        }
        if self.cache_frames > limits::CACHE_FRAMES {
            return Err(format!(
                "data.cache_frames must be at most {}, got {}",
                limits::CACHE_FRAMES,
                self.cache_frames
            ));
        }
        match &self.synthetic {
            Some(synthetic) => synthetic.validate(),
            None => Ok(()),
        }
    }
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            sequences: Vec::new(),
            validation_sequences: Vec::new(),
            synthetic: None,
            sources: Vec::new(),
            phi_input: PhiInput::Fused,
            workers: 2,
            cache_frames: 64,
        }
    }
}

/// On-the-fly synthetic scenes of `tcod synth` (`[data.synthetic]`): new scenes from a seed,
/// so a user can train without any data set on disk.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyntheticData {
    /// `train` (the default: a seed space disjoint from `eval`'s), `eval` or `quickstart`.
    pub preset: String,
    /// Training sequences.
    pub sequences: usize,
    /// Validation sequences: further scenes of the same preset, never trained on.
    pub validation_sequences: usize,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub seed: u64,
    /// The simulated depth estimator of `d_t`: `stereo` or `mono`.
    pub estimator: String,
}

impl Default for SyntheticData {
    fn default() -> Self {
        Self {
            preset: "train".into(),
            sequences: 8,
            validation_sequences: 1,
            frames: 24,
            width: 320,
            height: 256,
            seed: 0,
            estimator: "stereo".into(),
        }
    }
}

impl SyntheticData {
    /// Checks the preset, the estimator, the frame count and the size.
    pub fn validate(&self) -> Result<(), String> {
        if tcod_data::synth::generate::Preset::from_name(&self.preset).is_none() {
            return Err(format!(
                "data.synthetic.preset must be quickstart, train or eval, got {:?}",
                self.preset
            ));
        }
        if tcod_data::synth::estimator::Estimator::preset(&self.estimator).is_none() {
            return Err(format!(
                "data.synthetic.estimator must be stereo or mono, got {:?}",
                self.estimator
            ));
        }
        if self.frames < 2 || self.frames > limits::SYNTHETIC_FRAMES {
            return Err(format!(
                "data.synthetic.frames must be in 2..={}, got {}",
                limits::SYNTHETIC_FRAMES,
                self.frames
            ));
        }
        for (key, value) in [
            ("sequences", self.sequences),
            ("validation_sequences", self.validation_sequences),
        ] {
            if value > limits::SYNTHETIC_SEQUENCES {
                return Err(format!(
                    "data.synthetic.{key} must be at most {}, got {value}",
                    limits::SYNTHETIC_SEQUENCES
                ));
            }
        }
        let side = 16..=limits::SYNTHETIC_SIDE;
        if !side.contains(&self.width) || !side.contains(&self.height) {
            return Err(format!(
                "data.synthetic.width and height must be in 16..={}, got {}×{}",
                limits::SYNTHETIC_SIDE,
                self.width,
                self.height
            ));
        }
        Ok(())
    }
}
