//! Per-pixel accuracy against ground truth (docs/method.md §5). RAE, RMS, RMS(log) and δ1–3 pool every
//! valid pixel of every frame; SD(L1) is the sample standard deviation (n − 1) over frames of
//! each frame's mean L1 error. A pixel counts where the prediction is valid and the ground
//! truth is valid and within the depth limit.

use crate::masks::DepthLimits;
use serde::{Deserialize, Serialize};
use tcod_geometry::DepthMap;

/// The spatial metrics of a sequence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpatialMetrics {
    /// Mean `|d − g| / g`.
    pub rae: f64,
    /// `sqrt(mean (d − g)²)`, metres.
    pub rms: f64,
    /// `sqrt(mean (ln d − ln g)²)`.
    pub rms_log: f64,
    /// Fractions with `max(d/g, g/d) < 1.25^k`, k = 1, 2, 3.
    pub d1: f64,
    pub d2: f64,
    pub d3: f64,
    /// Sample standard deviation over frames of the per-frame mean `|d − g|`; `None` with fewer
    /// than two scored frames.
    pub sd_l1: Option<f64>,
    /// Pixels pooled.
    pub pixels: usize,
}

/// Sums over valid pixels, fed one frame at a time.
#[derive(Clone, Debug, Default)]
pub struct SpatialAccumulator {
    pixels: usize,
    relative_sum: f64,
    squared_sum: f64,
    log_squared_sum: f64,
    within: [usize; 3],
    frame_l1: Vec<f64>,
}

impl SpatialAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one frame; returns how many of its pixels were valid. A frame with no valid pixel
    /// adds nothing (and no per-frame L1 value).
    pub fn add_frame(
        &mut self,
        prediction: &DepthMap,
        truth: &DepthMap,
        limits: &DepthLimits,
    ) -> usize {
        assert_eq!(
            prediction.size(),
            truth.size(),
            "prediction and ground truth share a grid"
        );
        let (mut count, mut l1) = (0usize, 0.0f64);
        for (&d, &g) in prediction.data().iter().zip(truth.data()) {
            if !(limits.accepts_prediction(d) && limits.accepts_truth(g)) {
                continue;
            }
            let (d, g) = (d as f64, g as f64);
            let error = (d - g).abs();
            l1 += error;
            self.relative_sum += error / g;
            self.squared_sum += error * error;
            self.log_squared_sum += (d.ln() - g.ln()).powi(2);
            let ratio = (d / g).max(g / d);
            for (k, within) in self.within.iter_mut().enumerate() {
                if ratio < 1.25f64.powi(k as i32 + 1) {
                    *within += 1;
                }
            }
            count += 1;
        }
        if count > 0 {
            self.pixels += count;
            self.frame_l1.push(l1 / count as f64);
        }
        count
    }

    /// The metrics, `None` when no valid pixel was seen.
    pub fn finish(&self) -> Option<SpatialMetrics> {
        if self.pixels == 0 {
            return None;
        }
        let n = self.pixels as f64;
        Some(SpatialMetrics {
            rae: self.relative_sum / n,
            rms: (self.squared_sum / n).sqrt(),
            rms_log: (self.log_squared_sum / n).sqrt(),
            d1: self.within[0] as f64 / n,
            d2: self.within[1] as f64 / n,
            d3: self.within[2] as f64 / n,
            sd_l1: sample_std(&self.frame_l1),
            pixels: self.pixels,
        })
    }
}

/// Standard deviation with the n − 1 denominator; `None` for fewer than two values.
pub fn sample_std(values: &[f64]) -> Option<f64> {
    if values.len() < 2 {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let squares: f64 = values.iter().map(|v| (v - mean).powi(2)).sum();
    Some((squares / (n - 1.0)).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_geometry::Image;

    #[test]
    fn a_constant_offset_gives_known_errors() {
        let truth = Image::from_fn(8, 4, 1, |x, _, _| 1.0 + x as f32 * 0.5);
        let prediction = truth.map(|&g| g + 0.1);
        let mut acc = SpatialAccumulator::new();
        assert_eq!(
            acc.add_frame(&prediction, &truth, &DepthLimits::default()),
            32
        );
        let m = acc.finish().unwrap();
        let expected_rae: f64 = (0..8).map(|x| 0.1 / (1.0 + x as f64 * 0.5)).sum::<f64>() / 8.0;
        assert!((m.rae - expected_rae).abs() < 1e-6);
        assert!((m.rms - 0.1).abs() < 1e-6);
        let expected_log: f64 = ((0..8)
            .map(|x| {
                ((1.1 + x as f64 * 0.5) / (1.0 + x as f64 * 0.5))
                    .ln()
                    .powi(2)
            })
            .sum::<f64>()
            / 8.0)
            .sqrt();
        assert!((m.rms_log - expected_log).abs() < 1e-6);
        assert_eq!((m.d1, m.d2, m.d3), (1.0, 1.0, 1.0));
        assert_eq!(m.sd_l1, None);
    }

    #[test]
    fn a_known_fraction_of_bad_pixels_sets_the_deltas() {
        // 10 pixels: 5 exact, 2 at ratio 1.3 (fail δ1), 2 at 1.6 (fail δ2), 1 at 2.0 (fails all).
        let truth = Image::filled(10, 1, 1, 2.0f32);
        let ratios = [1.0, 1.0, 1.0, 1.0, 1.0, 1.3, 1.0 / 1.3, 1.6, 1.6, 0.5];
        let prediction = Image::from_fn(10, 1, 1, |x, _, _| 2.0 * ratios[x] as f32);
        let mut acc = SpatialAccumulator::new();
        acc.add_frame(&prediction, &truth, &DepthLimits::default());
        let m = acc.finish().unwrap();
        assert!((m.d1 - 0.5).abs() < 1e-12);
        assert!((m.d2 - 0.7).abs() < 1e-12);
        assert!((m.d3 - 0.9).abs() < 1e-12);
    }

    #[test]
    fn invalid_and_far_pixels_are_skipped_and_frames_pool() {
        let truth = Image::from_fn(4, 1, 1, |x, _, _| [1.0, 2.0, 40.0, 0.0][x]);
        let prediction = Image::from_fn(4, 1, 1, |x, _, _| [1.5, f32::NAN, 40.0, 3.0][x]);
        let mut acc = SpatialAccumulator::new();
        assert_eq!(
            acc.add_frame(&prediction, &truth, &DepthLimits::new(Some(30.0))),
            1
        );
        // A far prediction is scored (and penalised) where the ground truth is near.
        let near = Image::filled(1, 1, 1, 10.0f32);
        let mut far = SpatialAccumulator::new();
        let limits = DepthLimits::new(Some(30.0));
        assert_eq!(far.add_frame(&near.map(|_| 50.0), &near, &limits), 1);
        assert!((far.finish().unwrap().rms - 40.0).abs() < 1e-9);
        // A second frame with error 0.1 everywhere; pooling weighs pixels, not frames.
        let flat = Image::filled(4, 1, 1, 1.0f32);
        acc.add_frame(
            &flat.map(|&d| d + 0.1),
            &flat,
            &DepthLimits::new(Some(30.0)),
        );
        let m = acc.finish().unwrap();
        assert_eq!(m.pixels, 5);
        assert!((m.rms - ((0.25 + 4.0 * 0.01) / 5.0f64).sqrt()).abs() < 1e-6);
        // Per-frame L1 values 0.5 and 0.1: sample std = 0.4/√2.
        assert!((m.sd_l1.unwrap() - 0.4 / 2f64.sqrt()).abs() < 1e-6);
        assert!(SpatialAccumulator::new().finish().is_none());
    }

    #[test]
    fn sample_std_uses_n_minus_one() {
        assert!((sample_std(&[1.0, 2.0, 3.0, 4.0]).unwrap() - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(sample_std(&[1.0]), None);
    }
}
