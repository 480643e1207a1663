//! Per-frame alignment of monocular predictions (docs/method.md §5): before scoring, each predicted frame
//! is mapped by the least-squares scale (and shift) **in inverse depth** that best matches the
//! ground truth over the pixels where both are valid: minimise `Σ (s·(1/d) + b − 1/g)²`, then
//! `d' = 1 / (s/d + b)`. Where `s/d + b ≤ 0` the aligned depth is invalid (0).

use crate::masks::DepthLimits;
use serde::{Deserialize, Serialize};
use tcod_geometry::alignment::{fit_scale, fit_scale_shift};
use tcod_geometry::DepthMap;

/// How predictions are aligned to the ground truth before scoring.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Alignment {
    /// Metric predictions (stereo, fused): scored as they are.
    #[default]
    None,
    /// A per-frame scale in inverse depth.
    Scale,
    /// A per-frame scale and shift in inverse depth (monocular predictions).
    ScaleShift,
}

impl Alignment {
    pub fn name(&self) -> &'static str {
        match self {
            Alignment::None => "none",
            Alignment::Scale => "scale",
            Alignment::ScaleShift => "scale-shift",
        }
    }
}

impl std::str::FromStr for Alignment {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "none" => Ok(Alignment::None),
            "scale" => Ok(Alignment::Scale),
            "scale-shift" => Ok(Alignment::ScaleShift),
            other => Err(format!(
                "unknown alignment `{other}` (expected none, scale or scale-shift)"
            )),
        }
    }
}

/// The fitted map `1/d' = scale/d + shift`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct InverseDepthFit {
    pub scale: f64,
    pub shift: f64,
}

/// Why a frame could not be aligned.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AlignError {
    #[error("alignment needs {needed} pixels where prediction and ground truth are both valid, found {found}")]
    TooFewPixels { needed: usize, found: usize },
    #[error("alignment is degenerate: the prediction's inverse depth is constant (or zero) over the valid pixels")]
    Degenerate,
}

/// Fits the alignment of `prediction` to `truth` over pixels where both are valid (the least
/// squares itself is `tcod_geometry::alignment`'s).
pub fn fit_inverse_depth(
    prediction: &DepthMap,
    truth: &DepthMap,
    mode: Alignment,
    limits: &DepthLimits,
) -> Result<InverseDepthFit, AlignError> {
    assert_eq!(
        prediction.size(),
        truth.size(),
        "prediction and ground truth share a grid"
    );
    let inverse = |map: &DepthMap| -> Vec<f32> { map.data().iter().map(|&d| 1.0 / d).collect() };
    let mask: Vec<bool> = prediction
        .data()
        .iter()
        .zip(truth.data())
        .map(|(&d, &g)| limits.accepts_prediction(d) && limits.accepts_truth(g))
        .collect();
    let found = mask.iter().filter(|&&m| m).count();
    let (x, y) = (inverse(prediction), inverse(truth));
    match mode {
        Alignment::None => Ok(InverseDepthFit {
            scale: 1.0,
            shift: 0.0,
        }),
        Alignment::Scale => {
            if found < 1 {
                return Err(AlignError::TooFewPixels { needed: 1, found });
            }
            let scale = fit_scale(&x, &y, &mask).ok_or(AlignError::Degenerate)?;
            Ok(InverseDepthFit { scale, shift: 0.0 })
        }
        Alignment::ScaleShift => {
            if found < 2 {
                return Err(AlignError::TooFewPixels { needed: 2, found });
            }
            let fit = fit_scale_shift(&x, &y, &mask).ok_or(AlignError::Degenerate)?;
            Ok(InverseDepthFit {
                scale: fit.scale,
                shift: fit.shift,
            })
        }
    }
}

/// Applies a fit to a depth map; invalid inputs and non-positive aligned inverse depths give 0.
pub fn apply_inverse_depth_fit(prediction: &DepthMap, fit: &InverseDepthFit) -> DepthMap {
    prediction.map(|&d| {
        if !tcod_geometry::is_valid_depth(d) {
            return 0.0;
        }
        let inverse = fit.scale / d as f64 + fit.shift;
        if inverse > 0.0 {
            (1.0 / inverse) as f32
        } else {
            0.0
        }
    })
}

/// Fits and applies in one step; `Alignment::None` returns the prediction unchanged.
pub fn align_to_truth(
    prediction: &DepthMap,
    truth: &DepthMap,
    mode: Alignment,
    limits: &DepthLimits,
) -> Result<(DepthMap, InverseDepthFit), AlignError> {
    if mode == Alignment::None {
        return Ok((
            prediction.clone(),
            InverseDepthFit {
                scale: 1.0,
                shift: 0.0,
            },
        ));
    }
    let fit = fit_inverse_depth(prediction, truth, mode, limits)?;
    Ok((apply_inverse_depth_fit(prediction, &fit), fit))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_geometry::Image;

    fn truth() -> DepthMap {
        Image::from_fn(12, 9, 1, |x, y, _| 1.0 + 0.2 * x as f32 + 0.1 * y as f32)
    }

    #[test]
    fn recovers_a_known_scale_and_shift() {
        let g = truth();
        // 1/d = (1/g − 0.05) / 2.5, i.e. the truth is s = 2.5, b = 0.05 away.
        let mut d = g.map(|&g| (1.0 / ((1.0 / g as f64 - 0.05) / 2.5)) as f32);
        d.set(0, 0, 0, 0.0); // a hole does not disturb the fit
        let (aligned, fit) =
            align_to_truth(&d, &g, Alignment::ScaleShift, &DepthLimits::default()).unwrap();
        assert!(
            (fit.scale - 2.5).abs() < 1e-4 && (fit.shift - 0.05).abs() < 1e-5,
            "{fit:?}"
        );
        assert_eq!(aligned.get(0, 0, 0), 0.0);
        for i in 1..g.pixel_count() {
            assert!((aligned.data()[i] - g.data()[i]).abs() < 1e-4);
        }
    }

    #[test]
    fn scale_only_recovers_a_pure_scale() {
        let g = truth();
        let d = g.map(|&g| g * 0.4);
        let fit = fit_inverse_depth(&d, &g, Alignment::Scale, &DepthLimits::default()).unwrap();
        assert!((fit.scale - 0.4).abs() < 1e-6 && fit.shift == 0.0);
        let none = align_to_truth(&d, &g, Alignment::None, &DepthLimits::default()).unwrap();
        assert_eq!(none.0, d);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let g = truth();
        let flat = Image::filled(12, 9, 1, 3.0f32);
        assert_eq!(
            fit_inverse_depth(&flat, &g, Alignment::ScaleShift, &DepthLimits::default()),
            Err(AlignError::Degenerate)
        );
        let empty = Image::filled(12, 9, 1, 0.0f32);
        assert_eq!(
            fit_inverse_depth(&empty, &g, Alignment::Scale, &DepthLimits::default()),
            Err(AlignError::TooFewPixels {
                needed: 1,
                found: 0
            })
        );
        assert_eq!(
            "scale-shift".parse::<Alignment>(),
            Ok(Alignment::ScaleShift)
        );
        assert!("affine".parse::<Alignment>().is_err());
    }
}
