//! Bilinear sampling at continuous pixel coordinates, with validity, and backward warping.
//!
//! Pixel `(x, y)` has its centre at `(x, y)`. A sample needs its whole 2×2 support inside the
//! image (and, for [`sample_depth`], four valid depths): otherwise it is invalid. This is the rule
//! the metrics use (docs/method.md §5).

use crate::image::{is_valid_depth, Image};

/// The four neighbours and weights of a bilinear sample, or `None` when the 2×2 support leaves
/// the image.
#[inline]
pub fn bilinear_support(
    width: usize,
    height: usize,
    u: f64,
    v: f64,
) -> Option<([usize; 2], [usize; 2], [f64; 4])> {
    if !(u.is_finite() && v.is_finite()) || u < 0.0 || v < 0.0 {
        return None;
    }
    let x0 = u.floor() as usize;
    let y0 = v.floor() as usize;
    // A coordinate exactly on the last row/column still samples inside the image.
    let (x0, fx) = if x0 + 1 >= width {
        if u == (width - 1) as f64 && width >= 2 {
            (width - 2, 1.0)
        } else {
            return None;
        }
    } else {
        (x0, u - x0 as f64)
    };
    let (y0, fy) = if y0 + 1 >= height {
        if v == (height - 1) as f64 && height >= 2 {
            (height - 2, 1.0)
        } else {
            return None;
        }
    } else {
        (y0, v - y0 as f64)
    };
    let weights = [
        (1.0 - fx) * (1.0 - fy),
        fx * (1.0 - fy),
        (1.0 - fx) * fy,
        fx * fy,
    ];
    Some(([x0, x0 + 1], [y0, y0 + 1], weights))
}

/// Bilinear sample of every channel of `image` at `(u, v)` into `out`; false when invalid.
#[inline]
pub fn sample_into(image: &Image<f32>, u: f64, v: f64, out: &mut [f32]) -> bool {
    let Some((xs, ys, w)) = bilinear_support(image.width(), image.height(), u, v) else {
        return false;
    };
    for (c, value) in out.iter_mut().enumerate().take(image.channels()) {
        let s = w[0] * image.get(xs[0], ys[0], c) as f64
            + w[1] * image.get(xs[1], ys[0], c) as f64
            + w[2] * image.get(xs[0], ys[1], c) as f64
            + w[3] * image.get(xs[1], ys[1], c) as f64;
        *value = s as f32;
    }
    true
}

/// Bilinear sample of a one-channel depth map; `None` when the support leaves the image or any
/// of its four depths is invalid (so holes never blend into surfaces).
#[inline]
pub fn sample_depth(depth: &Image<f32>, u: f64, v: f64) -> Option<f32> {
    let (xs, ys, w) = bilinear_support(depth.width(), depth.height(), u, v)?;
    let d = [
        depth.get(xs[0], ys[0], 0),
        depth.get(xs[1], ys[0], 0),
        depth.get(xs[0], ys[1], 0),
        depth.get(xs[1], ys[1], 0),
    ];
    if !d.iter().all(|&z| is_valid_depth(z)) {
        return None;
    }
    Some((w[0] * d[0] as f64 + w[1] * d[1] as f64 + w[2] * d[2] as f64 + w[3] * d[3] as f64) as f32)
}

/// Backward warp: output pixel `(x, y)` samples `source` at `(x + flow_x, y + flow_y)`, where
/// `flow` is a two-channel image on the output grid. Returns the warped image and a validity
/// mask (1 valid, 0 invalid; invalid samples are 0).
pub fn backward_warp(source: &Image<f32>, flow: &Image<f32>) -> (Image<f32>, Image<u8>) {
    assert_eq!(flow.channels(), 2, "flow has two channels");
    let (width, height) = flow.size();
    let channels = source.channels();
    let mut warped = Image::new(width, height, channels);
    let mut valid = Image::new(width, height, 1);
    let mut scratch = vec![0.0f32; channels];
    for y in 0..height {
        for x in 0..width {
            let u = x as f64 + flow.get(x, y, 0) as f64;
            let v = y as f64 + flow.get(x, y, 1) as f64;
            if sample_into(source, u, v, &mut scratch) {
                warped.pixel_mut(x, y).copy_from_slice(&scratch);
                valid.set(x, y, 0, 1);
            }
        }
    }
    (warped, valid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_reproduces_a_linear_ramp() {
        let image = Image::from_fn(8, 6, 2, |x, y, c| (2 * x + 3 * y + 10 * c) as f32);
        let mut out = [0.0f32; 2];
        assert!(sample_into(&image, 2.25, 3.5, &mut out));
        assert!((out[0] - (4.5 + 10.5)).abs() < 1e-5);
        assert!((out[1] - (4.5 + 10.5 + 10.0)).abs() < 1e-5);
        assert!(sample_into(&image, 7.0, 5.0, &mut out));
        assert!((out[0] - 29.0).abs() < 1e-5);
        assert!(!sample_into(&image, 7.01, 1.0, &mut out));
        assert!(!sample_into(&image, -0.01, 1.0, &mut out));
    }

    #[test]
    fn depth_sampling_refuses_holes() {
        let mut depth = Image::filled(4, 4, 1, 2.0f32);
        depth.set(2, 2, 0, 0.0);
        assert_eq!(sample_depth(&depth, 0.5, 0.5), Some(2.0));
        assert_eq!(sample_depth(&depth, 1.5, 1.5), None);
    }

    #[test]
    fn warping_by_a_constant_flow_shifts_the_image() {
        let source = Image::from_fn(10, 7, 1, |x, y, _| (x * x + y) as f32);
        let flow = Image::from_fn(10, 7, 2, |_, _, c| if c == 0 { 2.0 } else { 1.0 });
        let (warped, valid) = backward_warp(&source, &flow);
        assert_eq!(warped.get(3, 2, 0), source.get(5, 3, 0));
        assert_eq!(valid.get(8, 2, 0), 0);
        assert_eq!(valid.get(7, 5, 0), 1);
        assert_eq!(valid.get(7, 6, 0), 0);
    }
}
