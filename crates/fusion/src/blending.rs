//! The image-space equations of the paper, per pixel: Eq. 1 (temporal blend) and Eqs. 2–4
//! (spatial fusion), with the guards the method leaves to us for invalid depths.

use tcod_geometry::{is_valid_depth, DepthMap, Image};

/// Prepares Θ's raw output for Eq. 1, in place:
/// - clamps α to [0, 1] (a non-finite α counts as 1: trust the observation);
/// - `no_temporal_fusion` (Table 4 ablation) sets α = 0;
/// - where there is no prior (`d_p` invalid), α = 1 (docs/method.md §1 step 2);
/// - where `d_t` is invalid but a prior exists, α = 0: there is nothing to blend the prior
///   with, so the prior fills the hole (our choice; the method leaves invalid `d_t` open).
pub fn resolve_alpha(
    alpha: &mut Image<f32>,
    depth: &DepthMap,
    prior_depth: &DepthMap,
    no_temporal_fusion: bool,
) {
    for ((a, &d), &p) in alpha
        .data_mut()
        .iter_mut()
        .zip(depth.data())
        .zip(prior_depth.data())
    {
        let mut value = if a.is_finite() {
            a.clamp(0.0, 1.0)
        } else {
            1.0
        };
        if no_temporal_fusion {
            value = 0.0;
        }
        if !is_valid_depth(p) {
            value = 1.0;
        } else if !is_valid_depth(d) {
            value = 0.0;
        }
        *a = value;
    }
}

/// Eq. 1: `d_f = α·d_t + (1−α)·d_p`. With α resolved by [`resolve_alpha`], an invalid input
/// always has weight 0, so `d_f` is invalid (0) only where both are.
pub fn temporal_blend(alpha: &Image<f32>, depth: &DepthMap, prior_depth: &DepthMap) -> DepthMap {
    let data = alpha
        .data()
        .iter()
        .zip(depth.data())
        .zip(prior_depth.data())
        .map(|((&a, &d), &p)| {
            let d = if is_valid_depth(d) { d } else { 0.0 };
            let p = if is_valid_depth(p) { p } else { 0.0 };
            a * d + (1.0 - a) * p
        })
        .collect();
    Image::from_vec(depth.width(), depth.height(), 1, data).expect("same shape as the inputs")
}

/// Eq. 3: `γ = exp(−Φ(d_t, c_t))`, and 0 where `d_t` is invalid (it must not pull the output).
pub fn observation_confidence(log_uncertainty: &Image<f32>, depth: &DepthMap) -> Image<f32> {
    let data = log_uncertainty
        .data()
        .iter()
        .zip(depth.data())
        .map(|(&s, &d)| {
            if is_valid_depth(d) {
                confidence_of(s)
            } else {
                0.0
            }
        })
        .collect();
    Image::from_vec(depth.width(), depth.height(), 1, data).expect("same shape as the inputs")
}

/// Eq. 4 with docs/method.md's reading of its α: `β = (1−α)·box(w_p)·exp(−Φ(d_f, c_t))`, 0 where `d_f`
/// is invalid. `filtered_prior_confidence` is `box(w_p)`.
pub fn prior_confidence_weight(
    alpha: &Image<f32>,
    filtered_prior_confidence: &Image<f32>,
    log_uncertainty_of_blend: &Image<f32>,
    blended: &DepthMap,
) -> Image<f32> {
    let data = alpha
        .data()
        .iter()
        .zip(filtered_prior_confidence.data())
        .zip(log_uncertainty_of_blend.data())
        .zip(blended.data())
        .map(|(((&a, &w), &s), &d)| {
            if is_valid_depth(d) {
                (1.0 - a) * w.max(0.0) * confidence_of(s)
            } else {
                0.0
            }
        })
        .collect();
    Image::from_vec(blended.width(), blended.height(), 1, data).expect("same shape as the inputs")
}

/// Eq. 2: `d_o = (β·d_f + γ·d_t)/(β+γ)`. Where β+γ is 0 (no confidence in either) the output
/// falls back to `d_f` when valid, else `d_t` when valid, else 0.
pub fn spatial_fusion(
    beta: &Image<f32>,
    gamma: &Image<f32>,
    blended: &DepthMap,
    depth: &DepthMap,
) -> DepthMap {
    let data = beta
        .data()
        .iter()
        .zip(gamma.data())
        .zip(blended.data())
        .zip(depth.data())
        .map(|(((&b, &g), &f), &d)| {
            let total = b + g;
            if total > 0.0 && total.is_finite() {
                let f = if is_valid_depth(f) { f } else { 0.0 };
                let d = if is_valid_depth(d) { d } else { 0.0 };
                (b * f + g * d) / total
            } else if is_valid_depth(f) {
                f
            } else if is_valid_depth(d) {
                d
            } else {
                0.0
            }
        })
        .collect();
    Image::from_vec(depth.width(), depth.height(), 1, data).expect("same shape as the inputs")
}

/// exp(−s), with a non-finite s giving no confidence.
#[inline]
fn confidence_of(log_uncertainty: f32) -> f32 {
    if log_uncertainty.is_finite() {
        (-log_uncertainty).exp()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(values: &[f32]) -> Image<f32> {
        Image::from_vec(values.len(), 1, 1, values.to_vec()).unwrap()
    }

    #[test]
    fn alpha_is_forced_where_an_input_is_missing() {
        let depth = row(&[2.0, 0.0, 2.0, 2.0]);
        let prior = row(&[1.0, 1.0, 0.0, 1.0]);
        let mut alpha = row(&[0.3, 0.3, 0.3, f32::NAN]);
        resolve_alpha(&mut alpha, &depth, &prior, false);
        assert_eq!(alpha.data(), &[0.3, 0.0, 1.0, 1.0]);
        let mut alpha = row(&[0.3, 0.3, 0.3, 0.9]);
        resolve_alpha(&mut alpha, &depth, &prior, true);
        assert_eq!(alpha.data(), &[0.0, 0.0, 1.0, 0.0]);
        let blended = temporal_blend(&row(&[0.25, 0.0, 1.0, 0.0]), &depth, &prior);
        assert_eq!(blended.data(), &[1.25, 1.0, 2.0, 1.0]);
    }

    #[test]
    fn spatial_fusion_follows_eqs_2_to_4() {
        let alpha = row(&[0.5, 1.0, 0.0]);
        let depth = row(&[2.0, 3.0, 0.0]);
        let blended = row(&[1.0, 3.0, 4.0]);
        let gamma = observation_confidence(&row(&[0.0, (2.0f32).ln(), 0.0]), &depth);
        assert!((gamma.data()[1] - 0.5).abs() < 1e-6);
        assert_eq!(gamma.data()[2], 0.0);
        let beta = prior_confidence_weight(
            &alpha,
            &row(&[4.0, 4.0, 2.0]),
            &row(&[0.0, 0.0, 0.0]),
            &blended,
        );
        assert_eq!(beta.data(), &[2.0, 0.0, 2.0]);
        let out = spatial_fusion(&beta, &gamma, &blended, &depth);
        // (2·1 + 1·2)/3, then only d_t, then only d_f.
        assert!((out.data()[0] - 4.0 / 3.0).abs() < 1e-6);
        assert_eq!(out.data()[1], 3.0);
        assert_eq!(out.data()[2], 4.0);
        let none = spatial_fusion(&row(&[0.0]), &row(&[0.0]), &row(&[0.0]), &row(&[5.0]));
        assert_eq!(none.data(), &[5.0]);
    }
}
