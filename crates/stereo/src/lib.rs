//! Semi-global stereo matching (Hirschmüller 2008) for rectified pairs: the left and right
//! images of one camera rig, rows aligned, so the match of left pixel (x, y) is right pixel
//! (x − d, y) with disparity d ≥ 0. The steps, one module each:
//!
//! 0. [`prefilter`]: both images smoothed where noise would decide the census (measured per
//!    pair by default);
//! 1. [`census`]: each image becomes census bit strings (5×5 or 7×7 window);
//! 2. [`cost`]: the cost volume, Hamming distances in bytes for `0 ≤ d < max_disparity`;
//! 3. `aggregate`: path costs along 4 or 8 directions with P1 and an intensity-adaptive P2
//!    (in bytes where they fit), summed in u16;
//! 4. `select`: winner-take-all, uniqueness, sub-pixel parabola, left–right check;
//! 5. [`refine`]: speckle removal, a median over valid neighbours and, on smoothed pairs, the
//!    erosion of the nearer side of each hole at a depth edge;
//! 6. [`depth`]: disparity → z-depth `f·B/d`.
//!
//! Every step is parallel (rayon) over parts fixed by the image alone, and every cost is an
//! integer, so the output has the same bits whatever the thread count or instruction set
//! ([`Isa`]). Invalid disparity is 0. Buffers are per image, row or strip, never per pixel.

mod aggregate;
pub mod census;
pub mod config;
pub mod cost;
pub mod depth;
pub mod error;
mod isa;
mod pipeline;
pub mod prefilter;
pub mod refine;
pub mod rig;
pub mod score;
mod select;
pub mod synthetic;
pub mod timing;

pub use census::{gray_from_f32, gray_from_u8, GrayImage};
pub use config::{Census, Config, Paths, MAX_DISPARITY_RANGE};
pub use depth::{depth_to_disparity, disparity_range_for, disparity_to_depth};
pub use error::StereoError;
pub use isa::Isa;
pub use prefilter::Prefilter;
pub use rig::baseline_from_poses;
pub use score::{score, Scores};

use tcod_geometry::Image;

/// Gray levels of one side of the pair, checking it can be matched.
fn prepare(image: &Image<u8>, which: &'static str) -> Result<GrayImage, StereoError> {
    let (width, height) = image.size();
    if width == 0 || height == 0 {
        return Err(StereoError::EmptyImage {
            which,
            width,
            height,
        });
    }
    gray_from_u8(image).ok_or(StereoError::Channels {
        which,
        channels: image.channels(),
    })
}

/// The left image's disparity, px (0 = invalid), of a rectified 8-bit pair with 1 or 3 channels,
/// on the widest instruction set this CPU has.
pub fn match_pair(
    left: &Image<u8>,
    right: &Image<u8>,
    config: &Config,
) -> Result<Image<f32>, StereoError> {
    Matcher::new(config.clone()).match_pair(left, right)
}

/// [`match_pair`] on a given instruction set (one the CPU lacks runs portable).
pub fn match_pair_with(
    isa: Isa,
    left: &Image<u8>,
    right: &Image<u8>,
    config: &Config,
) -> Result<Image<f32>, StereoError> {
    Matcher::with_isa(config.clone(), isa).match_pair(left, right)
}

/// A matcher for many pairs: one configuration, and its volumes kept from pair to pair.
pub struct Matcher {
    config: Config,
    isa: Isa,
    buffers: pipeline::Buffers,
    /// Census codes of the pair (left, right) and the speckle filter's buffers.
    census: (Vec<u64>, Vec<u64>),
    speckles: refine::SpeckleScratch,
    last_sigma: Option<f32>,
}

impl Matcher {
    /// A matcher on the widest instruction set this CPU has.
    pub fn new(config: Config) -> Self {
        Self::with_isa(config, Isa::detect())
    }

    /// A matcher on `isa` (one the CPU lacks runs portable).
    pub fn with_isa(config: Config, isa: Isa) -> Self {
        Self {
            config,
            isa,
            buffers: pipeline::Buffers::default(),
            census: (Vec::new(), Vec::new()),
            speckles: refine::SpeckleScratch::default(),
            last_sigma: None,
        }
    }

    /// The settings.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The σ, px, the last pair was smoothed by before the census (`None`: not smoothed).
    pub fn last_prefilter_sigma(&self) -> Option<f32> {
        self.last_sigma
    }

    /// The left image's disparity, px (0 = invalid), of a rectified 8-bit pair with 1 or 3
    /// channels.
    pub fn match_pair(
        &mut self,
        left: &Image<u8>,
        right: &Image<u8>,
    ) -> Result<Image<f32>, StereoError> {
        self.match_pair_on(left, right, true)
    }

    /// [`Matcher::match_pair`], the vertical paths in bytes where the costs fit and
    /// `byte_paths` allows (else in u16).
    fn match_pair_on(
        &mut self,
        left: &Image<u8>,
        right: &Image<u8>,
        byte_paths: bool,
    ) -> Result<Image<f32>, StereoError> {
        let (config, isa) = (&self.config, self.isa);
        config.validate()?;
        if left.size() != right.size() {
            return Err(StereoError::SizeMismatch {
                left_width: left.width(),
                left_height: left.height(),
                right_width: right.width(),
                right_height: right.height(),
            });
        }
        let mut left = prepare(left, "left")?;
        let mut right = prepare(right, "right")?;
        let (width, height) = left.size();
        let (left_census, right_census) = &mut self.census;
        census::census_transform_into(isa, &left, config.census, left_census);
        census::census_transform_into(isa, &right, config.census, right_census);
        self.last_sigma = prefilter::sigma_for(config.prefilter, || {
            prefilter::median_match_distance(
                left_census,
                right_census,
                width,
                config.max_disparity,
                config.census.max_cost(),
            )
        });
        if let Some(sigma) = self.last_sigma {
            left = prefilter::gaussian_blur(&left, sigma);
            right = prefilter::gaussian_blur(&right, sigma);
            census::census_transform_into(isa, &left, config.census, left_census);
            census::census_transform_into(isa, &right, config.census, right_census);
        }
        let smoothed = self.last_sigma.is_some();
        let p1 = config.p1_for(smoothed);
        let p2_by_step = config.p2_table(p1);
        let inputs = pipeline::Inputs {
            isa,
            left_census,
            right_census,
            intensity: left.data(),
            width,
            height,
            disparities: config.max_disparity,
            code_bytes: (config.census.max_cost() as usize).div_ceil(8),
            max_cost: config.census.max_cost() as u8,
            penalties: aggregate::Penalties {
                p1,
                p2_by_step: &p2_by_step,
            },
            byte_paths: byte_paths
                && <u8 as aggregate::PathCost>::fits(config.census.max_cost(), config.p2),
            selection: select::Selection {
                disparities: config.max_disparity,
                uniqueness: config.uniqueness_for(smoothed),
                subpixel: config.subpixel,
                lr_max_diff: config.lr_max_diff,
            },
        };
        let disparity = pipeline::run(&inputs, config.paths, &mut self.buffers);
        refine::remove_speckles_with(
            &mut self.speckles,
            disparity,
            width,
            config.speckle_size,
            config.speckle_max_diff,
        );
        let mut disparity = refine::median_filter(disparity, width, config.median_radius);
        refine::erode_raised_sides(&mut disparity, width, config.edge_erosion_for(smoothed));
        Ok(Image::from_vec(width, height, 1, disparity).expect("one value per pixel"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{textured_pair, with_noise, Foreground, PairSpec};

    /// Mean |error| over the valid pixels within `band` px of the rectangle's left and right
    /// sides (in its rows), over all valid pixels, and the share of pixels left valid.
    fn edge_and_overall_errors(
        disparity: &Image<f32>,
        truth: &Image<f32>,
        front: &Foreground,
        band: usize,
    ) -> (f64, f64, f64) {
        let width = truth.width();
        let (mut edge, mut edge_count, mut all, mut count) = (0f64, 0usize, 0f64, 0usize);
        for (i, (&d, &t)) in disparity.data().iter().zip(truth.data()).enumerate() {
            if d <= 0.0 {
                continue;
            }
            let (x, y) = (i % width, i / width);
            let error = (d - t).abs() as f64;
            all += error;
            count += 1;
            let near = |side: usize| x.abs_diff(side) <= band;
            if y >= front.y0 && y < front.y1 && (near(front.x0) || near(front.x1)) {
                edge += error;
                edge_count += 1;
            }
        }
        (
            edge / edge_count.max(1) as f64,
            all / count.max(1) as f64,
            count as f64 / truth.data().len() as f64,
        )
    }

    #[test]
    fn on_a_noisy_pair_the_smoothed_settings_fatten_the_depth_edge_less() {
        let front = Foreground {
            x0: 60,
            y0: 24,
            x1: 120,
            y1: 96,
            disparity: 30.0,
        };
        let pair = textured_pair(&PairSpec {
            width: 192,
            height: 128,
            background: (8.0, 14.0),
            foreground: Some(front),
            seed: 5,
        });
        let (left, right) = (
            with_noise(&pair.left, 60, 1),
            with_noise(&pair.right, 60, 2),
        );
        let mut matcher = Matcher::new(Config::default());
        let new = matcher.match_pair(&left, &right).unwrap();
        assert_eq!(
            matcher.last_prefilter_sigma(),
            Some(prefilter::NOISY_PAIR_SIGMA)
        );
        // The settings before: σ 2.5, P1 6, no erosion.
        let old = match_pair(
            &left,
            &right,
            &Config {
                prefilter: Prefilter::Gaussian(2.5),
                smoothed_p1: 0,
                smoothed_edge_erosion: 0,
                ..Config::default()
            },
        )
        .unwrap();
        let new = edge_and_overall_errors(&new, &pair.truth, &front, 6);
        let old = edge_and_overall_errors(&old, &pair.truth, &front, 6);
        // Measured: within 6 px of the rectangle's sides 0.35 px now against 0.92 before, over
        // all valid pixels 0.43 against 0.60, with 45 % of the pixels valid against 46 %.
        let ((new_edge, new_all, new_valid), (old_edge, old_all, old_valid)) = (new, old);
        assert!(
            old_edge > 0.7 && new_edge < 0.5,
            "edge {new_edge} vs {old_edge}"
        );
        assert!(new_all < old_all - 0.1, "overall {new_all} vs {old_all}");
        assert!(
            new_valid > old_valid - 0.05,
            "valid {new_valid} vs {old_valid}"
        );
    }

    #[test]
    fn path_costs_in_bytes_give_the_bits_of_u16() {
        let pair = textured_pair(&PairSpec {
            width: 83,
            height: 61,
            background: (3.0, 14.0),
            foreground: Some(Foreground {
                x0: 30,
                y0: 15,
                x1: 60,
                y1: 45,
                disparity: 22.0,
            }),
            seed: 11,
        });
        // The defaults, and penalties at the edge of a byte's range, where P1 and P2 saturate.
        for (census, p1, p2) in [
            (Census::Five, 6, 96),
            (Census::Seven, 6, 96),
            (Census::Seven, 40, 207),
        ] {
            for paths in [Paths::Four, Paths::Eight] {
                let config = Config {
                    census,
                    paths,
                    p1,
                    p2,
                    ..Config::with_max_disparity(32)
                };
                assert!(<u8 as aggregate::PathCost>::fits(
                    config.census.max_cost(),
                    config.p2
                ));
                for isa in Isa::ALL.into_iter().filter(|isa| isa.is_available()) {
                    let mut matcher = Matcher::with_isa(config.clone(), isa);
                    let bytes = matcher
                        .match_pair_on(&pair.left, &pair.right, true)
                        .unwrap();
                    let wide = matcher
                        .match_pair_on(&pair.left, &pair.right, false)
                        .unwrap();
                    assert!(bytes.data().iter().any(|&d| d > 0.0));
                    let same = bytes
                        .data()
                        .iter()
                        .zip(wide.data())
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "{census:?} {paths:?} {}", isa.name());
                }
            }
        }
        // A P2 past a byte's range runs in u16.
        assert!(!<u8 as aggregate::PathCost>::fits(48, 208));
        assert!(<u8 as aggregate::PathCost>::fits(48, 207));
    }
}
