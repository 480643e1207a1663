//! Reflection padding and bilinear resizing written as index selections along one image axis
//! at a time: the form autodiff and the GPU backends run (burn-flex inference uses
//! [`cpu_conv`](super::cpu_conv)'s kernels instead).
//!
//! Why selections: each one's backward is a single scatter-add into one zeroed tensor. The
//! concatenations this replaces zeroed a full-size tensor per slice in the backward and summed
//! them, and burn-cubecl 0.22.1's `interpolate` backward panics on wgpu (issue 17:
//! `crates/nets/tests/wgpu_step.rs` runs Θ's training step there).
//!
//! Bilinear weights follow PyTorch's `interpolate(mode="bilinear", antialias=False)`: the
//! source of output `o` is `o·(in−1)/(out−1)` with aligned corners, else
//! `max((o+½)·in/out − ½, 0)`, between rows `⌊src⌋` and `min(⌊src⌋+1, in−1)`.

use burn::tensor::{Device, Int, Tensor, TensorData};

/// Reflection padding by one pixel on every side (PyTorch's `ReflectionPad2d(1)`). When a
/// side is one pixel long, whose reflection is undefined (16×16 inputs reach 1×1 at the U-Net's
/// bottom), both axes repeat their edge pixels instead, as [`cpu_conv`](super::cpu_conv)'s staging does.
pub fn reflect_pad1(x: Tensor<4>) -> Tensor<4> {
    let [_, _, height, width] = x.dims();
    let repeat = height < 2 || width < 2;
    let x = select_axis(x, 3, &padding_indices(width, repeat));
    select_axis(x, 2, &padding_indices(height, repeat))
}

/// `[1, 0, 1, …, n−1, n−2]` (reflection) or `[0, 0, 1, …, n−1, n−1]` (repetition).
fn padding_indices(size: usize, repeat: bool) -> Vec<usize> {
    let (before, after) = if repeat { (0, size - 1) } else { (1, size - 2) };
    std::iter::once(before)
        .chain(0..size)
        .chain(std::iter::once(after))
        .collect()
}

/// Bilinear resampling of `[N, C, H, W]` to `size = [height, width]`.
pub fn resize_bilinear(x: Tensor<4>, size: [usize; 2], align_corners: bool) -> Tensor<4> {
    let [_, _, height, width] = x.dims();
    let x = if size[1] == width {
        x
    } else {
        lerp_axis(x, 3, size[1], align_corners)
    };
    if size[0] == height {
        x
    } else {
        lerp_axis(x, 2, size[0], align_corners)
    }
}

/// The two source indices and weights of every output position along an axis.
#[derive(Debug, Clone, PartialEq)]
struct AxisTaps {
    lower: Vec<usize>,
    upper: Vec<usize>,
    upper_weight: Vec<f32>,
}

fn axis_taps(input: usize, output: usize, align_corners: bool) -> AxisTaps {
    let mut taps = AxisTaps {
        lower: Vec::with_capacity(output),
        upper: Vec::with_capacity(output),
        upper_weight: Vec::with_capacity(output),
    };
    for o in 0..output {
        let source = if align_corners {
            if output > 1 {
                o as f64 * (input as f64 - 1.0) / (output as f64 - 1.0)
            } else {
                0.0
            }
        } else {
            ((o as f64 + 0.5) * input as f64 / output as f64 - 0.5).max(0.0)
        };
        let lower = (source.floor() as usize).min(input - 1);
        taps.lower.push(lower);
        taps.upper.push((lower + 1).min(input - 1));
        taps.upper_weight
            .push((source - lower as f64).clamp(0.0, 1.0) as f32);
    }
    taps
}

/// Linear interpolation along `axis` (2 or 3) to `output` positions.
fn lerp_axis(x: Tensor<4>, axis: usize, output: usize, align_corners: bool) -> Tensor<4> {
    let input = x.dims()[axis];
    let device = x.device();
    let taps = axis_taps(input, output, align_corners);
    let mut weight_dims = [1usize; 4];
    weight_dims[axis] = output;
    let weights = |values: Vec<f32>| -> Tensor<4> {
        Tensor::from_data(TensorData::new(values, weight_dims), &device)
    };
    let lower_weight = weights(taps.upper_weight.iter().map(|w| 1.0 - w).collect());
    let upper_weight = weights(taps.upper_weight);
    select_axis(x.clone(), axis, &taps.lower) * lower_weight
        + select_axis(x, axis, &taps.upper) * upper_weight
}

/// `x.select(axis, indices)` for `axis` 2 or 3.
///
/// On burn-flex the image is viewed as a matrix first: its 2-d select copies whole rows (or
/// runs a plain loop along them) and its 2-d scatter-add is a plain loop, where the 4-d forms
/// divide every element's index into coordinates, and the 4-d scatter-add runs on one thread.
/// The GPU kernels work per line along the selected axis and are used as they are.
fn select_axis(x: Tensor<4>, axis: usize, indices: &[usize]) -> Tensor<4> {
    debug_assert!(axis == 2 || axis == 3);
    let [batch, channels, height, width] = x.dims();
    let device = x.device();
    if !is_flex(&device) {
        return x.select(axis, index_tensor(indices.iter().copied(), &device));
    }
    match axis {
        3 => x
            .reshape([batch * channels * height, width])
            .select(1, index_tensor(indices.iter().copied(), &device))
            .reshape([batch, channels, height, indices.len()]),
        _ => {
            let rows = (0..batch * channels)
                .flat_map(|plane| indices.iter().map(move |&i| plane * height + i));
            x.reshape([batch * channels * height, width])
                .select(0, index_tensor(rows, &device))
                .reshape([batch, channels, indices.len(), width])
        }
    }
}

fn index_tensor(indices: impl Iterator<Item = usize>, device: &Device) -> Tensor<1, Int> {
    let values: Vec<i64> = indices.map(|i| i as i64).collect();
    let count = values.len();
    Tensor::from_data(TensorData::new(values, [count]), device)
}

/// Whether `device` is burn-flex (with or without autodiff).
fn is_flex(device: &Device) -> bool {
    device.clone().without_autodiff() == Device::flex()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn padding_indices_mirror_or_repeat_the_border_pixel() {
        assert_eq!(padding_indices(4, false), [1, 0, 1, 2, 3, 2]);
        assert_eq!(padding_indices(2, false), [1, 0, 1, 0]);
        assert_eq!(padding_indices(3, true), [0, 0, 1, 2, 2]);
        assert_eq!(padding_indices(1, true), [0, 0, 0]);
    }

    #[test]
    fn halving_averages_pairs_and_doubling_uses_quarter_weights() {
        let half = axis_taps(6, 3, false);
        assert_eq!((half.lower, half.upper), (vec![0, 2, 4], vec![1, 3, 5]));
        assert!(half.upper_weight.iter().all(|w| (w - 0.5).abs() < 1e-7));
        let double = axis_taps(3, 6, false);
        // out[0] clamps to x[0]; out[1] = ¾x[0] + ¼x[1]; out[2] = ¼x[0] + ¾x[1]; …
        assert_eq!(double.lower, [0, 0, 0, 1, 1, 2]);
        assert_eq!(double.upper, [1, 1, 1, 2, 2, 2]);
        // (the last weight pairs x[2] with itself)
        let expected = [0.0, 0.25, 0.75, 0.25, 0.75, 0.25];
        for (w, e) in double.upper_weight.iter().zip(expected) {
            assert!((w - e).abs() < 1e-7, "{w} vs {e}");
        }
        let aligned = axis_taps(3, 5, true);
        assert_eq!(aligned.lower, [0, 0, 1, 1, 2]);
        assert_eq!(aligned.upper_weight, [0.0, 0.5, 0.0, 0.5, 0.0]);
    }
}
