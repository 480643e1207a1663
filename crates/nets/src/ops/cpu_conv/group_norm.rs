//! The networks' group norms (layer norm = one group, instance norm = one group per channel)
//! with the ReLU that follows most of them, forward and backward, in two passes over the
//! activations each.
//!
//! Forward: the statistics (one pass: each `[H, W]` plane's sum and sum of squares, in f64, then
//! per group), and `y = max((x − μ)·γ/σ + β, 0)` (one pass). Backward, with the statistics
//! recomputed from `x` and `d = dy·[y > 0]`: each plane's `Σd` and `Σd·x̂` (one pass; they give
//! `dβ`, `dγ` and the group means of the gradient), then
//! `dx = (γ·d − mean(γ·d) − x̂·mean(γ·d·x̂)) / σ` (one pass), with `x̂ = (x − μ)/σ`.
//!
//! Sums run over fixed lanes within a plane and in a fixed order across planes and images, so
//! the results are the same bits whatever the thread count; the variance is taken as
//! `E[x²] − E[x]²` in f64, which loses nothing an f32 activation can show.

use rayon::prelude::*;

use crate::ops::norm::NORM_EPSILON;

/// One group norm: activations `[batch, channels, height, width]` in `groups` groups of
/// consecutive channels, followed by a ReLU when `relu`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NormShape {
    /// Images in the batch.
    pub batch: usize,
    /// Channels (a multiple of `groups`).
    pub channels: usize,
    /// Rows of each plane.
    pub height: usize,
    /// Columns of each plane.
    pub width: usize,
    /// Statistics groups: 1 for a layer norm, `channels` for an instance norm.
    pub groups: usize,
    /// Whether a ReLU follows the affine step.
    pub relu: bool,
}

impl NormShape {
    /// Whether the kernels run this shape: no empty axis, whole groups.
    pub fn is_supported(&self) -> bool {
        self.plane() > 0
            && self.batch > 0
            && self.groups > 0
            && self.channels.is_multiple_of(self.groups)
    }

    fn plane(&self) -> usize {
        self.height * self.width
    }

    fn len(&self) -> usize {
        self.batch * self.channels * self.plane()
    }

    fn channels_per_group(&self) -> usize {
        self.channels / self.groups
    }

    /// Planes per parallel task: enough values that a task outweighs its scheduling.
    fn planes_per_task(&self) -> usize {
        (1usize << 14).div_ceil(self.plane()).max(1)
    }

    fn check(&self, buffers: &[(&str, usize, usize)]) {
        assert!(self.is_supported(), "group norm: unsupported {self:?}");
        for &(what, got, expected) in buffers {
            assert_eq!(got, expected, "group norm {self:?}: {what} length");
        }
    }
}

/// The gradients of [`backward`].
#[derive(Debug, Clone, PartialEq)]
pub struct NormGradients {
    /// `dx`, the input's shape.
    pub input: Vec<f32>,
    /// `dγ`, one per channel.
    pub gamma: Vec<f32>,
    /// `dβ`, one per channel.
    pub beta: Vec<f32>,
}

/// Lanes of the per-plane sums: the compiler vectorises fixed lane arrays, not one running sum.
const LANES: usize = 8;

/// `(Σx, Σx²)` over a plane, in f64 lanes added in a fixed order.
fn plane_moments(values: &[f32]) -> (f64, f64) {
    let mut sums = [0.0f64; LANES];
    let mut squares = [0.0f64; LANES];
    let chunks = values.chunks_exact(LANES);
    let rest = chunks.remainder();
    for chunk in chunks {
        for lane in 0..LANES {
            let value = f64::from(chunk[lane]);
            sums[lane] += value;
            squares[lane] += value * value;
        }
    }
    for (lane, &value) in rest.iter().enumerate() {
        let value = f64::from(value);
        sums[lane] += value;
        squares[lane] += value * value;
    }
    (sums.iter().sum(), squares.iter().sum())
}

/// Mean and 1/σ of one group.
#[derive(Debug, Clone, Copy)]
struct GroupStatistics {
    mean: f32,
    inverse_std: f32,
}

/// The statistics of every (image, group), image-major.
fn statistics(shape: &NormShape, x: &[f32]) -> Vec<GroupStatistics> {
    let plane = shape.plane();
    let moments: Vec<(f64, f64)> = x
        .par_chunks(plane)
        .with_min_len(shape.planes_per_task())
        .map(plane_moments)
        .collect();
    let per_group = shape.channels_per_group();
    let count = (per_group * plane) as f64;
    moments
        .chunks_exact(per_group)
        .map(|group| {
            let (sum, squares) = group
                .iter()
                .fold((0.0, 0.0), |(s, q), &(a, b)| (s + a, q + b));
            let mean = sum / count;
            let variance = (squares / count - mean * mean).max(0.0);
            GroupStatistics {
                mean: mean as f32,
                inverse_std: (1.0 / (variance + NORM_EPSILON).sqrt()) as f32,
            }
        })
        .collect()
}

/// What one plane's passes need: its group's statistics and its channel's γ and β.
#[derive(Clone, Copy)]
struct PlaneTerms {
    mean: f32,
    inverse_std: f32,
    /// γ/σ.
    scale: f32,
    shift: f32,
    relu: bool,
}

impl PlaneTerms {
    fn new(
        shape: &NormShape,
        stats: &[GroupStatistics],
        (gamma, beta): (&[f32], &[f32]),
        index: usize,
    ) -> Self {
        let (image, channel) = (index / shape.channels, index % shape.channels);
        let group = stats[image * shape.groups + channel / shape.channels_per_group()];
        Self {
            mean: group.mean,
            inverse_std: group.inverse_std,
            scale: gamma[channel] * group.inverse_std,
            shift: beta[channel],
            relu: shape.relu,
        }
    }

    /// The affine output before the ReLU; the forward and both backward passes compute it the
    /// same way, so the ReLU's mask is the same in all three.
    #[inline(always)]
    fn affine(&self, x: f32) -> f32 {
        (x - self.mean) * self.scale + self.shift
    }

    /// `dy` where the ReLU passed the value on, 0 where it did not.
    #[inline(always)]
    fn masked(&self, x: f32, dy: f32) -> f32 {
        if self.relu && self.affine(x) <= 0.0 {
            0.0
        } else {
            dy
        }
    }

    // The passes over a plane are plain methods on copied values: written as closures inside
    // the parallel iterators they compiled to loops up to ten times slower.

    /// The forward of one plane.
    fn normalise(self, input: &[f32], out: &mut [f32]) {
        for (out, &value) in out.iter_mut().zip(input) {
            let affine = self.affine(value);
            *out = if self.relu { affine.max(0.0) } else { affine };
        }
    }

    /// `(Σd, Σd·x̂)` over one plane, in f64 lanes added in a fixed order.
    fn gradient_sums(self, input: &[f32], dy: &[f32]) -> (f64, f64) {
        let mut sums = [0.0f64; LANES];
        let mut products = [0.0f64; LANES];
        let mut add = |lane: usize, value: f32, dy: f32| {
            let d = self.masked(value, dy);
            let normalised = (value - self.mean) * self.inverse_std;
            sums[lane] += f64::from(d);
            products[lane] += f64::from(d * normalised);
        };
        let whole = input.len() - input.len() % LANES;
        for (values, dys) in input[..whole]
            .chunks_exact(LANES)
            .zip(dy[..whole].chunks_exact(LANES))
        {
            for lane in 0..LANES {
                add(lane, values[lane], dys[lane]);
            }
        }
        for (lane, (&value, &dy)) in input[whole..].iter().zip(&dy[whole..]).enumerate() {
            add(lane, value, dy);
        }
        (sums.iter().sum(), products.iter().sum())
    }

    /// `dx` of one plane, with its group's `(mean(γ·d), mean(γ·d·x̂))` times 1/σ.
    fn input_gradient(
        self,
        input: &[f32],
        dy: &[f32],
        (mean_term, normalised_term): (f32, f32),
        out: &mut [f32],
    ) {
        for ((out, &value), &dy) in out.iter_mut().zip(input).zip(dy) {
            let d = self.masked(value, dy);
            let normalised = (value - self.mean) * self.inverse_std;
            *out = self.scale * d - mean_term - normalised * normalised_term;
        }
    }
}

/// `y` of the group norm `shape` of `x` with per-channel `gamma` and `beta`.
pub fn forward(shape: &NormShape, x: &[f32], gamma: &[f32], beta: &[f32]) -> Vec<f32> {
    shape.check(&[
        ("x", x.len(), shape.len()),
        ("gamma", gamma.len(), shape.channels),
        ("beta", beta.len(), shape.channels),
    ]);
    let stats = statistics(shape, x);
    let plane = shape.plane();
    let mut y = vec![0.0f32; x.len()];
    y.par_chunks_mut(plane)
        .zip(x.par_chunks(plane))
        .enumerate()
        .with_min_len(shape.planes_per_task())
        .for_each(|(index, (out, input))| {
            PlaneTerms::new(shape, &stats, (gamma, beta), index).normalise(input, out)
        });
    y
}

/// `dx`, `dγ` and `dβ` of the group norm `shape` of `x` (with `gamma`, `beta`) for the
/// output gradient `grad`.
pub fn backward(
    shape: &NormShape,
    x: &[f32],
    gamma: &[f32],
    beta: &[f32],
    grad: &[f32],
) -> NormGradients {
    shape.check(&[
        ("x", x.len(), shape.len()),
        ("gamma", gamma.len(), shape.channels),
        ("beta", beta.len(), shape.channels),
        ("grad", grad.len(), shape.len()),
    ]);
    let stats = statistics(shape, x);
    let plane = shape.plane();
    let planes_per_task = shape.planes_per_task();
    // Per plane: (Σd, Σd·x̂).
    let sums: Vec<(f64, f64)> = x
        .par_chunks(plane)
        .zip(grad.par_chunks(plane))
        .enumerate()
        .with_min_len(planes_per_task)
        .map(|(index, (input, dy))| {
            PlaneTerms::new(shape, &stats, (gamma, beta), index).gradient_sums(input, dy)
        })
        .collect();

    let channels = shape.channels;
    let mut grad_beta = vec![0.0f64; channels];
    let mut grad_gamma = vec![0.0f64; channels];
    for image in sums.chunks_exact(channels) {
        for (channel, &(d, d_normalised)) in image.iter().enumerate() {
            grad_beta[channel] += d;
            grad_gamma[channel] += d_normalised;
        }
    }
    // Per (image, group): the means of γ·d and γ·d·x̂ over the group, times 1/σ.
    let per_group = shape.channels_per_group();
    let count = (per_group * plane) as f64;
    let corrections: Vec<(f32, f32)> = sums
        .chunks_exact(per_group)
        .enumerate()
        .map(|(index, group)| {
            let first_channel = (index % shape.groups) * per_group;
            let (mut d, mut d_normalised) = (0.0f64, 0.0f64);
            for (offset, &(a, b)) in group.iter().enumerate() {
                let gamma = f64::from(gamma[first_channel + offset]);
                d += gamma * a;
                d_normalised += gamma * b;
            }
            let inverse_std = f64::from(stats[index].inverse_std);
            (
                (d / count * inverse_std) as f32,
                (d_normalised / count * inverse_std) as f32,
            )
        })
        .collect();

    let mut grad_input = vec![0.0f32; x.len()];
    grad_input
        .par_chunks_mut(plane)
        .zip(x.par_chunks(plane).zip(grad.par_chunks(plane)))
        .enumerate()
        .with_min_len(planes_per_task)
        .for_each(|(index, (out, (input, dy)))| {
            let terms = PlaneTerms::new(shape, &stats, (gamma, beta), index);
            terms.input_gradient(input, dy, corrections[index / per_group], out)
        });
    NormGradients {
        input: grad_input,
        gamma: grad_gamma.into_iter().map(|v| v as f32).collect(),
        beta: grad_beta.into_iter().map(|v| v as f32).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The group norm and its gradients in f64, straight from the definitions.
    fn reference(
        shape: &NormShape,
        x: &[f32],
        gamma: &[f32],
        beta: &[f32],
        grad: &[f32],
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let plane = shape.plane();
        let per_group = shape.channels_per_group();
        let count = (per_group * plane) as f64;
        let group_len = per_group * plane;
        let mut y = vec![0.0; x.len()];
        let mut dx = vec![0.0; x.len()];
        let mut dgamma = vec![0.0; shape.channels];
        let mut dbeta = vec![0.0; shape.channels];
        for (group_index, values) in x.chunks_exact(group_len).enumerate() {
            let offset = group_index * group_len;
            let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / count;
            let variance = values
                .iter()
                .map(|&v| (f64::from(v) - mean).powi(2))
                .sum::<f64>()
                / count;
            let inverse_std = 1.0 / (variance + NORM_EPSILON).sqrt();
            let first_channel = (group_index % shape.groups) * per_group;
            let mut g = vec![0.0; group_len];
            let mut normalised = vec![0.0; group_len];
            for i in 0..group_len {
                let channel = first_channel + i / plane;
                normalised[i] = (f64::from(values[i]) - mean) * inverse_std;
                let affine = normalised[i] * f64::from(gamma[channel]) + f64::from(beta[channel]);
                let passes = !shape.relu || affine > 0.0;
                y[offset + i] = if passes { affine } else { 0.0 };
                let d = if passes {
                    f64::from(grad[offset + i])
                } else {
                    0.0
                };
                dbeta[channel] += d;
                dgamma[channel] += d * normalised[i];
                g[i] = d * f64::from(gamma[channel]);
            }
            let mean_g = g.iter().sum::<f64>() / count;
            let mean_gn = g.iter().zip(&normalised).map(|(a, b)| a * b).sum::<f64>() / count;
            for i in 0..group_len {
                dx[offset + i] = inverse_std * (g[i] - mean_g - normalised[i] * mean_gn);
            }
        }
        (y, dx, dgamma, dbeta)
    }

    fn values(len: usize, seed: u64, offset: f32) -> Vec<f32> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0 + offset
            })
            .collect()
    }

    fn worst(got: &[f32], expected: &[f64]) -> f64 {
        let scale = expected.iter().fold(1e-3f64, |m, v| m.max(v.abs()));
        got.iter()
            .zip(expected)
            .map(|(&g, &e)| (f64::from(g) - e).abs() / scale)
            .fold(0.0, f64::max)
    }

    #[test]
    fn forward_and_gradients_match_the_definitions() {
        for (batch, channels, height, width, groups) in [
            (1, 3, 5, 7, 1),
            (2, 4, 3, 9, 4),
            (3, 6, 1, 1, 1),
            (2, 5, 2, 3, 5),
            (1, 8, 11, 13, 2),
        ] {
            for relu in [false, true] {
                let shape = NormShape {
                    batch,
                    channels,
                    height,
                    width,
                    groups,
                    relu,
                };
                let len = batch * channels * height * width;
                // An offset mean, so a variance taken carelessly would lose digits.
                let x = values(len, 1, 3.0);
                let gamma = values(channels, 2, 1.0);
                let beta = values(channels, 3, 0.0);
                let grad = values(len, 4, 0.0);
                let (y, dx, dgamma, dbeta) = reference(&shape, &x, &gamma, &beta, &grad);
                let got = backward(&shape, &x, &gamma, &beta, &grad);
                let errors = [
                    worst(&forward(&shape, &x, &gamma, &beta), &y),
                    worst(&got.input, &dx),
                    worst(&got.gamma, &dgamma),
                    worst(&got.beta, &dbeta),
                ];
                assert!(errors.iter().all(|&e| e < 1e-5), "{shape:?}: {errors:?}");
            }
        }
    }

    #[test]
    fn thread_counts_give_the_same_bits() {
        // 96 planes of 2,000 values: about a dozen tasks.
        let shape = NormShape {
            batch: 4,
            channels: 24,
            height: 40,
            width: 50,
            groups: 1,
            relu: true,
        };
        let len = 4 * 24 * 40 * 50;
        let (x, grad) = (values(len, 5, 0.5), values(len, 6, 0.0));
        let (gamma, beta) = (values(24, 7, 1.0), values(24, 8, 0.0));
        let run = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    (
                        forward(&shape, &x, &gamma, &beta),
                        backward(&shape, &x, &gamma, &beta, &grad),
                    )
                })
        };
        let one = run(1);
        for threads in [2, 4] {
            assert!(run(threads) == one, "{threads} threads differ from one");
        }
    }
}
