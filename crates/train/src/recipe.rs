//! Training recipes (SPEC §3), read from TOML files under `configs/`.
//!
//! A recipe names the network it trains, the optimiser settings, the crops, the number of
//! epochs and the loss weights. The defaults are the paper's; every field can be overridden in
//! the TOML file, and unknown fields are rejected so a typo never silently falls back to a
//! default.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which network a recipe trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Network {
    Temporal,
    Spatial,
}

/// Pre-training (FlyingThings-like data) or fine-tuning (Blender renders).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    Pretrain,
    FineTune,
}

/// Weights of the temporal loss `L_Θ = l1·‖d_f − g‖₁ + bce·BCE + gradient·L_G + vgg·VGG`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemporalLossWeights {
    pub l1: f64,
    pub bce: f64,
    pub gradient: f64,
    pub vgg: f64,
}

impl Default for TemporalLossWeights {
    fn default() -> Self {
        Self {
            l1: 10.0,
            bce: 0.1,
            gradient: 0.05,
            vgg: 0.05,
        }
    }
}

/// The aleatoric loss of Φ: `mean(exp(−s)·|d − g| + λ_s·s)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpatialLossWeights {
    pub lambda_s: f64,
}

impl Default for SpatialLossWeights {
    fn default() -> Self {
        Self { lambda_s: 0.03 }
    }
}

/// Data augmentation of supplement A4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Augmentation {
    /// Random hue, saturation, brightness and contrast of the RGB.
    pub colour_jitter: bool,
    /// Camera shot noise on the RGB.
    pub shot_noise: bool,
    /// Range of the random scale applied to every depth input of a sample.
    pub depth_scale: [f64; 2],
}

impl Default for Augmentation {
    fn default() -> Self {
        Self {
            colour_jitter: true,
            shot_noise: true,
            depth_scale: [0.2, 2.0],
        }
    }
}

/// One training recipe.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub network: Network,
    pub stage: Stage,
    pub learning_rate: f64,
    #[serde(default)]
    pub weight_decay: f64,
    pub batch_size: usize,
    /// Random crops, `[height, width]`.
    pub crop: [usize; 2],
    pub epochs: usize,
    /// Largest frame offset `k` of the reprojected prior (`k ∈ [−max, max] \ {0}`).
    #[serde(default = "default_max_frame_offset")]
    pub max_frame_offset: usize,
    /// Train and take the losses on inverse depth, as the paper does.
    #[serde(default = "default_true")]
    pub inverse_depth: bool,
    #[serde(default)]
    pub temporal_loss: TemporalLossWeights,
    #[serde(default)]
    pub spatial_loss: SpatialLossWeights,
    #[serde(default)]
    pub augmentation: Augmentation,
}

fn default_max_frame_offset() -> usize {
    7
}

fn default_true() -> bool {
    true
}

/// Problems with a recipe file.
#[derive(Debug, thiserror::Error)]
pub enum RecipeError {
    #[error("{path}: cannot read the recipe: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a valid recipe: {source}")]
    Parse {
        path: PathBuf,
        source: toml::de::Error,
    },
    #[error("{path}: {reason}")]
    Invalid { path: PathBuf, reason: String },
}

impl Recipe {
    /// The paper's pre-training recipe of Θ: Adam, lr 5e-4, weight decay 1e-4, batch 18,
    /// 500×500 crops, 5 epochs.
    pub fn paper_temporal() -> Self {
        Self {
            network: Network::Temporal,
            stage: Stage::Pretrain,
            learning_rate: 5e-4,
            weight_decay: 1e-4,
            batch_size: 18,
            crop: [500, 500],
            epochs: 5,
            max_frame_offset: 7,
            inverse_depth: true,
            temporal_loss: TemporalLossWeights::default(),
            spatial_loss: SpatialLossWeights::default(),
            augmentation: Augmentation::default(),
        }
    }

    /// The paper's recipe of Φ: lr 1e-4, the same batch and crops as Θ.
    pub fn paper_spatial() -> Self {
        Self {
            network: Network::Spatial,
            learning_rate: 1e-4,
            ..Self::paper_temporal()
        }
    }

    /// Fine-tuning of either network on the Blender renders: 320×320 crops, lr 1e-6, 14 epochs.
    pub fn paper_fine_tune(network: Network) -> Self {
        let base = match network {
            Network::Temporal => Self::paper_temporal(),
            Network::Spatial => Self::paper_spatial(),
        };
        Self {
            stage: Stage::FineTune,
            learning_rate: 1e-6,
            crop: [320, 320],
            epochs: 14,
            ..base
        }
    }

    /// Reads and validates a recipe from a TOML file.
    pub fn load(path: &Path) -> Result<Self, RecipeError> {
        let text = std::fs::read_to_string(path).map_err(|source| RecipeError::Io {
            path: path.to_owned(),
            source,
        })?;
        let recipe: Recipe = toml::from_str(&text).map_err(|source| RecipeError::Parse {
            path: path.to_owned(),
            source,
        })?;
        recipe.validate().map_err(|reason| RecipeError::Invalid {
            path: path.to_owned(),
            reason,
        })?;
        Ok(recipe)
    }

    /// Checks the numbers make sense; the message says which one does not.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(format!(
                "learning_rate must be positive, got {}",
                self.learning_rate
            ));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(format!(
                "weight_decay must be ≥ 0, got {}",
                self.weight_decay
            ));
        }
        if self.batch_size == 0 || self.epochs == 0 {
            return Err("batch_size and epochs must be at least 1".into());
        }
        if self.crop.iter().any(|&c| c < 16) {
            return Err(format!(
                "crop {:?} is too small for the U-Nets (needs ≥ 16 px)",
                self.crop
            ));
        }
        if self.max_frame_offset == 0 {
            return Err("max_frame_offset must be at least 1".into());
        }
        let [low, high] = self.augmentation.depth_scale;
        if !(low > 0.0 && low <= high && high.is_finite()) {
            return Err(format!(
                "augmentation.depth_scale must be 0 < low ≤ high, got {:?}",
                [low, high]
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn configs_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
    }

    #[test]
    fn shipped_recipes_are_the_papers() {
        let dir = configs_dir();
        assert_eq!(
            Recipe::load(&dir.join("temporal.toml")).unwrap(),
            Recipe::paper_temporal()
        );
        assert_eq!(
            Recipe::load(&dir.join("spatial.toml")).unwrap(),
            Recipe::paper_spatial()
        );
        assert_eq!(
            Recipe::load(&dir.join("temporal-finetune.toml")).unwrap(),
            Recipe::paper_fine_tune(Network::Temporal)
        );
        assert_eq!(
            Recipe::load(&dir.join("spatial-finetune.toml")).unwrap(),
            Recipe::paper_fine_tune(Network::Spatial)
        );
    }

    #[test]
    fn typos_and_bad_numbers_are_rejected_with_the_file_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.toml");
        let base = std::fs::read_to_string(configs_dir().join("temporal.toml")).unwrap();
        std::fs::write(&path, format!("{base}\nlearnig_rate = 1.0\n")).unwrap();
        let err = Recipe::load(&path).unwrap_err();
        assert!(matches!(err, RecipeError::Parse { .. }));
        assert!(err.to_string().contains("bad.toml") && err.to_string().contains("learnig_rate"));

        std::fs::write(
            &path,
            base.replace("learning_rate = 5e-4", "learning_rate = -1.0"),
        )
        .unwrap();
        let err = Recipe::load(&path).unwrap_err();
        assert!(matches!(err, RecipeError::Invalid { .. }), "{err}");
        assert!(err.to_string().contains("learning_rate"));
    }
}
