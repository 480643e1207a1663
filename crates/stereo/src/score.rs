//! The accuracy figures of a disparity map against ground truth: bad-N (the share of pixels
//! with ground truth whose disparity is missing or more than N px off — an invalid pixel counts
//! as bad) and the mean absolute error over the pixels the matcher did give.

use tcod_geometry::Image;

/// Accuracy of one disparity map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scores {
    /// Pixels with ground truth.
    pub pixels: usize,
    /// Share of them missing or off by more than the threshold.
    pub bad: f64,
    /// Mean absolute error, px, over the pixels with both values.
    pub mean_abs_error: f64,
    /// Share of pixels with ground truth that the matcher gave a value.
    pub density: f64,
}

/// Scores `estimate` against `truth` (both in pixels, 0 = none) with bad-`threshold`; pixels
/// where `mask` is given and false are left out.
pub fn score(
    estimate: &Image<f32>,
    truth: &Image<f32>,
    threshold: f32,
    mask: Option<&[bool]>,
) -> Scores {
    let mut pixels = 0usize;
    let mut bad = 0usize;
    let mut given = 0usize;
    let mut error_sum = 0f64;
    for (index, (&e, &t)) in estimate.data().iter().zip(truth.data()).enumerate() {
        if !(t.is_finite() && t > 0.0) || mask.is_some_and(|m| !m[index]) {
            continue;
        }
        pixels += 1;
        if e.is_finite() && e > 0.0 {
            given += 1;
            let error = (e - t).abs();
            error_sum += error as f64;
            if error > threshold {
                bad += 1;
            }
        } else {
            bad += 1;
        }
    }
    let share = |n: usize| {
        if pixels == 0 {
            0.0
        } else {
            n as f64 / pixels as f64
        }
    };
    Scores {
        pixels,
        bad: share(bad),
        mean_abs_error: if given == 0 {
            0.0
        } else {
            error_sum / given as f64
        },
        density: share(given),
    }
}
