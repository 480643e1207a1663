//! The matcher's settings, one struct with the defaults documented beside each field. Costs
//! are census Hamming distances (0–24 for 5×5, 0–48 for 7×7), so P1 and P2 are in those units.

use crate::error::StereoError;
use crate::prefilter::{Prefilter, MAX_SIGMA};

/// Which aggregation paths run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Paths {
    /// Left→right, right→left and the two downward diagonals, in one top-down pass that keeps
    /// only a few rows of costs (the fast mode).
    Four,
    /// The four above and the four diagonals (Hirschmüller's 8 paths).
    Eight,
}

/// The census window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Census {
    /// 5×5: 24 comparisons per pixel.
    Five,
    /// 7×7: 48 comparisons per pixel.
    Seven,
}

impl Census {
    /// Half the window side.
    pub fn radius(self) -> usize {
        match self {
            Census::Five => 2,
            Census::Seven => 3,
        }
    }

    /// The largest matching cost (every comparison differs).
    pub fn max_cost(self) -> u16 {
        let side = 2 * self.radius() + 1;
        (side * side - 1) as u16
    }
}

/// Every parameter of the semi-global matcher.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Smoothing of both images before the census ([`crate::prefilter`]). Default
    /// [`Prefilter::Auto`]: measured per pair, so noisy renders are smoothed and clean pairs not.
    pub prefilter: Prefilter,
    /// Disparities searched: `0 ≤ d < max_disparity` (OpenCV's `numDisparities`). Default 64.
    pub max_disparity: usize,
    /// Census window of the matching cost. Default 7×7.
    pub census: Census,
    /// Aggregation paths. Default 8.
    pub paths: Paths,
    /// Penalty of a ±1 disparity step between neighbours along a path. Default 6.
    pub p1: u16,
    /// Penalty of a larger jump on a flat intensity (at most 4000). Default 96.
    pub p2: u16,
    /// Intensity step (0–255) across which P2 halves: `P2' = max(P1, P2·s / (s + |ΔI|))`, so
    /// disparity may jump more cheaply at image edges. 0 keeps P2 constant. Default 16.
    pub p2_intensity_scale: u16,
    /// A pixel is kept only if its best aggregated cost beats every cost more than 1 px away by
    /// this percentage (OpenCV's `uniquenessRatio`). Default 5.
    pub uniqueness: u16,
    /// The uniqueness, percent, on pairs the prefilter smooths (the larger of this and
    /// `uniqueness` applies). Smoothing keeps noise from deciding the census but also blurs
    /// depth edges, so more winners there are near-ties one or two pixels off: on Blender renders
    /// (48 samples, 192×128) a margin of 40 kept 55 % of the pixels valid instead of 76 %, and
    /// their mean error fell from 0.75 px to 0.59 px, with bad-2 still at 48 % where OpenCV's SGBM
    /// has 58 %. Clean pairs are not smoothed by default and keep `uniqueness`. Default 40.
    pub smoothed_uniqueness: u16,
    /// Largest difference, px, between the left disparity and the right image's disparity at the
    /// matched pixel; larger is marked invalid (occlusions, mismatches). `None` turns the
    /// left–right check off. Default 1.
    pub lr_max_diff: Option<u16>,
    /// Parabola fit through the best cost and its neighbours. Default on.
    pub subpixel: bool,
    /// Connected regions (4-neighbours within `speckle_max_diff`) smaller than this many pixels
    /// are marked invalid; 0 turns it off. Default 100.
    pub speckle_size: usize,
    /// Largest disparity difference, px, between neighbours of one speckle region. Default 1.
    pub speckle_max_diff: f32,
    /// Radius of the median over valid neighbours (1 = 3×3; 0 turns it off). Default 1.
    pub median_radius: usize,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            prefilter: Prefilter::Auto,
            max_disparity: 64,
            census: Census::Seven,
            paths: Paths::Eight,
            p1: 6,
            p2: 96,
            p2_intensity_scale: 16,
            uniqueness: 5,
            smoothed_uniqueness: 40,
            lr_max_diff: Some(1),
            subpixel: true,
            speckle_size: 100,
            speckle_max_diff: 1.0,
            median_radius: 1,
        }
    }
}

/// Largest supported disparity range (costs index disparities in u16 arithmetic).
pub const MAX_DISPARITY_RANGE: usize = 1024;

impl Config {
    /// The defaults with `max_disparity` set.
    pub fn with_max_disparity(max_disparity: usize) -> Self {
        Self {
            max_disparity,
            ..Self::default()
        }
    }

    /// The bytes [`crate::Matcher::match_pair`] allocates for a `width`×`height` pair: for eight
    /// paths the whole-image volumes, the costs (u8) and one lane's stored path sums (u16), three
    /// bytes per pixel and disparity, and each lane's sums of the rows in flight; for four, the
    /// costs and sums of the rows in flight; plus each pixel's census codes of both images,
    /// greyscale copies, the disparity map, its filtered copy and the speckle labels.
    pub fn memory_bytes(&self, width: usize, height: usize) -> u64 {
        use crate::pipeline::{BLOCK_ROWS, RING};
        let (width, height) = (width as u64, height as u64);
        let in_flight = (RING * BLOCK_ROWS) as u64;
        // Bytes per pixel row and disparity, summed over the rows that hold them.
        let row_bytes = match self.paths {
            Paths::Four => height.min(in_flight).saturating_mul(3),
            Paths::Eight => height
                .saturating_mul(3)
                .saturating_add(height.min(2 * in_flight).saturating_mul(2)),
        };
        let volume = width
            .saturating_mul(row_bytes)
            .saturating_mul(self.max_disparity as u64);
        let per_pixel = 2 * 8 + 2 + 3 * 4;
        volume.saturating_add(width.saturating_mul(height).saturating_mul(per_pixel))
    }

    /// Refuses settings the matcher cannot honour, naming the setting.
    pub fn validate(&self) -> Result<(), StereoError> {
        if self.max_disparity == 0 {
            return Err(StereoError::EmptyDisparityRange);
        }
        if self.max_disparity > MAX_DISPARITY_RANGE {
            return Err(StereoError::DisparityRangeTooLarge(self.max_disparity));
        }
        let setting = |name, value: String, why| Err(StereoError::Setting { name, value, why });
        if let Prefilter::Gaussian(sigma) = self.prefilter {
            if !(sigma > 0.0 && sigma <= MAX_SIGMA) {
                return setting(
                    "prefilter",
                    sigma.to_string(),
                    "a σ above 0 and at most 8 px",
                );
            }
        }
        if self.p2 > 4000 {
            return setting("p2", self.p2.to_string(), "at most 4000");
        }
        if self.p1 > self.p2 {
            return setting("p1", self.p1.to_string(), "must not exceed p2");
        }
        if self.uniqueness >= 100 {
            return setting(
                "uniqueness",
                self.uniqueness.to_string(),
                "a percentage below 100",
            );
        }
        if self.smoothed_uniqueness >= 100 {
            return setting(
                "smoothed_uniqueness",
                self.smoothed_uniqueness.to_string(),
                "a percentage below 100",
            );
        }
        if !(self.speckle_max_diff.is_finite() && self.speckle_max_diff >= 0.0) {
            return setting(
                "speckle_max_diff",
                self.speckle_max_diff.to_string(),
                "a finite, non-negative number of pixels",
            );
        }
        if self.median_radius > 3 {
            return setting("median_radius", self.median_radius.to_string(), "0 to 3");
        }
        Ok(())
    }

    /// The uniqueness margin for a pair smoothed by the prefilter (`smoothed`) or not.
    pub fn uniqueness_for(&self, smoothed: bool) -> u16 {
        if smoothed {
            self.uniqueness.max(self.smoothed_uniqueness)
        } else {
            self.uniqueness
        }
    }

    /// The per-path P2 for every intensity step 0–255 (the adaptive penalty as a table, so the
    /// aggregation loop does no division).
    pub(crate) fn p2_table(&self) -> [u16; 256] {
        let mut table = [self.p2; 256];
        if self.p2_intensity_scale > 0 {
            let scale = self.p2_intensity_scale as u32;
            for (step, p2) in table.iter_mut().enumerate() {
                let adapted = (self.p2 as u32 * scale) / (scale + step as u32);
                *p2 = (adapted as u16).max(self.p1);
            }
        }
        table
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothed_pairs_get_the_stricter_uniqueness_and_it_is_checked() {
        let config = Config::default();
        assert_eq!(config.uniqueness_for(false), 5);
        assert_eq!(config.uniqueness_for(true), 40);
        // Whichever is stricter applies.
        let strict = Config {
            uniqueness: 60,
            ..Config::default()
        };
        assert_eq!(strict.uniqueness_for(true), 60);
        let broken = Config {
            smoothed_uniqueness: 100,
            ..Config::default()
        };
        let error = broken.validate().unwrap_err().to_string();
        assert!(error.contains("smoothed_uniqueness"), "{error}");
    }

    #[test]
    fn memory_grows_with_the_disparity_range_and_eight_paths_keep_whole_volumes() {
        let eight = Config::with_max_disparity(64);
        let four = Config {
            paths: Paths::Four,
            ..eight.clone()
        };
        // 640x480x64 disparities, three bytes each (costs and stored sums), dominates the
        // per-pixel maps and the rows in flight.
        let volume = 640 * 480 * 64 * 3;
        assert!(eight.memory_bytes(640, 480) > volume);
        assert!(eight.memory_bytes(640, 480) < volume + 640 * 480 * 64);
        // Four paths keep three blocks of rows, so the per-pixel maps dominate.
        assert!(four.memory_bytes(640, 480) < eight.memory_bytes(640, 480) / 5);
        let wider = Config::with_max_disparity(128);
        assert!(wider.memory_bytes(640, 480) > eight.memory_bytes(640, 480) * 18 / 10);
        // No overflow at the largest sides a size argument allows.
        let huge = Config::with_max_disparity(MAX_DISPARITY_RANGE).memory_bytes(65_536, 65_536);
        assert!(huge > 1 << 43, "{huge}");
    }
}
