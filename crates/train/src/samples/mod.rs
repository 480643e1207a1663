//! The training samples of docs/method.md §3, burn-free (like the online pipeline, they work on the
//! geometry crate's images; [`crate::loader`] turns them into tensors).
//!
//! A Θ sample for frame `t` of a sequence: an offset `k` drawn uniformly from the configured
//! `min ≤ |k| ≤ max` (clipped to the frames the sequence has), the ground truth of frame `t − k`
//! reprojected into frame `t` ([`reproject`]) as `(d_p, c_p)`, the estimated `d_t`, `c_t`, `g_t`
//! and the validity mask of `g_t`; then the augmentation of supplement A4 ([`crate::augment`]).
//! A Φ sample ([`phi`]) is `(d, c, g)` with `d` the blend of a trained Θ or `d_t`.
//!
//! Everything random about a sample is drawn from one generator seeded by
//! `(seed, epoch, index)`, so a resumed run sees the very same samples.

pub mod export;
pub mod phi;
pub mod reproject;
pub mod theta;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tcod_fusion::FusionConfig;

use crate::augment::{AugmentError, Augmentation};

pub use crate::sources::sequence::{NativeSource, SequenceSource, SyntheticSource, TrainingFrame};
pub use phi::{PhiInput, PhiSample};
pub use theta::{SampleGenerator, SampleMeta, SampleTimings, ThetaSample};

/// What can go wrong making a sample.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    #[error(transparent)]
    Data(#[from] tcod_data::DataError),
    #[error("{source_name}: {reason}")]
    Source { source_name: String, reason: String },
    #[error(transparent)]
    Augment(#[from] AugmentError),
    #[error("{0}")]
    Config(String),
    #[error("Θ failed on a Φ sample: {0}")]
    Temporal(String),
    /// The parallel loader could not deliver a batch.
    #[error("sample loader: {0}")]
    Loader(String),
}

/// How samples are made (from a recipe, or from `tcod samples`' flags).
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSettings {
    /// `[height, width]` of the random crops; `None` keeps the whole frame.
    pub crop: Option<[usize; 2]>,
    /// `min ≤ |k| ≤ max` of the prior's frame offset.
    pub frame_offset: [usize; 2],
    /// `false`: no colour jitter, noise, depth scale or flip (crops still apply).
    pub augment: bool,
    pub augmentation: Augmentation,
    pub seed: u64,
    /// The online pipeline's settings; the prior render is derived from them.
    pub fusion: FusionConfig,
}

impl SampleSettings {
    pub fn validate(&self) -> Result<(), SampleError> {
        let [low, high] = self.frame_offset;
        if low == 0 || low > high {
            return Err(SampleError::Config(format!(
                "min_frame_offset ≤ max_frame_offset with both ≥ 1 is needed, got {low} and {high}: \
                 the range of the prior's frame offset is empty"
            )));
        }
        if let Some(crop) = self.crop {
            if crop.contains(&0) {
                return Err(SampleError::Config(format!(
                    "crop must be positive, got {crop:?}"
                )));
            }
        }
        self.augmentation.validate().map_err(SampleError::Config)?;
        self.fusion
            .validate()
            .map_err(|e| SampleError::Config(format!("fusion: {e}")))?;
        Ok(())
    }
}

/// The generator of sample `index` of `epoch`: a pure function of the three numbers.
pub fn sample_rng(seed: u64, epoch: u64, index: u64) -> ChaCha8Rng {
    let mut state = seed ^ 0x7463_6f64_5f73_616d; // "tcod_sam"
    for part in [epoch, index] {
        state = splitmix(state ^ splitmix(part.wrapping_add(0x9e37_79b9_7f4a_7c15)));
    }
    ChaCha8Rng::seed_from_u64(state)
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
