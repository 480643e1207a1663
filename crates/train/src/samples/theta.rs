//! Θ samples: the generator over a set of sequence sources.

use std::sync::Arc;
use std::time::{Duration, Instant};

use rand::Rng;
use serde::Serialize;
use tcod_geometry::{is_valid_depth, DepthMap, Image};

use super::reproject::{reproject, with_source_points, View};
use super::{sample_rng, SampleError, SampleSettings};
use crate::augment::{self, ColourJitter, CropWindow, SampleAugmentation};
use crate::sources::sequence::SequenceSource;

/// One Θ training sample; every map is the same size (the crop). Depths in metres after the
/// depth-scale augmentation, 0 where invalid.
#[derive(Clone, Debug, PartialEq)]
pub struct ThetaSample {
    /// `d_t`, the estimated depth of frame t.
    pub depth: DepthMap,
    /// `c_t`, RGB in [0, 1].
    pub rgb: Image<f32>,
    /// `d_p`: the ground truth of frame t − k reprojected into frame t; 0 where nothing projects.
    pub prior_depth: DepthMap,
    /// `c_p`, 0 where nothing projects.
    pub prior_rgb: Image<f32>,
    /// `g_t`.
    pub gt: DepthMap,
    /// 1 where `g_t` is valid, else 0: the pixels the losses average over.
    pub valid: Image<u8>,
    pub meta: SampleMeta,
}

/// Where a sample came from and what was done to it (`meta.json` of `tcod samples`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SampleMeta {
    pub sequence: String,
    pub t: usize,
    /// The prior comes from frame `t − k`.
    pub k: i64,
    /// `[x, y, width, height]` of the crop in frame t.
    pub crop: [usize; 4],
    pub depth_scale: f32,
    pub flip: bool,
    /// The colour transform applied to both `c_t` and `c_p`.
    pub colour: ColourJitter,
}

/// Where the time of one sample went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampleTimings {
    /// Reading (or rendering) and decoding frames t and t − k, or finding them in the cache.
    pub load: Duration,
    /// Ground truth of t − k to world points.
    pub backproject: Duration,
    /// The splat of those points into frame t's crop.
    pub splat: Duration,
    /// Crops, flip, colour, noise, depth scale, mask.
    pub augment: Duration,
}

impl SampleTimings {
    pub fn total(&self) -> Duration {
        self.load + self.backproject + self.splat + self.augment
    }
}

/// Makes Θ samples from a set of sequences: sample `index` is frame `t` of one sequence (the
/// frames of all sequences in order); what is random about it depends on `(seed, epoch, index)`.
pub struct SampleGenerator {
    sources: Vec<Arc<dyn SequenceSource>>,
    /// `(source, frame)` of every sample index.
    frames: Vec<(usize, usize)>,
    settings: SampleSettings,
}

impl SampleGenerator {
    /// Checks the settings against every source: frames at least as large as the crop, and
    /// a reachable frame offset. Frames `t` that no offset in range reaches are left out.
    pub fn new(
        sources: Vec<Arc<dyn SequenceSource>>,
        settings: SampleSettings,
    ) -> Result<Self, SampleError> {
        settings.validate()?;
        if sources.is_empty() {
            return Err(SampleError::Config(
                "no training sequences: name native sequence folders or synthetic scenes".into(),
            ));
        }
        let mut frames = Vec::new();
        for (s, source) in sources.iter().enumerate() {
            let (width, height) = source.size();
            if let Some([crop_height, crop_width]) = settings.crop {
                if crop_width > width || crop_height > height {
                    return Err(SampleError::Source {
                        source_name: source.name().to_string(),
                        reason: format!(
                            "frames are {width}×{height}, smaller than the {crop_width}×{crop_height} crop; \
                             lower `crop` in the recipe (frames are never upscaled)"
                        ),
                    });
                }
            }
            let before = frames.len();
            let n = source.frame_count();
            frames.extend(
                (0..n)
                    .filter(|&t| !offsets(t, n, settings.frame_offset).is_empty())
                    .map(|t| (s, t)),
            );
            if frames.len() == before {
                return Err(SampleError::Source {
                    source_name: source.name().to_string(),
                    reason: format!(
                        "has {n} frames: no frame offset in {:?} stays inside it",
                        settings.frame_offset
                    ),
                });
            }
        }
        Ok(Self {
            sources,
            frames,
            settings,
        })
    }

    /// Samples per epoch (one per usable frame).
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    pub fn settings(&self) -> &SampleSettings {
        &self.settings
    }

    pub fn sources(&self) -> &[Arc<dyn SequenceSource>] {
        &self.sources
    }

    /// Sample `index` (taken modulo [`len`](Self::len)) of `epoch`.
    pub fn theta_sample(&self, epoch: u64, index: usize) -> Result<ThetaSample, SampleError> {
        self.theta_sample_timed(epoch, index)
            .map(|(sample, _)| sample)
    }

    /// [`theta_sample`](Self::theta_sample) and where its time went.
    pub fn theta_sample_timed(
        &self,
        epoch: u64,
        index: usize,
    ) -> Result<(ThetaSample, SampleTimings), SampleError> {
        let started = Instant::now();
        let settings = &self.settings;
        let index = index % self.frames.len();
        let (s, t) = self.frames[index];
        let source = &self.sources[s];
        let mut rng = sample_rng(settings.seed, epoch, index as u64);

        // The draws, always in this order.
        let candidates = offsets(t, source.frame_count(), settings.frame_offset);
        let k = candidates[rng.gen_range(0..candidates.len())];
        let (width, height) = source.size();
        let window = match settings.crop {
            Some([crop_height, crop_width]) => {
                augment::draw_crop(width, height, crop_width, crop_height, &mut rng)?
            }
            None => CropWindow::full(width, height),
        };
        let draws = if settings.augment {
            settings.augmentation.draw(&mut rng)
        } else {
            SampleAugmentation::identity()
        };

        let current = source.frame(t)?;
        let earlier = source.frame((t as i64 - k) as usize)?;
        let loaded = Instant::now();
        let intrinsics = source.intrinsics();
        let view = View {
            intrinsics: intrinsics.cropped(window.x, window.y),
            pose: current.pose,
            width: window.width,
            height: window.height,
        };
        let mut projected = loaded;
        let prior = with_source_points(
            &earlier.gt,
            &earlier.rgb,
            &intrinsics,
            &earlier.pose,
            |points| {
                projected = Instant::now();
                reproject(points, &view, &settings.fusion)
            },
        )?;
        let splatted = Instant::now();

        let mut sample = ThetaSample {
            depth: augment::crop(&current.depth, window),
            rgb: augment::crop(&current.rgb, window).map(|&v| f32::from(v) / 255.0),
            prior_depth: prior.depth,
            prior_rgb: prior.colour,
            gt: augment::crop(&current.gt, window),
            valid: Image::new(window.width, window.height, 1),
            meta: SampleMeta {
                sequence: source.name().to_string(),
                t,
                k,
                crop: window.as_array(),
                depth_scale: draws.depth_scale,
                flip: draws.flip,
                colour: draws.colour,
            },
        };
        if draws.flip {
            sample.depth = augment::flip_horizontal(&sample.depth);
            sample.rgb = augment::flip_horizontal(&sample.rgb);
            sample.prior_depth = augment::flip_horizontal(&sample.prior_depth);
            sample.prior_rgb = augment::flip_horizontal(&sample.prior_rgb);
            sample.gt = augment::flip_horizontal(&sample.gt);
        }
        if settings.augment {
            draws.colour.apply(&mut sample.rgb);
            draws.colour.apply(&mut sample.prior_rgb);
            if settings.augmentation.shot_noise {
                augment::add_shot_noise(&mut sample.rgb, &settings.augmentation, &mut rng);
                augment::add_shot_noise(&mut sample.prior_rgb, &settings.augmentation, &mut rng);
            }
            // Where nothing projects the prior colour stays 0, as at inference.
            clear_empty(&mut sample.prior_rgb, &sample.prior_depth);
            for depth in [&mut sample.depth, &mut sample.prior_depth, &mut sample.gt] {
                augment::scale_depth(depth, draws.depth_scale);
            }
        }
        sample.valid = sample.gt.map(|&g| u8::from(is_valid_depth(g)));
        let finished = Instant::now();
        let timings = SampleTimings {
            load: loaded - started,
            backproject: projected - loaded,
            splat: splatted - projected,
            augment: finished - splatted,
        };
        Ok((sample, timings))
    }
}

/// The offsets `k` with `min ≤ |k| ≤ max` whose frame `t − k` exists, in increasing order.
fn offsets(t: usize, frame_count: usize, [min, max]: [usize; 2]) -> Vec<i64> {
    let (t, n) = (t as i64, frame_count as i64);
    (-(max as i64)..=max as i64)
        .filter(|k| k.unsigned_abs() as usize >= min && (0..n).contains(&(t - k)))
        .collect()
}

fn clear_empty(colour: &mut Image<f32>, depth: &DepthMap) {
    for (px, &d) in colour.data_mut().chunks_exact_mut(3).zip(depth.data()) {
        if !is_valid_depth(d) {
            px.fill(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_stay_inside_the_sequence_and_skip_zero() {
        assert_eq!(offsets(0, 10, [1, 3]), vec![-3, -2, -1]);
        assert_eq!(offsets(9, 10, [1, 3]), vec![1, 2, 3]);
        assert_eq!(offsets(5, 10, [2, 3]), vec![-3, -2, 2, 3]);
        assert!(offsets(2, 5, [3, 7]).is_empty());
    }
}
