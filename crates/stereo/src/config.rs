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
    /// P1 on pairs the prefilter smooths (the larger of this and `p1` applies, but never more
    /// than `p2`).
    /// The blur leaves the costs of neighbouring disparities nearly equal, so a stiffer ±1 step
    /// keeps surfaces from wandering by a pixel: on Blender renders smoothed by σ = 2 px, 12
    /// instead of 6 took the mean error from 0.56 to 0.52 px (192×128, 48 samples) and from 0.67
    /// to 0.63 px (128×96, 16 samples) while bad-2 fell by 3–4 points; 20 and 28 did no better
    /// once [`Config::smoothed_edge_erosion`] runs. Clean pairs keep `p1`. Default 12.
    pub smoothed_p1: u16,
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
    /// Pixels invalidated, on pairs the prefilter smooths, on the raised side of each hole of the
    /// map: along every row and then every column, where the valid pixels on the two sides of a
    /// run of invalid ones differ by more than [`crate::refine::EROSION_MIN_STEP`] px, this many
    /// pixels next to the hole on the side with the larger disparity become invalid. The blur
    /// and the census window carry a nearer surface's disparity onto the background beside it
    /// (edge fattening), and the left–right check and the speckle filter leave the hole at the
    /// occlusion or the mismatch beyond it, so the fattened strip is the one next to the hole on
    /// the nearer side. On the 128×96 renders (16 samples, 4 × 12 frames) 8 px took the mean
    /// error from 0.63 to 0.52 px (OpenCV's SGBM: 0.55) for 5 points of bad-2 (49.9 → 54.9 %;
    /// OpenCV 76 %); 4 px gave 0.55, 10 px 0.52 for a further point. 0 turns it off. Default 8.
    pub smoothed_edge_erosion: usize,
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
            smoothed_p1: 12,
            p2: 96,
            p2_intensity_scale: 16,
            uniqueness: 5,
            smoothed_uniqueness: 40,
            smoothed_edge_erosion: 8,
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

    /// P1 for a pair smoothed by the prefilter (`smoothed`) or not.
    pub fn p1_for(&self, smoothed: bool) -> u16 {
        if smoothed {
            self.p1.max(self.smoothed_p1).min(self.p2)
        } else {
            self.p1
        }
    }

    /// The pixels [`crate::refine::erode_raised_sides`] takes off a pair smoothed by the
    /// prefilter (`smoothed`) or not (none).
    pub fn edge_erosion_for(&self, smoothed: bool) -> usize {
        if smoothed {
            self.smoothed_edge_erosion
        } else {
            0
        }
    }

    /// The per-path P2 for every intensity step 0–255, never below `p1` (the adaptive penalty as
    /// a table, so the aggregation loop does no division).
    pub(crate) fn p2_table(&self, p1: u16) -> [u16; 256] {
        let mut table = [self.p2; 256];
        if self.p2_intensity_scale > 0 {
            let scale = self.p2_intensity_scale as u32;
            for (step, p2) in table.iter_mut().enumerate() {
                let adapted = (self.p2 as u32 * scale) / (scale + step as u32);
                *p2 = (adapted as u16).max(p1);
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
    fn smoothed_pairs_get_the_stiffer_p1_and_the_edge_erosion_and_clean_ones_do_not() {
        let config = Config::default();
        assert_eq!((config.p1_for(false), config.p1_for(true)), (6, 12));
        assert_eq!(config.edge_erosion_for(false), 0);
        assert_eq!(config.edge_erosion_for(true), 8);
        let stiff = Config {
            p1: 20,
            ..Config::default()
        };
        assert_eq!(stiff.p1_for(true), 20);
        // The P2 table never drops below the P1 that runs.
        assert!(config.p2_table(12).iter().all(|&p2| p2 >= 12));
        assert_eq!(config.p2_table(6), config.p2_table(config.p1));
        // Never above P2, which a caller may set below the smoothed P1.
        let low = Config {
            p1: 4,
            p2: 10,
            ..Config::default()
        };
        assert!(low.validate().is_ok());
        assert_eq!(low.p1_for(true), 10);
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
