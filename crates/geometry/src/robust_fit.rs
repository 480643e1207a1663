//! A robust least-squares `y ≈ scale·x + shift` over a few hundred samples with outliers: how a
//! monocular estimate's inverse depth (x) is scaled to sparse points (y = 1 / their z).
//!
//! 1. A start that outliers cannot move: Siegel's repeated median (the slope is the median over
//!    samples of the median slope to every other sample; 50 % breakdown), the shift the median
//!    of `y − scale·x`.
//! 2. Inliers are the samples whose residual is within `threshold` robust standard deviations
//!    (1.4826 · the median absolute residual; never below a tiny floor relative to `y`, so
//!    noise-free samples stay inliers), and ordinary least squares over them gives the fit;
//!    repeated until the inlier set stops changing.
//!
//! Repeated medians cost O(n²): fine for the points one frame observes (hundreds to a few
//! thousand); callers subsample beyond [`MAX_ROBUST_SAMPLES`].

use crate::alignment::ScaleShift;
use serde::{Deserialize, Serialize};

/// The most samples the O(n²) start looks at (evenly strided beyond it).
pub const MAX_ROBUST_SAMPLES: usize = 2000;
/// A normal distribution's standard deviation per median absolute deviation.
const MAD_TO_SIGMA: f64 = 1.4826;

/// How outliers are told apart.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustFitOptions {
    /// Inliers lie within this many robust standard deviations of the fit.
    pub threshold: f64,
    /// The fewest inliers a fit may rest on.
    pub min_samples: usize,
    /// The most refits of the inlier set.
    pub iterations: usize,
}

impl Default for RobustFitOptions {
    fn default() -> Self {
        Self {
            threshold: 3.0,
            min_samples: 10,
            iterations: 10,
        }
    }
}

/// A fit with what it rests on.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobustFit {
    pub fit: ScaleShift,
    pub samples: usize,
    pub inliers: usize,
    /// Root mean square of the inliers' residuals `y − fit(x)`.
    pub rms_residual: f64,
}

/// The median of `values` (reordered); `None` when empty.
fn median(values: &mut [f64]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mid = values.len() / 2;
    let (_, upper, _) = values.select_nth_unstable_by(mid, f64::total_cmp);
    let upper = *upper;
    if values.len() % 2 == 1 {
        return Some(upper);
    }
    let lower = values[..mid].iter().copied().fold(f64::MIN, f64::max);
    Some(0.5 * (lower + upper))
}

/// Siegel's repeated-median line.
fn repeated_median(x: &[f64], y: &[f64]) -> Option<ScaleShift> {
    let mut per_sample = Vec::with_capacity(x.len());
    let mut slopes = Vec::with_capacity(x.len());
    for i in 0..x.len() {
        slopes.clear();
        slopes.extend(
            (0..x.len())
                .filter(|&j| j != i && x[j] != x[i])
                .map(|j| (y[j] - y[i]) / (x[j] - x[i])),
        );
        if let Some(m) = median(&mut slopes) {
            per_sample.push(m);
        }
    }
    let scale = median(&mut per_sample)?;
    let mut offsets: Vec<f64> = x.iter().zip(y).map(|(&x, &y)| y - scale * x).collect();
    Some(ScaleShift {
        scale,
        shift: median(&mut offsets)?,
    })
}

/// Ordinary least squares over the chosen samples.
fn least_squares(x: &[f64], y: &[f64], chosen: &[bool]) -> Option<ScaleShift> {
    let n = chosen.iter().filter(|&&c| c).count();
    if n < 2 {
        return None;
    }
    let pick = |v: &[f64]| -> f64 {
        v.iter()
            .zip(chosen)
            .filter(|(_, &c)| c)
            .map(|(v, _)| v)
            .sum::<f64>()
            / n as f64
    };
    let (mx, my) = (pick(x), pick(y));
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for ((&x, &y), _) in x.iter().zip(y).zip(chosen).filter(|(_, &c)| c) {
        sxx += (x - mx) * (x - mx);
        sxy += (x - mx) * (y - my);
    }
    if sxx <= 0.0 || !sxx.is_finite() {
        return None;
    }
    let scale = sxy / sxx;
    Some(ScaleShift {
        scale,
        shift: my - scale * mx,
    })
}

/// The robust fit of `y ≈ scale·x + shift`; `None` with fewer than `options.min_samples`
/// samples or inliers, or when `x` does not vary over them.
pub fn fit_robust_scale_shift(
    x: &[f64],
    y: &[f64],
    options: &RobustFitOptions,
) -> Option<RobustFit> {
    assert_eq!(x.len(), y.len(), "one y per x");
    let n = x.len();
    if n < options.min_samples.max(2) {
        return None;
    }
    let stride = n.div_ceil(MAX_ROBUST_SAMPLES);
    let (sx, sy): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .step_by(stride)
        .map(|(a, b)| (*a, *b))
        .unzip();
    let mut fit = repeated_median(&sx, &sy)?;
    let mut magnitudes: Vec<f64> = y.iter().map(|v| v.abs()).collect();
    let floor = 1e-9
        * median(&mut magnitudes)
            .unwrap_or(1.0)
            .max(f64::MIN_POSITIVE);
    let mut inliers = vec![false; n];
    for _ in 0..options.iterations.max(1) {
        let residuals: Vec<f64> = x.iter().zip(y).map(|(&x, &y)| y - fit.apply(x)).collect();
        let mut absolute: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
        let sigma = MAD_TO_SIGMA * median(&mut absolute).expect("n ≥ 2");
        let tolerance = (options.threshold * sigma).max(floor);
        let chosen: Vec<bool> = residuals.iter().map(|r| r.abs() <= tolerance).collect();
        if chosen.iter().filter(|&&c| c).count() < options.min_samples.max(2) {
            return None;
        }
        let refit = least_squares(x, y, &chosen)?;
        let settled = chosen == inliers;
        inliers = chosen;
        fit = refit;
        if settled {
            break;
        }
    }
    let (sum, count) = x
        .iter()
        .zip(y)
        .zip(&inliers)
        .filter(|(_, &c)| c)
        .fold((0.0, 0usize), |(s, c), ((&x, &y), _)| {
            (s + (y - fit.apply(x)).powi(2), c + 1)
        });
    Some(RobustFit {
        fit,
        samples: n,
        inliers: count,
        rms_residual: (sum / count as f64).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn line(n: usize, truth: ScaleShift) -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..n)
            .map(|i| 0.2 + 0.8 * (i as f64 * 0.618).fract())
            .collect();
        let y = x.iter().map(|&x| truth.apply(x)).collect();
        (x, y)
    }

    #[test]
    fn noise_free_samples_give_the_exact_fit() {
        let truth = ScaleShift {
            scale: 1.7,
            shift: -0.05,
        };
        let (x, y) = line(200, truth);
        let fit = fit_robust_scale_shift(&x, &y, &RobustFitOptions::default()).unwrap();
        assert!(
            (fit.fit.scale - 1.7).abs() < 1e-12 && (fit.fit.shift + 0.05).abs() < 1e-12,
            "{fit:?}"
        );
        assert_eq!((fit.inliers, fit.samples), (200, 200));
        assert!(fit.rms_residual < 1e-12);
    }

    #[test]
    fn thirty_percent_outliers_are_rejected() {
        let truth = ScaleShift {
            scale: 0.6,
            shift: 0.12,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (x, mut y) = line(300, truth);
        for (i, y) in y.iter_mut().enumerate() {
            *y += rng.gen_range(-1e-3..1e-3);
            // Every third-ish sample (30 %) far off, all on one side, as occluded points are.
            if i % 10 < 3 {
                *y += rng.gen_range(0.2..1.0);
            }
        }
        let fit = fit_robust_scale_shift(&x, &y, &RobustFitOptions::default()).unwrap();
        assert!((fit.fit.scale - 0.6).abs() < 5e-3, "{fit:?}");
        assert!((fit.fit.shift - 0.12).abs() < 3e-3, "{fit:?}");
        assert!((200..=215).contains(&fit.inliers), "{fit:?}");
        // Plain least squares is far off on the same samples.
        let all = vec![true; x.len()];
        let plain = least_squares(&x, &y, &all).unwrap();
        assert!((plain.shift - 0.12).abs() > 0.05, "{plain:?}");
    }

    #[test]
    fn too_few_samples_or_a_constant_x_give_no_fit() {
        let options = RobustFitOptions {
            min_samples: 10,
            ..RobustFitOptions::default()
        };
        let (x, y) = line(9, ScaleShift::IDENTITY);
        assert!(fit_robust_scale_shift(&x, &y, &options).is_none());
        let (x, y) = line(10, ScaleShift::IDENTITY);
        assert!(fit_robust_scale_shift(&x, &y, &options).is_some());
        assert!(fit_robust_scale_shift(&[0.5; 20], &[1.0; 20], &options).is_none());
    }
}
