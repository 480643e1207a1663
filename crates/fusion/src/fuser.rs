//! The online fuser: one call per frame runs the whole per-frame algorithm of docs/method.md §1.
//!
//! ```text
//! prior (d_p, c_p, w_p)  ← splat(P)            (t = 0: d_p = d_t, c_p = c_t, w_p = 1)
//!                          median outlier filter of the prior
//! α                      ← Θ(d_t, c_t, d_p, c_p), α = 1 where d_p is empty
//! d_t                    ← optional tiled scale alignment to the static prior
//! d_f = α·d_t + (1−α)·d_p                                                   (Eq. 1)
//! γ = exp(−Φ(d_t, c_t)),  β = (1−α)·box(w_p)·exp(−Φ(d_f, c_t))             (Eqs. 3, 4)
//! d_o = (β·d_f + γ·d_t)/(β+γ)                                               (Eq. 2)
//! P ← update(P; d_t, c_t, α, β, γ)                                          (step 4)
//! ```
//!
//! Choices the method leaves open, made here: Θ sees the unaligned `d_t` (the alignment needs α to
//! know the static region); the aligned `d_t` then replaces `d_t` in everything after Θ (the
//! release uses it in Eq. 1 only, which mixes two scales in Eq. 2 for monocular input). The
//! first frame's prior is `d_t` itself, so its outlier filter is skipped.

use crate::alignment::align_to_static_prior;
use crate::blending::{
    observation_confidence, prior_confidence_weight, resolve_alpha, spatial_fusion, temporal_blend,
};
use crate::config::FusionConfig;
use crate::error::FusionError;
use crate::networks::{SpatialFusion, TemporalFusion};
use crate::point_cloud::GlobalPointCloud;
use crate::prior::{filter_confidence, reject_outliers, render_prior, Prior};
use crate::update::{replace_with_frame, update_point_cloud, UpdateInputs, UpdateStats};
use std::time::{Duration, Instant};
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// Everything one step produces, all H×W.
#[derive(Clone, Debug)]
pub struct FrameOutput {
    /// `d_o`, the output depth (metres, 0 = none).
    pub fused: DepthMap,
    /// `d_f`, the temporal blend of Eq. 1.
    pub blended: DepthMap,
    /// `d_p`, after the outlier filter.
    pub prior_depth: DepthMap,
    /// `c_p`, RGB in [0, 1].
    pub prior_colour: Image<f32>,
    /// `w_p` as rendered (before the box filter).
    pub prior_confidence: Image<f32>,
    /// α (paper convention: the weight of `d_t`) after the forcing rules.
    pub alpha: Image<f32>,
    /// β, the weight of `d_f` in Eq. 2.
    pub beta: Image<f32>,
    /// γ, the weight of `d_t` in Eq. 2.
    pub gamma: Image<f32>,
    /// What the point-cloud update did.
    pub update: UpdateStats,
    /// Points in the global cloud after this step.
    pub point_count: usize,
    /// Where the time went.
    pub timings: StepTimings,
}

/// Wall-clock time of each stage of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimings {
    /// Rendering the prior (splat, hole filling, background removal).
    pub splat: Duration,
    /// Outlier filter of the prior, box filter of `w_p`, scale alignment.
    pub refine: Duration,
    /// Θ.
    pub temporal: Duration,
    /// Φ, both passes.
    pub spatial: Duration,
    /// Eqs. 1–4 in image space.
    pub blend: Duration,
    /// Association and point-cloud update.
    pub update: Duration,
    /// The whole step.
    pub total: Duration,
}

impl StepTimings {
    /// Adds another step's timings (for averages over a sequence).
    pub fn accumulate(&mut self, other: &StepTimings) {
        self.splat += other.splat;
        self.refine += other.refine;
        self.temporal += other.temporal;
        self.spatial += other.spatial;
        self.blend += other.blend;
        self.update += other.update;
        self.total += other.total;
    }
}

/// The online fusion pipeline over one video.
pub struct OnlineFuser<T, S> {
    temporal: T,
    spatial: S,
    config: FusionConfig,
    cloud: GlobalPointCloud,
    frames_done: usize,
}

impl<T: TemporalFusion, S: SpatialFusion> OnlineFuser<T, S> {
    /// A fuser with an empty point cloud; fails on an unusable configuration.
    pub fn new(temporal: T, spatial: S, config: FusionConfig) -> Result<Self, FusionError> {
        config.validate()?;
        Ok(Self {
            temporal,
            spatial,
            config,
            cloud: GlobalPointCloud::new(),
            frames_done: 0,
        })
    }

    /// Θ as given to [`OnlineFuser::new`].
    pub fn temporal(&self) -> &T {
        &self.temporal
    }

    /// Φ as given to [`OnlineFuser::new`].
    pub fn spatial(&self) -> &S {
        &self.spatial
    }

    /// The settings the fuser runs with.
    pub fn config(&self) -> &FusionConfig {
        &self.config
    }

    /// The global point cloud as it stands after the last step.
    pub fn point_cloud(&self) -> &GlobalPointCloud {
        &self.cloud
    }

    /// Frames fused so far.
    pub fn frames_done(&self) -> usize {
        self.frames_done
    }

    /// Forgets the scene: the next step is a first frame again.
    pub fn reset(&mut self) {
        self.cloud.clear();
        self.frames_done = 0;
    }

    /// Fuses one frame: `rgb` H×W×3 in [0, 1], `depth` H×W metres (0 or non-finite = invalid),
    /// the frame's world-to-camera pose and intrinsics.
    pub fn step(
        &mut self,
        rgb: &Image<f32>,
        depth: &DepthMap,
        pose: &Pose,
        intrinsics: &Intrinsics,
    ) -> Result<FrameOutput, FusionError> {
        check_inputs(rgb, depth, intrinsics)?;
        let started = Instant::now();
        let mut timings = StepTimings::default();
        let (width, height) = depth.size();
        let config = &self.config;

        // 1. The prior.
        let clock = Instant::now();
        let first_frame = self.frames_done == 0 || self.cloud.is_empty();
        let mut prior = if first_frame {
            Prior::of_first_frame(depth, rgb)
        } else {
            render_prior(&self.cloud, intrinsics, pose, width, height, config)
        };
        timings.splat = clock.elapsed();
        let clock = Instant::now();
        if !first_frame && config.median_outlier_filter {
            reject_outliers(&mut prior, config.median_outlier_threshold);
        }
        let filtered_confidence =
            filter_confidence(&prior.confidence, config.confidence_filter_factor);
        timings.refine = clock.elapsed();

        // 2. Temporal fusion.
        let clock = Instant::now();
        let mut alpha = self
            .temporal
            .alpha(depth, rgb, &prior.depth, &prior.colour)?;
        check_map("temporal", &alpha, width, height)?;
        timings.temporal = clock.elapsed();
        resolve_alpha(&mut alpha, depth, &prior.depth, config.no_temporal_fusion);
        let clock = Instant::now();
        let aligned;
        let depth = if config.scale_alignment.enabled {
            aligned = align_to_static_prior(depth, &prior.depth, &alpha, config);
            // Alignment may invalidate a pixel (non-positive inverse depth): force α again.
            resolve_alpha(
                &mut alpha,
                &aligned,
                &prior.depth,
                config.no_temporal_fusion,
            );
            &aligned
        } else {
            depth
        };
        timings.refine += clock.elapsed();
        let clock = Instant::now();
        let blended = temporal_blend(&alpha, depth, &prior.depth);
        timings.blend = clock.elapsed();

        // 3. Spatial fusion.
        let clock = Instant::now();
        let uncertainty_of_observation = self.spatial.log_uncertainty(depth, rgb)?;
        check_map("spatial", &uncertainty_of_observation, width, height)?;
        let uncertainty_of_blend = self.spatial.log_uncertainty(&blended, rgb)?;
        check_map("spatial", &uncertainty_of_blend, width, height)?;
        timings.spatial = clock.elapsed();
        let clock = Instant::now();
        let gamma = observation_confidence(&uncertainty_of_observation, depth);
        let beta = prior_confidence_weight(
            &alpha,
            &filtered_confidence,
            &uncertainty_of_blend,
            &blended,
        );
        let fused = if config.no_spatial_fusion {
            blended.clone()
        } else {
            spatial_fusion(&beta, &gamma, &blended, depth)
        };
        timings.blend += clock.elapsed();

        // 4. The point-cloud update.
        let clock = Instant::now();
        let inputs = UpdateInputs {
            depth,
            rgb,
            alpha: &alpha,
            beta: &beta,
            gamma: &gamma,
            intrinsics,
            pose,
        };
        let update = if config.no_global_pc {
            let added = replace_with_frame(&mut self.cloud, &fused, &inputs, config);
            UpdateStats {
                added,
                ..UpdateStats::default()
            }
        } else {
            update_point_cloud(&mut self.cloud, &inputs, config)
        };
        timings.update = clock.elapsed();
        self.frames_done += 1;
        timings.total = started.elapsed();

        Ok(FrameOutput {
            fused,
            blended,
            prior_depth: prior.depth,
            prior_colour: prior.colour,
            prior_confidence: prior.confidence,
            alpha,
            beta,
            gamma,
            update,
            point_count: self.cloud.len(),
            timings,
        })
    }
}

fn check_inputs(
    rgb: &Image<f32>,
    depth: &DepthMap,
    intrinsics: &Intrinsics,
) -> Result<(), FusionError> {
    if depth.channels() != 1 {
        return Err(FusionError::Input(format!(
            "depth has {} channels, expected 1",
            depth.channels()
        )));
    }
    if rgb.channels() != 3 || rgb.size() != depth.size() {
        return Err(FusionError::Input(format!(
            "rgb is {}x{}x{}, expected {}x{}x3 to match the depth",
            rgb.width(),
            rgb.height(),
            rgb.channels(),
            depth.width(),
            depth.height()
        )));
    }
    if depth.width() < 2 || depth.height() < 2 {
        return Err(FusionError::Input(format!(
            "frame of {}x{} pixels is too small",
            depth.width(),
            depth.height()
        )));
    }
    intrinsics
        .validate_for_image(depth.width(), depth.height())
        .map_err(|error| FusionError::Input(error.to_string()))
}

fn check_map(
    network: &'static str,
    map: &Image<f32>,
    width: usize,
    height: usize,
) -> Result<(), FusionError> {
    if map.size() != (width, height) || map.channels() != 1 {
        return Err(FusionError::network(
            network,
            format!(
                "returned a {}x{}x{} map for a {width}x{height} frame",
                map.width(),
                map.height(),
                map.channels()
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::doubles::{ConstantLogUncertainty, FixedAlpha};

    /// Θ that answers a map of the wrong size.
    struct WrongSize;

    impl TemporalFusion for WrongSize {
        fn alpha(
            &self,
            _: &DepthMap,
            _: &Image<f32>,
            _: &DepthMap,
            _: &Image<f32>,
        ) -> Result<Image<f32>, FusionError> {
            Ok(Image::new(3, 3, 1))
        }
    }

    #[test]
    fn bad_inputs_and_bad_networks_are_typed_errors() {
        let k = Intrinsics::new(20.0, 20.0, 7.5, 5.5).unwrap();
        let depth = Image::filled(16, 12, 1, 2.0f32);
        let rgb = Image::filled(16, 12, 3, 0.5f32);
        let mut fuser = OnlineFuser::new(
            FixedAlpha(0.2),
            ConstantLogUncertainty(0.0),
            FusionConfig::default(),
        )
        .unwrap();
        let small_rgb = Image::filled(15, 12, 3, 0.5f32);
        assert!(matches!(
            fuser.step(&small_rgb, &depth, &Pose::identity(), &k),
            Err(FusionError::Input(_))
        ));
        assert_eq!(fuser.frames_done(), 0, "a refused frame changes nothing");
        let bad_k = Intrinsics { fx: -1.0, ..k };
        assert!(matches!(
            fuser.step(&rgb, &depth, &Pose::identity(), &bad_k),
            Err(FusionError::Input(_))
        ));

        let mut fuser = OnlineFuser::new(
            WrongSize,
            ConstantLogUncertainty(0.0),
            FusionConfig::default(),
        )
        .unwrap();
        let error = fuser.step(&rgb, &depth, &Pose::identity(), &k).unwrap_err();
        assert!(
            matches!(
                error,
                FusionError::Network {
                    network: "temporal",
                    ..
                }
            ),
            "{error}"
        );

        let config = FusionConfig {
            z_near: -1.0,
            ..FusionConfig::default()
        };
        assert!(matches!(
            OnlineFuser::new(FixedAlpha(0.2), ConstantLogUncertainty(0.0), config),
            Err(FusionError::Config(_))
        ));
    }

    #[test]
    fn the_first_frame_keeps_its_input_and_seeds_the_cloud() {
        let k = Intrinsics::new(20.0, 20.0, 7.5, 5.5).unwrap();
        let mut depth = Image::filled(16, 12, 1, 2.0f32);
        depth.set(4, 4, 0, 0.0);
        let rgb = Image::filled(16, 12, 3, 0.5f32);
        let mut fuser = OnlineFuser::new(
            FixedAlpha(0.2),
            ConstantLogUncertainty(0.0),
            FusionConfig::default(),
        )
        .unwrap();
        let out = fuser.step(&rgb, &depth, &Pose::identity(), &k).unwrap();
        // d_p = d_t, so d_f = d_o = d_t; the one invalid pixel stays invalid.
        assert_eq!(out.prior_depth, depth);
        assert_eq!(out.fused, depth);
        assert_eq!(out.point_count, 16 * 12 - 1);
        fuser.reset();
        assert!(fuser.point_cloud().is_empty());
    }
}
