//! Training recipes (docs/method.md §3), read from TOML files under `configs/`.
//!
//! A recipe names the network it trains, the optimiser settings, the crops, the number of
//! epochs and the loss weights. The defaults are the paper's; every field can be overridden in
//! the TOML file, and unknown fields are rejected so a typo never silently falls back to a
//! default.

use burn::optim::decay::WeightDecayConfig;
use burn::optim::AdamConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tcod_fusion::FusionConfig;

use crate::augment::Augmentation;
use crate::samples::SampleSettings;
use crate::sources::config::DataConfig;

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
    /// Where `|d − g|` is taken (Φ sees inverse depth either way).
    #[serde(default)]
    pub space: SpatialLossSpace,
}

impl Default for SpatialLossWeights {
    fn default() -> Self {
        Self {
            lambda_s: 0.03,
            space: SpatialLossSpace::default(),
        }
    }
}

/// The space of Φ's error `|d − g|` (Φ sees inverse depth either way).
///
/// In inverse depth the training scenes' errors (about 0.005 m⁻¹) sit far below
/// `λ_s = 0.03`: the loss is least at `s = 0` everywhere and the ReLU on `s` holds Φ there (the
/// shipped Φ's validation loss is exactly the L1 of its input: a confidence of 1 on every
/// pixel). In metres Φ learns (the shipped recipe's validation loss 0.0310 → 0.0265 over 570
/// steps), but the fusion's prior then accumulates its confidence more slowly and follows the
/// input more: on the held-out sequences of checkpoints/README.md the flicker removed fell
/// from 61.6 % to 37.8 % (RAE 0.0370 → 0.0368). So inverse depth stays the default until the
/// fusion's confidence settings are tuned for a Φ that learns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpatialLossSpace {
    /// The depths as the network sees them (inverse depth when the recipe trains there).
    #[default]
    Inverse,
    /// Metres: the samples' inverse depths converted back for the loss, pixels without a
    /// depth or a ground truth left out.
    Depth,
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
    #[serde(deserialize_with = "height_and_width")]
    pub crop: [usize; 2],
    pub epochs: usize,
    /// A step budget instead of `epochs` (optimiser steps of `batch_size` samples).
    #[serde(default)]
    pub steps: Option<usize>,
    /// Steps between checkpoints (and validations): burn-train's "epoch" is one such round.
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// Steps per line of `log.jsonl` (each line holds the means over its steps).
    #[serde(default = "default_log_every")]
    pub log_every: usize,
    /// Largest frame offset `k` of the reprojected prior (`k ∈ [−max, max] \ {0}`).
    #[serde(default = "default_max_frame_offset")]
    pub max_frame_offset: usize,
    /// Smallest `|k|` (1: every offset but 0).
    #[serde(default = "default_min_frame_offset")]
    pub min_frame_offset: usize,
    /// Seeds the samples (with the epoch and the sample index) and the initial weights.
    #[serde(default)]
    pub seed: u64,
    /// VGG-16 weights for the perceptual loss (torchvision layout, `.pth` or `.safetensors`);
    /// required when `temporal_loss.vgg > 0`.
    #[serde(default)]
    pub vgg_weights: Option<PathBuf>,
    /// Train and take the losses on inverse depth, as the paper does.
    #[serde(default = "default_true")]
    pub inverse_depth: bool,
    #[serde(default)]
    pub temporal_loss: TemporalLossWeights,
    #[serde(default)]
    pub spatial_loss: SpatialLossWeights,
    #[serde(default)]
    pub augmentation: Augmentation,
    #[serde(default)]
    pub data: DataConfig,
    /// The online pipeline's settings: the training prior is rendered with the very splat
    /// settings the pipeline derives from them.
    #[serde(default)]
    pub fusion: FusionConfig,
}

/// `[height, width]` and nothing else: serde's arrays would take the first two of a longer list.
fn height_and_width<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[usize; 2], D::Error> {
    let values = Vec::<usize>::deserialize(d)?;
    match values[..] {
        [height, width] => Ok([height, width]),
        _ => Err(serde::de::Error::custom(format!(
            "crop is [height, width], two numbers; got {} ({values:?})",
            values.len()
        ))),
    }
}

/// The largest values a recipe may give, so that no number sizes an allocation or a loop
/// beyond what any machine can do; the memory these imply is checked against the machine's
/// before the run (see `run::budget`).
pub mod limits {
    pub const BATCH_SIZE: usize = 4096;
    pub const CROP_SIDE: usize = 16384;
    pub const EPOCHS: usize = 1_000_000;
    pub const STEPS: usize = 1_000_000_000;
    pub const FRAME_OFFSET: usize = 1000;
    /// Adam's step is about the learning rate; above 1 every weight jumps by its own size.
    pub const LEARNING_RATE: f64 = 1.0;
}

fn default_max_frame_offset() -> usize {
    7
}

fn default_checkpoint_every() -> usize {
    500
}

fn default_log_every() -> usize {
    1
}

fn default_min_frame_offset() -> usize {
    1
}

fn default_true() -> bool {
    true
}

/// Problems with a recipe file.
#[derive(Debug, thiserror::Error)]
pub enum RecipeError {
    // The causes are part of these messages, so they are not also returned from `source()`.
    #[error("{}: cannot read the recipe: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: not a valid recipe: {error}", path.display())]
    Parse {
        path: PathBuf,
        error: toml::de::Error,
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
            steps: None,
            checkpoint_every: 500,
            log_every: 1,
            max_frame_offset: 7,
            min_frame_offset: 1,
            seed: 0,
            vgg_weights: None,
            inverse_depth: true,
            temporal_loss: TemporalLossWeights::default(),
            spatial_loss: SpatialLossWeights::default(),
            augmentation: Augmentation::default(),
            data: DataConfig::default(),
            fusion: FusionConfig::default(),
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
        let text = tcod_data::formats::read_text_bounded(path, 16 << 20).map_err(|error| {
            RecipeError::Io {
                path: path.to_owned(),
                error,
            }
        })?;
        let recipe: Recipe = toml::from_str(&text).map_err(|error| RecipeError::Parse {
            path: path.to_owned(),
            error,
        })?;
        recipe.validate().map_err(|reason| RecipeError::Invalid {
            path: path.to_owned(),
            reason,
        })?;
        Ok(recipe)
    }

    /// Checks the numbers make sense and stay within [`limits`]; the message says which one
    /// does not.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= limits::LEARNING_RATE)
        {
            return Err(format!(
                "learning_rate must be in (0, {}], got {}",
                limits::LEARNING_RATE,
                self.learning_rate
            ));
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(format!(
                "weight_decay must be ≥ 0, got {}",
                self.weight_decay
            ));
        }
        for (name, value, limit) in [
            ("batch_size", self.batch_size, limits::BATCH_SIZE),
            ("epochs", self.epochs, limits::EPOCHS),
            ("steps", self.steps.unwrap_or(1), limits::STEPS),
            ("checkpoint_every", self.checkpoint_every, limits::STEPS),
            ("log_every", self.log_every, limits::STEPS),
            (
                "max_frame_offset",
                self.max_frame_offset,
                limits::FRAME_OFFSET,
            ),
            (
                "min_frame_offset",
                self.min_frame_offset,
                limits::FRAME_OFFSET,
            ),
        ] {
            if value == 0 || value > limit {
                return Err(format!("{name} must be in 1..={limit}, got {value}"));
            }
        }
        if self.crop.iter().any(|&c| c < 16) {
            return Err(format!(
                "crop {:?} is too small for the U-Nets (needs ≥ 16 px)",
                self.crop
            ));
        }
        if self.crop.iter().any(|&c| c > limits::CROP_SIDE) {
            return Err(format!(
                "crop {:?} is beyond {} px a side",
                self.crop,
                limits::CROP_SIDE
            ));
        }
        if self.min_frame_offset > self.max_frame_offset {
            return Err(format!(
                "the frame offset range is empty: min_frame_offset = {} > max_frame_offset = {}",
                self.min_frame_offset, self.max_frame_offset
            ));
        }
        let w = &self.temporal_loss;
        if self.network == Network::Temporal && [w.l1, w.bce, w.gradient, w.vgg] == [0.0; 4] {
            return Err(
                "temporal_loss: every weight is 0, so the loss is 0 and Θ would not learn; give \
                 l1, bce, gradient or vgg a positive weight"
                    .into(),
            );
        }
        for (name, weight) in [
            ("temporal_loss.l1", self.temporal_loss.l1),
            ("temporal_loss.bce", self.temporal_loss.bce),
            ("temporal_loss.gradient", self.temporal_loss.gradient),
            ("temporal_loss.vgg", self.temporal_loss.vgg),
            ("spatial_loss.lambda_s", self.spatial_loss.lambda_s),
        ] {
            if !(weight.is_finite() && weight >= 0.0) {
                return Err(format!("{name} must be ≥ 0, got {weight}"));
            }
        }
        self.augmentation.validate()?;
        self.data.validate()?;
        self.fusion.validate().map_err(|e| format!("fusion: {e}"))?;
        for source in &self.data.sources {
            source.validate()?;
        }
        Ok(())
    }
}

impl Recipe {
    /// Adam as this recipe trains with it (ε = 1e-8, the recipe's weight decay if any): one
    /// definition for `tcod train` and the step benchmarks.
    pub fn adam(&self) -> AdamConfig {
        let adam = AdamConfig::new().with_epsilon(1e-8);
        if self.weight_decay > 0.0 {
            adam.with_weight_decay(Some(WeightDecayConfig::new(self.weight_decay as f32)))
        } else {
            adam
        }
    }

    /// The sample settings of this recipe (`augment = false` keeps the crops but turns the
    /// photometric, depth-scale and flip augmentations off).
    pub fn sample_settings(&self, augment: bool) -> SampleSettings {
        SampleSettings {
            crop: Some(self.crop),
            frame_offset: [self.min_frame_offset, self.max_frame_offset],
            augment,
            augmentation: self.augmentation.clone(),
            seed: self.seed,
            fusion: self.fusion.clone(),
        }
    }

    /// The VGG-16 weights the perceptual loss needs: `None` when `temporal_loss.vgg` is 0, an
    /// error saying how to provide them when it is above 0 and no file is named (checked before
    /// any training step, since ImageNet weights cannot ship with tcod).
    pub fn vgg_weights_needed(&self) -> Result<Option<&Path>, String> {
        if self.temporal_loss.vgg == 0.0 {
            return Ok(None);
        }
        match &self.vgg_weights {
            Some(path) if path.is_file() => Ok(Some(path)),
            Some(path) => Err(format!(
                "vgg_weights = {:?}: no such file (torchvision's vgg16 `.pth`, or a safetensors \
                 file with its `features.N.weight/bias` keys)",
                path.display().to_string()
            )),
            None => Err(format!(
                "temporal_loss.vgg = {} needs VGG-16 weights: set vgg_weights = \"path/to/vgg16.pth\" \
                 (torchvision's ImageNet checkpoint, e.g. vgg16-397923af.pth) in the recipe, or set \
                 temporal_loss.vgg = 0 to train without the perceptual loss",
                self.temporal_loss.vgg
            )),
        }
    }

    /// The recipe as TOML with every default written out.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a recipe always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sources::config::SyntheticData;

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
    fn the_resolved_recipe_round_trips_through_toml_with_every_default_written() {
        let mut recipe = Recipe::paper_temporal();
        recipe.data.synthetic = Some(SyntheticData::default());
        recipe.vgg_weights = Some(PathBuf::from("vgg16.pth"));
        let text = recipe.to_toml();
        for key in [
            "min_frame_offset",
            "[augmentation]",
            "hue",
            "[data]",
            "[data.synthetic]",
            "[fusion]",
            "prior_supersampling",
        ] {
            assert!(text.contains(key), "{key} missing from:\n{text}");
        }
        let back: Recipe = toml::from_str(&text).unwrap();
        assert_eq!(back, recipe);
    }

    #[test]
    fn an_empty_offset_range_a_zero_crop_and_a_bad_synthetic_preset_name_their_field() {
        let mut recipe = Recipe::paper_temporal();
        recipe.min_frame_offset = 5;
        recipe.max_frame_offset = 3;
        assert!(recipe.validate().unwrap_err().contains("min_frame_offset"));
        let mut recipe = Recipe::paper_temporal();
        recipe.crop = [0, 500];
        assert!(recipe.validate().unwrap_err().contains("crop"));
        let mut recipe = Recipe::paper_temporal();
        recipe.data.synthetic = Some(SyntheticData {
            preset: "everything".into(),
            ..SyntheticData::default()
        });
        assert!(recipe
            .validate()
            .unwrap_err()
            .contains("data.synthetic.preset"));
        let mut recipe = Recipe::paper_temporal();
        recipe.augmentation.brightness = [1.5, 0.5];
        assert!(recipe
            .validate()
            .unwrap_err()
            .contains("augmentation.brightness"));
    }

    #[test]
    fn a_vgg_weight_without_a_file_says_how_to_provide_one() {
        let mut recipe = Recipe::paper_temporal();
        let err = recipe.vgg_weights_needed().unwrap_err();
        assert!(
            err.contains("vgg_weights") && err.contains("temporal_loss.vgg = 0"),
            "{err}"
        );
        recipe.vgg_weights = Some(PathBuf::from("/nonexistent/vgg16.pth"));
        assert!(recipe
            .vgg_weights_needed()
            .unwrap_err()
            .contains("/nonexistent/vgg16.pth"));
        recipe.temporal_loss.vgg = 0.0;
        assert_eq!(recipe.vgg_weights_needed(), Ok(None));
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
