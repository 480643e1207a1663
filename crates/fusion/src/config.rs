//! Every tunable of the online pipeline, with the values of the authors' release as defaults
//! (docs/method.md §1). Serialised as TOML (`fusion.toml`) or inside a model bundle's manifest.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tcod_geometry::alignment::TiledAlignmentConfig;

/// The fusion pipeline's settings. Missing fields take their default, so a TOML file may set
/// only what it changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// 3×3 median outlier filter of the rendered prior (release: on).
    pub median_outlier_filter: bool,
    /// Pixels whose prior depth differs from the median of their neighbourhood by more than
    /// this (metres) take the median depth and colour. Release: 5e-2.
    pub median_outlier_threshold: f32,
    /// `max_w`: point confidences ρ are clamped to this after every update. Release: 5.
    pub max_confidence: f32,
    /// After the first frame, points whose *normalised* confidence ρ/max_w is below this are
    /// left out of the prior render. Release: 0.15/5 = 0.03.
    pub min_prior_confidence: f32,
    /// How `w_p` enters β = (1−α)·box(w_p)·exp(−Φ(d_f, c_t)).
    ///
    /// `false` (default): `w_p` is the rendered ρ itself, in [0, max_w]. Then the update
    /// ρ ← β + γ accumulates like the weight of a TSDF (ρ ≈ ρ + γ on a static surface) up to
    /// max_w, which is what makes the clamp and the "normalised confidence" threshold meaningful.
    /// `true`: `w_p` is ρ/max_w ∈ [0, 1]; ρ then never exceeds about 2 and the clamp never acts.
    /// the method leaves the unit open; the release's threshold `0.15/max_w` is on the normalised scale.
    pub normalise_prior_confidence: bool,
    /// The box filter of `w_p`, done as the release does it: bilinear resampling down by this
    /// factor, then bilinear back up to H×W. 0 or 1 switches it off. Release: 8.
    pub confidence_filter_factor: usize,
    /// Supersampling factor of the association pass of the point-cloud update. Release: 2.
    pub match_supersampling: usize,
    /// Supersampling factor of the prior render. Release: 1.
    pub prior_supersampling: usize,
    /// Near clipping distance of the prior render and of the association (metres). Release: 0.1.
    pub z_near: f32,
    /// Far clipping distance (metres). Release: 1000.
    pub z_far: f32,
    /// Hole-filling passes of the splat (docs/method.md §1 step 1). Release: 2.
    pub hole_filling_iterations: usize,
    /// Background removal of the splat: an occupied pixel of depth z is a background point
    /// when every one-sided mask holds a neighbour with `z_n·(1 + background_ratio) < z`.
    /// `None` keeps the geometry crate's documented default (0.1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub background_ratio: Option<f32>,
    /// ε: points with ρ below this are removed after the update. Paper: 3e-2.
    pub min_point_confidence: f32,
    /// Points (and pixels) with α below this are static: they update the point cloud; pixels at
    /// or above it become new points. Paper: 0.5.
    pub static_alpha_threshold: f32,
    /// Optional tiled scale-and-shift alignment of `d_t` to the static prior, for monocular
    /// input whose scale drifts from frame to frame.
    pub scale_alignment: ScaleAlignmentConfig,
    /// Ablation "No Temporal Fusion" (paper Table 4): α = 0 in Eq. 1 wherever there is a prior,
    /// so `d_f = d_p` and Eq. 4 averages the frames.
    pub no_temporal_fusion: bool,
    /// Ablation "No Spatial Fusion": `d_o = d_f`. Φ still runs, because β and γ weight the
    /// point-cloud update.
    pub no_spatial_fusion: bool,
    /// Ablation "No Global PC": no global point cloud; the prior of frame t is the
    /// back-projection of frame t−1's output `d_o` alone.
    pub no_global_pc: bool,
}

/// Tiled scale-and-shift alignment of `d_t` against the static part of the prior (docs/method.md §1),
/// least squares in inverse depth, per-tile factors blended bilinearly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScaleAlignmentConfig {
    /// Off by default: it is meant for monocular input (the release applies it always).
    pub enabled: bool,
    /// Tiles are W / `tiles_across` pixels wide and high. Release: 4.
    pub tiles_across: usize,
    /// Each tile is fitted over itself grown by W / `overlap_divisor` pixels. Release: 48.
    pub overlap_divisor: usize,
    /// A tile with fewer static pixels than this takes the global fit.
    pub min_samples: usize,
}

impl ScaleAlignmentConfig {
    /// The tiling as the geometry crate's alignment takes it.
    pub fn tiling(&self) -> TiledAlignmentConfig {
        TiledAlignmentConfig {
            tiles_across: self.tiles_across,
            overlap_divisor: self.overlap_divisor,
            min_samples: self.min_samples,
        }
    }
}

impl Default for ScaleAlignmentConfig {
    fn default() -> Self {
        let tiling = TiledAlignmentConfig::default();
        Self {
            enabled: false,
            tiles_across: tiling.tiles_across,
            overlap_divisor: tiling.overlap_divisor,
            min_samples: tiling.min_samples,
        }
    }
}

impl Default for FusionConfig {
    fn default() -> Self {
        Self {
            median_outlier_filter: true,
            median_outlier_threshold: 5e-2,
            max_confidence: 5.0,
            min_prior_confidence: 0.15 / 5.0,
            normalise_prior_confidence: false,
            confidence_filter_factor: 8,
            match_supersampling: 2,
            prior_supersampling: 1,
            z_near: 0.1,
            z_far: 1000.0,
            hole_filling_iterations: 2,
            background_ratio: None,
            min_point_confidence: 3e-2,
            static_alpha_threshold: 0.5,
            scale_alignment: ScaleAlignmentConfig::default(),
            no_temporal_fusion: false,
            no_spatial_fusion: false,
            no_global_pc: false,
        }
    }
}

/// The most bytes a fusion settings file may have (a real one holds a few hundred).
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// A configuration that cannot run, or a file that does not hold one.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A setting out of its range.
    #[error("fusion setting `{field}` = {value}: {problem}")]
    Invalid {
        /// The setting's name.
        field: &'static str,
        /// Its value as given.
        value: String,
        /// What is wrong with it.
        problem: &'static str,
    },
    // The causes are part of these messages, so they are not also returned from `source()`
    // (an error chain printer would show them twice).
    /// The settings file could not be read.
    #[error("cannot read fusion config {}: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        error: std::io::Error,
    },
    /// The settings file is not TOML of the fusion settings.
    #[error("fusion config {} is not valid TOML for the fusion settings: {error}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        error: Box<toml::de::Error>,
    },
}

impl FusionConfig {
    /// The largest β Φ can give, for its colour scale: `max_w` (w_p in units of ρ), or 1 when
    /// the prior's confidence is normalised; α and γ lie in [0, 1].
    pub fn beta_bound(&self) -> f32 {
        if self.normalise_prior_confidence {
            1.0
        } else {
            self.max_confidence
        }
    }

    /// Checks that every setting is usable (positive factors, ordered clip planes, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        fn invalid(
            field: &'static str,
            value: impl ToString,
            problem: &'static str,
        ) -> ConfigError {
            ConfigError::Invalid {
                field,
                value: value.to_string(),
                problem,
            }
        }
        let t = self.median_outlier_threshold;
        if !(t.is_finite() && t >= 0.0) {
            return Err(invalid(
                "median_outlier_threshold",
                t,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.max_confidence.is_finite() && self.max_confidence > 0.0) {
            return Err(invalid(
                "max_confidence",
                self.max_confidence,
                "must be finite and > 0",
            ));
        }
        if !(self.min_prior_confidence.is_finite() && self.min_prior_confidence >= 0.0) {
            return Err(invalid(
                "min_prior_confidence",
                self.min_prior_confidence,
                "must be finite and ≥ 0",
            ));
        }
        // The messages below say 8.
        const _: () = assert!(tcod_geometry::splat::MAX_SUPERSAMPLING == 8);
        let supersampling = 1..=tcod_geometry::splat::MAX_SUPERSAMPLING;
        if !supersampling.contains(&self.match_supersampling) {
            return Err(invalid(
                "match_supersampling",
                self.match_supersampling,
                "must be 1 to 8",
            ));
        }
        if !supersampling.contains(&self.prior_supersampling) {
            return Err(invalid(
                "prior_supersampling",
                self.prior_supersampling,
                "must be 1 to 8",
            ));
        }
        if !(self.z_near.is_finite() && self.z_near > 0.0) {
            return Err(invalid("z_near", self.z_near, "must be finite and > 0"));
        }
        // Finite too: the splat renderer rejects an infinite far plane, and a config must
        // fail here with its field name rather than deep inside a frame.
        if !(self.z_far.is_finite() && self.z_far > self.z_near) {
            return Err(invalid(
                "z_far",
                self.z_far,
                "must be finite and greater than z_near",
            ));
        }
        if let Some(r) = self.background_ratio {
            if !(r.is_finite() && r > 0.0) {
                return Err(invalid("background_ratio", r, "must be finite and > 0"));
            }
        }
        if !(self.min_point_confidence.is_finite() && self.min_point_confidence >= 0.0) {
            return Err(invalid(
                "min_point_confidence",
                self.min_point_confidence,
                "must be finite and ≥ 0",
            ));
        }
        if !(self.static_alpha_threshold > 0.0 && self.static_alpha_threshold <= 1.0) {
            return Err(invalid(
                "static_alpha_threshold",
                self.static_alpha_threshold,
                "must lie in (0, 1]",
            ));
        }
        if self.scale_alignment.tiles_across == 0 {
            return Err(invalid("scale_alignment.tiles_across", 0, "must be ≥ 1"));
        }
        if self.scale_alignment.overlap_divisor == 0 {
            return Err(invalid("scale_alignment.overlap_divisor", 0, "must be ≥ 1"));
        }
        Ok(())
    }

    /// Parses TOML text (unknown keys are errors, so typos do not pass silently).
    pub fn from_toml_str(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// The configuration as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("FusionConfig always serialises to TOML")
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text =
            tcod_data::formats::read_text_bounded(path, MAX_CONFIG_BYTES).map_err(|error| {
                ConfigError::Read {
                    path: path.to_path_buf(),
                    error,
                }
            })?;
        let config = Self::from_toml_str(&text).map_err(|error| ConfigError::Parse {
            path: path.to_path_buf(),
            error: Box::new(error),
        })?;
        config.validate()?;
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_release_values() {
        let c = FusionConfig::default();
        assert!(c.median_outlier_filter);
        assert_eq!(c.median_outlier_threshold, 0.05);
        assert_eq!(c.max_confidence, 5.0);
        assert!((c.min_prior_confidence - 0.03).abs() < 1e-7);
        assert_eq!((c.match_supersampling, c.prior_supersampling), (2, 1));
        assert_eq!((c.z_near, c.z_far), (0.1, 1000.0));
        assert_eq!(c.min_point_confidence, 0.03);
        assert_eq!(c.static_alpha_threshold, 0.5);
        assert_eq!(c.confidence_filter_factor, 8);
        assert_eq!(
            (
                c.scale_alignment.tiles_across,
                c.scale_alignment.overlap_divisor
            ),
            (4, 48)
        );
        assert!(!c.no_temporal_fusion && !c.no_spatial_fusion && !c.no_global_pc);
        c.validate().unwrap();
    }

    #[test]
    fn toml_round_trips_and_partial_files_take_defaults() {
        let c = FusionConfig {
            no_global_pc: true,
            median_outlier_filter: false,
            background_ratio: Some(0.2),
            scale_alignment: ScaleAlignmentConfig {
                enabled: true,
                ..ScaleAlignmentConfig::default()
            },
            ..FusionConfig::default()
        };
        let back = FusionConfig::from_toml_str(&c.to_toml_string()).unwrap();
        assert_eq!(back, c);
        let partial = FusionConfig::from_toml_str("max_confidence = 7.0\n").unwrap();
        assert_eq!(partial.max_confidence, 7.0);
        assert_eq!(partial.z_far, 1000.0);
    }

    #[test]
    fn typos_and_bad_values_are_rejected() {
        assert!(FusionConfig::from_toml_str("max_confidnce = 7.0\n").is_err());
        let c = FusionConfig {
            z_far: 0.05,
            ..FusionConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(ConfigError::Invalid { field: "z_far", .. })
        ));
        // An infinite far plane parses from TOML (`z_far = inf`) but the splat rejects it.
        let c = FusionConfig::from_toml_str("z_far = inf\n").unwrap();
        assert!(matches!(
            c.validate(),
            Err(ConfigError::Invalid { field: "z_far", .. })
        ));
        assert!(crate::prior::prior_splat_config(&FusionConfig::default())
            .validate()
            .is_ok());
        let c = FusionConfig {
            prior_supersampling: 9,
            ..FusionConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(ConfigError::Invalid {
                field: "prior_supersampling",
                ..
            })
        ));
        let c = FusionConfig {
            match_supersampling: 0,
            ..FusionConfig::default()
        };
        assert!(matches!(
            c.validate(),
            Err(ConfigError::Invalid {
                field: "match_supersampling",
                ..
            })
        ));
    }

    #[test]
    fn loading_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fusion.toml");
        std::fs::write(&path, "z_near = \"near\"\n").unwrap();
        let message = FusionConfig::load(&path).unwrap_err().to_string();
        assert!(message.contains("fusion.toml"), "{message}");
    }
}
