//! Structural similarity (Wang et al. 2004) with the evaluation's exact settings (docs/method.md §5):
//! an 11-tap Gaussian window with σ = 1.5, K = (0.01, 0.03), data range 1, "valid" filtering
//! (no padding, so the map is (W−10)×(H−10)), contrast-structure terms below zero clamped to 0,
//! and the mean over the map. Multi-channel images average their channels' scores.

use tcod_geometry::Image;

/// Taps of the Gaussian window.
pub const WINDOW_SIZE: usize = 11;
/// Standard deviation of the Gaussian window, in pixels.
pub const WINDOW_SIGMA: f64 = 1.5;
/// Stabilisers `K1`, `K2` of the luminance and contrast-structure terms.
pub const K1: f64 = 0.01;
pub const K2: f64 = 0.03;
/// The assumed dynamic range of the inputs.
pub const DATA_RANGE: f64 = 1.0;

/// Errors of SSIM inputs.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SsimError {
    #[error("SSIM compares images of one shape, got {a:?} and {b:?} (width, height, channels)")]
    ShapeMismatch {
        a: (usize, usize, usize),
        b: (usize, usize, usize),
    },
    #[error(
        "SSIM needs images of at least {WINDOW_SIZE}x{WINDOW_SIZE} pixels, got {width}x{height}"
    )]
    TooSmall { width: usize, height: usize },
}

/// The normalised 1-D Gaussian window.
pub fn gaussian_window() -> [f64; WINDOW_SIZE] {
    let half = (WINDOW_SIZE / 2) as f64;
    let mut taps = [0.0; WINDOW_SIZE];
    for (i, tap) in taps.iter_mut().enumerate() {
        let x = i as f64 - half;
        *tap = (-(x * x) / (2.0 * WINDOW_SIGMA * WINDOW_SIGMA)).exp();
    }
    let total: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= total);
    taps
}

/// Mean SSIM of two images of the same shape. Non-finite samples must be replaced by the
/// caller (they would poison every window that touches them).
pub fn ssim(a: &Image<f32>, b: &Image<f32>) -> Result<f64, SsimError> {
    let shape = |i: &Image<f32>| (i.width(), i.height(), i.channels());
    if shape(a) != shape(b) {
        return Err(SsimError::ShapeMismatch {
            a: shape(a),
            b: shape(b),
        });
    }
    let (width, height) = a.size();
    if width < WINDOW_SIZE || height < WINDOW_SIZE {
        return Err(SsimError::TooSmall { width, height });
    }
    let channels = a.channels();
    let total: f64 = (0..channels)
        .map(|c| {
            let x: Vec<f64> = a
                .data()
                .iter()
                .skip(c)
                .step_by(channels)
                .map(|&v| v as f64)
                .collect();
            let y: Vec<f64> = b
                .data()
                .iter()
                .skip(c)
                .step_by(channels)
                .map(|&v| v as f64)
                .collect();
            ssim_plane(&x, &y, width, height)
        })
        .sum();
    Ok(total / channels as f64)
}

/// SSIM of one channel stored row-major as `width × height` values.
fn ssim_plane(x: &[f64], y: &[f64], width: usize, height: usize) -> f64 {
    let c1 = (K1 * DATA_RANGE).powi(2);
    let c2 = (K2 * DATA_RANGE).powi(2);
    let window = gaussian_window();
    let products = |f: &dyn Fn(f64, f64) -> f64| -> Vec<f64> {
        x.iter().zip(y).map(|(&p, &q)| f(p, q)).collect()
    };
    let mu_x = filter_valid(x, width, height, &window);
    let mu_y = filter_valid(y, width, height, &window);
    let xx = filter_valid(&products(&|p, _| p * p), width, height, &window);
    let yy = filter_valid(&products(&|_, q| q * q), width, height, &window);
    let xy = filter_valid(&products(&|p, q| p * q), width, height, &window);
    let count = mu_x.len();
    let mut sum = 0.0;
    for i in 0..count {
        let (mx, my) = (mu_x[i], mu_y[i]);
        let var_x = xx[i] - mx * mx;
        let var_y = yy[i] - my * my;
        let cov = xy[i] - mx * my;
        let luminance = (2.0 * mx * my + c1) / (mx * mx + my * my + c1);
        let contrast_structure = ((2.0 * cov + c2) / (var_x + var_y + c2)).max(0.0);
        sum += luminance * contrast_structure;
    }
    sum / count as f64
}

/// Separable Gaussian filtering without padding: the output is `(W−10) × (H−10)`.
fn filter_valid(
    plane: &[f64],
    width: usize,
    height: usize,
    window: &[f64; WINDOW_SIZE],
) -> Vec<f64> {
    let out_w = width + 1 - WINDOW_SIZE;
    let out_h = height + 1 - WINDOW_SIZE;
    let mut horizontal = vec![0.0; out_w * height];
    for y in 0..height {
        let row = &plane[y * width..(y + 1) * width];
        for x in 0..out_w {
            horizontal[y * out_w + x] = window
                .iter()
                .zip(&row[x..x + WINDOW_SIZE])
                .map(|(w, v)| w * v)
                .sum();
        }
    }
    let mut out = vec![0.0; out_w * out_h];
    for y in 0..out_h {
        for x in 0..out_w {
            out[y * out_w + x] = window
                .iter()
                .enumerate()
                .map(|(k, w)| w * horizontal[(y + k) * out_w + x])
                .sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(width: usize, height: usize, f: impl Fn(usize, usize) -> f32) -> Image<f32> {
        Image::from_fn(width, height, 1, |x, y, _| f(x, y))
    }

    #[test]
    fn window_is_a_normalised_gaussian() {
        let w = gaussian_window();
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let ratio = w[6] / w[5];
        assert!((ratio - (-1.0f64 / (2.0 * 1.5 * 1.5)).exp()).abs() < 1e-12);
    }

    #[test]
    fn identical_images_score_one() {
        let a = plane(16, 13, |x, y| ((x * 7 + y * 3) % 11) as f32 / 10.0);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn matches_a_hand_computation_on_an_11_by_11_image() {
        // On an 11×11 image the valid map is a single window, so SSIM is one evaluation of the
        // formula with Gaussian-weighted moments, which we compute here independently.
        let a = plane(
            11,
            11,
            |x, y| if x < 5 { 0.2 } else { 0.6 + 0.01 * y as f32 },
        );
        let b = plane(11, 11, |x, y| {
            0.3 + 0.02 * x as f32 + 0.005 * (y % 3) as f32
        });
        let g: Vec<f64> = (0..11)
            .map(|i| (-((i as f64 - 5.0).powi(2)) / 4.5).exp())
            .collect();
        let norm: f64 = g.iter().sum::<f64>().powi(2);
        let (mut mx, mut my, mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for y in 0..11 {
            for x in 0..11 {
                let w = g[x] * g[y] / norm;
                let (p, q) = (a.get(x, y, 0) as f64, b.get(x, y, 0) as f64);
                mx += w * p;
                my += w * q;
                sxx += w * p * p;
                syy += w * q * q;
                sxy += w * p * q;
            }
        }
        let (vx, vy, cov) = (sxx - mx * mx, syy - my * my, sxy - mx * my);
        let (c1, c2) = (1e-4, 9e-4);
        let expected =
            (2.0 * mx * my + c1) / (mx * mx + my * my + c1) * (2.0 * cov + c2) / (vx + vy + c2);
        assert!(expected > 0.0 && expected < 0.99);
        assert!((ssim(&a, &b).unwrap() - expected).abs() < 1e-9);
    }

    #[test]
    fn anticorrelated_structure_is_clamped_to_zero() {
        let a = plane(11, 11, |x, _| x as f32 / 10.0);
        let b = plane(11, 11, |x, _| 1.0 - x as f32 / 10.0);
        assert_eq!(ssim(&a, &b).unwrap(), 0.0);
    }

    #[test]
    fn map_uses_only_valid_windows() {
        // A difference in the corner pixel is seen by exactly one of the four windows of a
        // 12×12 image; with padding it would be seen by more.
        let a = plane(12, 12, |x, y| 0.5 + 0.03 * ((x * y) % 5) as f32);
        let mut b = a.clone();
        b.set(0, 0, 0, 0.0);
        let score = ssim(&a, &b).unwrap();
        let mut single = 0.0;
        for (ox, oy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let crop = |i: &Image<f32>| plane(11, 11, |x, y| i.get(x + ox, y + oy, 0));
            single += ssim(&crop(&a), &crop(&b)).unwrap() / 4.0;
        }
        assert!((score - single).abs() < 1e-12);
        assert!(ssim(&plane(12, 12, |_, _| 0.0), &plane(12, 12, |_, _| 0.0)).unwrap() == 1.0);
    }

    #[test]
    fn bad_shapes_are_errors() {
        let small = plane(10, 20, |_, _| 0.0);
        assert_eq!(
            ssim(&small, &small),
            Err(SsimError::TooSmall {
                width: 10,
                height: 20
            })
        );
        let other = plane(20, 10, |_, _| 0.0);
        assert!(matches!(
            ssim(&small, &other),
            Err(SsimError::ShapeMismatch { .. })
        ));
    }
}
