//! Optional tiled scale-and-shift alignment of `d_t` to the static part of the prior
//! (docs/method.md §1, for monocular input whose scale drifts from frame to frame).
//!
//! The fit is least squares in inverse depth, `scale·(1/d_t) + shift ≈ 1/d_p`, per tile with
//! bilinear blending of the tile factors (the geometry crate's `fit_tiled_scale_shift`), over
//! the static pixels: α below the static threshold and both depths valid. Pixels whose aligned
//! inverse depth is not positive become invalid. Without enough static pixels `d_t` is kept.

use crate::config::FusionConfig;
use tcod_geometry::alignment::fit_tiled_scale_shift;
use tcod_geometry::{is_valid_depth, DepthMap, Image};

/// `d_t` aligned to `d_p` over the static pixels.
pub fn align_to_static_prior(
    depth: &DepthMap,
    prior_depth: &DepthMap,
    alpha: &Image<f32>,
    config: &FusionConfig,
) -> DepthMap {
    let inverse = |d: &f32| {
        if is_valid_depth(*d) {
            1.0 / *d
        } else {
            f32::NAN
        }
    };
    let observed = depth.map(inverse);
    let prior = prior_depth.map(inverse);
    let mask: Vec<bool> = alpha
        .data()
        .iter()
        .zip(depth.data().iter().zip(prior_depth.data()))
        .map(|(&a, (&d, &p))| {
            a < config.static_alpha_threshold && is_valid_depth(d) && is_valid_depth(p)
        })
        .collect();
    let Some(field) =
        fit_tiled_scale_shift(&observed, &prior, &mask, &config.scale_alignment.tiling())
    else {
        return depth.clone();
    };
    field.apply(&observed).map(|&v| {
        if v > 0.0 && v.is_finite() {
            1.0 / v
        } else {
            0.0
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_estimate_is_brought_back_to_the_static_prior() {
        let prior = Image::from_fn(64, 48, 1, |x, y, _| 2.0 + 0.02 * x as f32 + 0.01 * y as f32);
        // Monocular-like error: an affine change of inverse depth, plus one invalid pixel.
        let mut depth = prior.map(|&d| 1.0 / (0.7 / d + 0.05));
        depth.set(3, 3, 0, 0.0);
        let mut alpha = Image::filled(64, 48, 1, 0.1f32);
        // A "moving" region with a wrong depth must not take part in the fit.
        for y in 10..20 {
            for x in 10..20 {
                alpha.set(x, y, 0, 0.9);
                depth.set(x, y, 0, 0.5);
            }
        }
        let config = FusionConfig::default();
        let aligned = align_to_static_prior(&depth, &prior, &alpha, &config);
        for y in 0..48 {
            for x in 0..64 {
                let (a, p) = (aligned.get(x, y, 0), prior.get(x, y, 0));
                if (x, y) == (3, 3) {
                    assert_eq!(a, 0.0);
                } else if !(10..20).contains(&x) || !(10..20).contains(&y) {
                    assert!((a - p).abs() < 1e-3 * p, "({x}, {y}): {a} vs {p}");
                }
            }
        }
        // Nothing static: d_t stays as it is.
        let all_moving = Image::filled(64, 48, 1, 1.0f32);
        assert_eq!(
            align_to_static_prior(&depth, &prior, &all_moving, &config),
            depth
        );
    }
}
