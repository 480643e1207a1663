//! A classical dense optical-flow estimator: pyramidal TV-L1 (Zach, Pock & Bischof 2007, in the
//! form of Wedel et al. 2009 and Sánchez et al. 2013, "TV-L1 optical flow estimation", IPOL).
//!
//! It minimises `∫ λ·|I1(x + u) − I0(x)| + |∇u_x| + |∇u_y|` coarse to fine: at each pyramid
//! level the brightness constancy is linearised around the current flow a few times ("warps");
//! for each linearisation the problem is split with an auxiliary field `v` and solved by
//! alternating a pointwise thresholding step (data term) and Chambolle's dual projection (the
//! TV term), and a 3×3 median filter removes outliers after each warp. The total variation
//! fills flat regions from their edges, which makes it usable on depth maps (TCM) as well as
//! colour frames (OPW and RTC when a sequence has no `flow/`).
//!
//! Flow is forward, on frame 0's grid: pixel x of `I0` is found at `x + u(x)` in `I1`.

use rayon::prelude::*;
use tcod_geometry::Image;

/// The method name reports carry.
pub const METHOD: &str = "TV-L1";

/// Parameters of the estimator. Intensities are taken in [0, 1]; internally they are scaled to
/// [0, 255], the range the customary `lambda = 0.15` refers to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TvL1Params {
    /// Weight of the data term against the total variation (smaller = smoother flow).
    pub lambda: f32,
    /// Coupling between the flow and its auxiliary field.
    pub theta: f32,
    /// Time step of the dual update (≤ 0.25 for convergence).
    pub tau: f32,
    /// Pyramid levels, including the full resolution.
    pub levels: usize,
    /// Size ratio between successive levels.
    pub pyramid_scale: f32,
    /// Linearisations per level.
    pub warps: usize,
    /// Most inner iterations per warp.
    pub max_iterations: usize,
    /// The inner loop stops once the mean squared update of the flow falls below `epsilon²`.
    pub epsilon: f32,
    /// Smallest side of the coarsest level; fewer levels are used on small images.
    pub min_level_size: usize,
}

impl Default for TvL1Params {
    fn default() -> Self {
        Self {
            lambda: 0.15,
            theta: 0.3,
            tau: 0.25,
            levels: 5,
            pyramid_scale: 0.5,
            warps: 5,
            max_iterations: 300,
            epsilon: 0.005,
            min_level_size: 16,
        }
    }
}

/// Errors of flow inputs.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FlowError {
    #[error("optical flow needs two one-channel images of one size, got {a:?} and {b:?} (width, height, channels)")]
    ShapeMismatch {
        a: (usize, usize, usize),
        b: (usize, usize, usize),
    },
    #[error("optical flow needs images of at least 4x4 pixels, got {width}x{height}")]
    TooSmall { width: usize, height: usize },
}

/// Luma (Rec. 601 weights) of an RGB image, or the image itself when it has one channel.
pub fn to_grey(image: &Image<f32>) -> Image<f32> {
    match image.channels() {
        1 => image.clone(),
        _ => Image::from_fn(image.width(), image.height(), 1, |x, y, _| {
            let p = image.pixel(x, y);
            0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]
        }),
    }
}

/// One channel of samples, row-major.
#[derive(Clone, Debug)]
struct Plane {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Plane {
    fn filled(width: usize, height: usize, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    #[inline]
    fn at(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Bilinear sample with coordinates clamped to the image (the estimator needs a value
    /// everywhere; the metrics' stricter validity rule applies to the metrics' own warps).
    #[inline]
    fn sample_clamped(&self, u: f32, v: f32) -> f32 {
        let u = u.clamp(0.0, (self.width - 1) as f32);
        let v = v.clamp(0.0, (self.height - 1) as f32);
        let x0 = (u.floor() as usize).min(self.width - 1);
        let y0 = (v.floor() as usize).min(self.height - 1);
        let x1 = (x0 + 1).min(self.width - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let (fx, fy) = (u - x0 as f32, v - y0 as f32);
        let top = self.at(x0, y0) * (1.0 - fx) + self.at(x1, y0) * fx;
        let bottom = self.at(x0, y1) * (1.0 - fx) + self.at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// Separable Gaussian blur with replicated borders.
    fn blurred(&self, sigma: f32) -> Plane {
        let radius = (3.0 * sigma).ceil() as isize;
        let taps: Vec<f32> = (-radius..=radius)
            .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
            .collect();
        let total: f32 = taps.iter().sum();
        let taps: Vec<f32> = taps.iter().map(|t| t / total).collect();
        let (w, h) = (self.width as isize, self.height as isize);
        let mut horizontal = Plane::filled(self.width, self.height, 0.0);
        for y in 0..h {
            for x in 0..w {
                let s: f32 = taps
                    .iter()
                    .enumerate()
                    .map(|(k, t)| {
                        t * self.at(
                            (x + k as isize - radius).clamp(0, w - 1) as usize,
                            y as usize,
                        )
                    })
                    .sum();
                horizontal.data[(y * w + x) as usize] = s;
            }
        }
        let mut out = Plane::filled(self.width, self.height, 0.0);
        for y in 0..h {
            for x in 0..w {
                let s: f32 = taps
                    .iter()
                    .enumerate()
                    .map(|(k, t)| {
                        t * horizontal.at(
                            x as usize,
                            (y + k as isize - radius).clamp(0, h - 1) as usize,
                        )
                    })
                    .sum();
                out.data[(y * w + x) as usize] = s;
            }
        }
        out
    }

    /// Bilinear resize that keeps pixel edges aligned (`x' = (x + 0.5)·s − 0.5`).
    fn resized(&self, width: usize, height: usize) -> Plane {
        let sx = self.width as f32 / width as f32;
        let sy = self.height as f32 / height as f32;
        let mut out = Plane::filled(width, height, 0.0);
        for y in 0..height {
            for x in 0..width {
                let u = (x as f32 + 0.5) * sx - 0.5;
                let v = (y as f32 + 0.5) * sy - 0.5;
                out.data[y * width + x] = self.sample_clamped(u, v);
            }
        }
        out
    }

    /// Central-difference gradient (one-sided at the borders).
    fn gradient(&self) -> (Plane, Plane) {
        let (w, h) = (self.width, self.height);
        let mut gx = Plane::filled(w, h, 0.0);
        let mut gy = Plane::filled(w, h, 0.0);
        for y in 0..h {
            for x in 0..w {
                let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
                let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
                gx.data[y * w + x] = (self.at(xr, y) - self.at(xl, y)) / (xr - xl).max(1) as f32;
                gy.data[y * w + x] = (self.at(x, yd) - self.at(x, yu)) / (yd - yu).max(1) as f32;
            }
        }
        (gx, gy)
    }

    /// 3×3 median with replicated borders.
    fn median3(&self) -> Plane {
        let (w, h) = (self.width as isize, self.height as isize);
        let mut out = Plane::filled(self.width, self.height, 0.0);
        let mut window = [0.0f32; 9];
        for y in 0..h {
            for x in 0..w {
                let mut k = 0;
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        window[k] = self.at(
                            (x + dx).clamp(0, w - 1) as usize,
                            (y + dy).clamp(0, h - 1) as usize,
                        );
                        k += 1;
                    }
                }
                window.sort_unstable_by(f32::total_cmp);
                out.data[(y * w + x) as usize] = window[4];
            }
        }
        out
    }
}

/// Estimates the forward flow from `first` to `second` (one channel each, values in [0, 1]);
/// returns two channels `(Δx, Δy)` on `first`'s grid.
pub fn estimate_flow(
    first: &Image<f32>,
    second: &Image<f32>,
    params: &TvL1Params,
) -> Result<Image<f32>, FlowError> {
    let shape = |i: &Image<f32>| (i.width(), i.height(), i.channels());
    if shape(first) != shape(second) || first.channels() != 1 {
        return Err(FlowError::ShapeMismatch {
            a: shape(first),
            b: shape(second),
        });
    }
    let (width, height) = first.size();
    if width < 4 || height < 4 {
        return Err(FlowError::TooSmall { width, height });
    }
    let as_plane = |i: &Image<f32>| Plane {
        width,
        height,
        data: i
            .data()
            .iter()
            .map(|&v| if v.is_finite() { v * 255.0 } else { 0.0 })
            .collect(),
    };
    // A light pre-smoothing makes the gradients of the linearisation reliable.
    let pyramid = |image: Plane| -> Vec<Plane> {
        let mut levels = vec![image.blurred(0.8)];
        while levels.len() < params.levels {
            let last = levels.last().expect("the pyramid has a level");
            let w = (last.width as f32 * params.pyramid_scale).round() as usize;
            let h = (last.height as f32 * params.pyramid_scale).round() as usize;
            if w.min(h) < params.min_level_size {
                break;
            }
            // Anti-alias before decimating: σ ≈ 0.6/scale on the finer level.
            let sigma = (0.6 / params.pyramid_scale).max(0.5);
            levels.push(last.blurred(sigma).resized(w, h));
        }
        levels
    };
    let (first, second) = rayon::join(|| pyramid(as_plane(first)), || pyramid(as_plane(second)));
    let coarsest = first.last().expect("the pyramid has a level");
    let mut u = [
        Plane::filled(coarsest.width, coarsest.height, 0.0),
        Plane::filled(coarsest.width, coarsest.height, 0.0),
    ];
    for level in (0..first.len()).rev() {
        let (i0, i1) = (&first[level], &second[level]);
        if u[0].width != i0.width || u[0].height != i0.height {
            let rx = i0.width as f32 / u[0].width as f32;
            let ry = i0.height as f32 / u[0].height as f32;
            u = [
                scaled(u[0].resized(i0.width, i0.height), rx),
                scaled(u[1].resized(i0.width, i0.height), ry),
            ];
        }
        solve_level(i0, i1, &mut u, params);
    }
    let mut flow = Image::new(width, height, 2);
    for (i, pixel) in flow.data_mut().chunks_mut(2).enumerate() {
        pixel[0] = u[0].data[i];
        pixel[1] = u[1].data[i];
    }
    Ok(flow)
}

fn scaled(mut plane: Plane, factor: f32) -> Plane {
    plane.data.iter_mut().for_each(|v| *v *= factor);
    plane
}

/// The warps and inner iterations of one pyramid level, refining `u` in place.
fn solve_level(i0: &Plane, i1: &Plane, u: &mut [Plane; 2], params: &TvL1Params) {
    let (w, h) = (i0.width, i0.height);
    let n = w * h;
    let (gx, gy) = i1.gradient();
    let lambda_theta = params.lambda * params.theta;
    let step = params.tau / params.theta;
    // Dual variables of the two flow components, (p_x, p_y) each.
    let mut dual = [
        [vec![0.0f32; n], vec![0.0f32; n]],
        [vec![0.0f32; n], vec![0.0f32; n]],
    ];
    let mut v = [vec![0.0f32; n], vec![0.0f32; n]];
    for _ in 0..params.warps {
        // Linearise I1(x + u) around the current flow u0.
        let mut warped_gx = vec![0.0f32; n];
        let mut warped_gy = vec![0.0f32; n];
        let mut residual_at_zero = vec![0.0f32; n];
        let mut grad_sq = vec![0.0f32; n];
        warped_gx
            .par_chunks_mut(w)
            .zip(warped_gy.par_chunks_mut(w))
            .zip(residual_at_zero.par_chunks_mut(w))
            .zip(grad_sq.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (((wgx, wgy), rho0), g2))| {
                for x in 0..w {
                    let i = y * w + x;
                    let (ux, uy) = (u[0].data[i], u[1].data[i]);
                    let (px, py) = (x as f32 + ux, y as f32 + uy);
                    let value = i1.sample_clamped(px, py);
                    let (ix, iy) = (gx.sample_clamped(px, py), gy.sample_clamped(px, py));
                    wgx[x] = ix;
                    wgy[x] = iy;
                    g2[x] = ix * ix + iy * iy;
                    rho0[x] = value - ix * ux - iy * uy - i0.data[i];
                }
            });
        for _ in 0..params.max_iterations {
            // Data step: the pointwise minimiser of the linearised L1 term.
            for i in 0..n {
                let (ux, uy) = (u[0].data[i], u[1].data[i]);
                let rho = residual_at_zero[i] + warped_gx[i] * ux + warped_gy[i] * uy;
                let g2 = grad_sq[i];
                let (dx, dy) = if g2 < 1e-10 {
                    (0.0, 0.0)
                } else if rho < -lambda_theta * g2 {
                    (lambda_theta * warped_gx[i], lambda_theta * warped_gy[i])
                } else if rho > lambda_theta * g2 {
                    (-lambda_theta * warped_gx[i], -lambda_theta * warped_gy[i])
                } else {
                    (-rho * warped_gx[i] / g2, -rho * warped_gy[i] / g2)
                };
                v[0][i] = ux + dx;
                v[1][i] = uy + dy;
            }
            // TV step: u = v + θ·div p, then the dual ascent on p.
            let mut change = 0.0f64;
            for c in 0..2 {
                let [px, py] = &mut dual[c];
                for y in 0..h {
                    for x in 0..w {
                        let i = y * w + x;
                        let new = v[c][i] + params.theta * divergence(px, py, w, h, x, y);
                        let delta = new - u[c].data[i];
                        change += (delta * delta) as f64;
                        u[c].data[i] = new;
                    }
                }
                for y in 0..h {
                    for x in 0..w {
                        let i = y * w + x;
                        let ux = if x + 1 < w {
                            u[c].data[i + 1] - u[c].data[i]
                        } else {
                            0.0
                        };
                        let uy = if y + 1 < h {
                            u[c].data[i + w] - u[c].data[i]
                        } else {
                            0.0
                        };
                        let norm = 1.0 + step * (ux * ux + uy * uy).sqrt();
                        px[i] = (px[i] + step * ux) / norm;
                        py[i] = (py[i] + step * uy) / norm;
                    }
                }
            }
            if change / n as f64 <= (params.epsilon * params.epsilon) as f64 {
                break;
            }
        }
        u[0] = u[0].median3();
        u[1] = u[1].median3();
    }
}

/// The divergence adjoint to the forward-difference gradient (zero flux across the border).
#[inline]
fn divergence(px: &[f32], py: &[f32], w: usize, h: usize, x: usize, y: usize) -> f32 {
    let i = y * w + x;
    let dx = match x {
        0 => px[i],
        _ if x + 1 == w => -px[i - 1],
        _ => px[i] - px[i - 1],
    };
    let dy = match y {
        0 => py[i],
        _ if y + 1 == h => -py[i - w],
        _ => py[i] - py[i - w],
    };
    dx + dy
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth texture with several frequencies and orientations, defined everywhere so that
    /// moved copies can be sampled exactly.
    fn texture(x: f64, y: f64) -> f64 {
        0.5 + 0.12 * (0.35 * x + 0.1 * y).sin()
            + 0.1 * (0.23 * y - 0.17 * x + 1.0).sin()
            + 0.08 * (0.5 * x + 0.41 * y + 2.0).cos()
            + 0.06 * (0.07 * x * 0.9 + 0.61 * y).sin()
    }

    fn mean_endpoint_error(
        flow: &Image<f32>,
        truth: impl Fn(f64, f64) -> (f64, f64),
        margin: usize,
    ) -> f64 {
        let (w, h) = flow.size();
        let mut sum = 0.0;
        let mut count = 0;
        for y in margin..h - margin {
            for x in margin..w - margin {
                let (tx, ty) = truth(x as f64, y as f64);
                sum += (flow.get(x, y, 0) as f64 - tx).hypot(flow.get(x, y, 1) as f64 - ty);
                count += 1;
            }
        }
        sum / count as f64
    }

    #[test]
    fn recovers_a_sub_pixel_translation() {
        let (sx, sy) = (1.35, -0.6);
        let first = Image::from_fn(80, 64, 1, |x, y, _| texture(x as f64, y as f64) as f32);
        // The content moves by (sx, sy): I1(x) = I0(x − s).
        let second = Image::from_fn(80, 64, 1, |x, y, _| {
            texture(x as f64 - sx, y as f64 - sy) as f32
        });
        let flow = estimate_flow(&first, &second, &TvL1Params::default()).unwrap();
        let error = mean_endpoint_error(&flow, |_, _| (sx, sy), 8);
        assert!(error < 0.1, "mean endpoint error {error}");
    }

    #[test]
    fn recovers_a_small_rotation() {
        let angle = 2.0f64.to_radians();
        let (cx, cy) = (39.5, 31.5);
        let first = Image::from_fn(80, 64, 1, |x, y, _| texture(x as f64, y as f64) as f32);
        // I1(p) = I0(R⁻¹(p − c) + c), so the true flow at p is R(p − c) + c − p.
        let second = Image::from_fn(80, 64, 1, |x, y, _| {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            let (c, s) = (angle.cos(), angle.sin());
            texture(c * dx + s * dy + cx, -s * dx + c * dy + cy) as f32
        });
        let flow = estimate_flow(&first, &second, &TvL1Params::default()).unwrap();
        let truth = |x: f64, y: f64| {
            let (dx, dy) = (x - cx, y - cy);
            let (c, s) = (angle.cos(), angle.sin());
            (c * dx - s * dy - dx, s * dx + c * dy - dy)
        };
        let error = mean_endpoint_error(&flow, truth, 8);
        assert!(error < 0.3, "mean endpoint error {error}");
        // Not a trivially zero answer: the largest true motion is more than a pixel.
        assert!(truth(0.0, 0.0).0.hypot(truth(0.0, 0.0).1) > 1.0);
    }

    #[test]
    fn identical_images_give_zero_flow_and_bad_shapes_are_errors() {
        let image = Image::from_fn(32, 24, 1, |x, y, _| texture(x as f64, y as f64) as f32);
        let flow = estimate_flow(&image, &image, &TvL1Params::default()).unwrap();
        assert!(flow.data().iter().all(|v| v.abs() < 1e-3));
        let other = Image::filled(24, 32, 1, 0.0f32);
        assert!(matches!(
            estimate_flow(&image, &other, &TvL1Params::default()),
            Err(FlowError::ShapeMismatch { .. })
        ));
        let tiny = Image::filled(3, 3, 1, 0.0f32);
        assert_eq!(
            estimate_flow(&tiny, &tiny, &TvL1Params::default()),
            Err(FlowError::TooSmall {
                width: 3,
                height: 3
            })
        );
        let rgb = Image::from_fn(2, 1, 3, |x, _, c| if c == 1 { x as f32 } else { 0.0 });
        assert!((to_grey(&rgb).get(1, 0, 0) - 0.587).abs() < 1e-6);
    }
}
