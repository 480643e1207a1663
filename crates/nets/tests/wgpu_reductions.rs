//! The reductions under the networks and the losses, on wgpu against a plain f64 computation on
//! the host, just below and just above 2¹⁸ elements per reduced row (issue 17).
//!
//! burn-wgpu 0.22.1 reduces an axis longer than 2¹⁸ wrongly; burn's `GroupNorm` flattens each
//! group into one such axis, so the release's layer norms were wrong at real sizes. The tests
//! that pin the defect assert that it is still there: when one fails, burn is fixed and
//! `tcod_nets::ops::norm` can go back to burn's `GroupNorm`.
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use burn::nn::GroupNormConfig;
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Tensor, TensorData};
use common::wgpu_device;
use tcod_nets::layers::{norm, NormKind, NORM_EPSILON};
use tcod_nets::Device;

/// 2¹⁸: the longest axis burn-wgpu 0.22.1 reduces right.
const LIMIT: usize = 1 << 18;

/// Deterministic values around 1 (an LCG), so the f64 reference needs no tensor library.
fn values(count: usize, seed: u64) -> Vec<f32> {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..count)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            1.0 + ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 3.0
        })
        .collect()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn mean64(row: &[f32]) -> f64 {
    row.iter().map(|&v| v as f64).sum::<f64>() / row.len() as f64
}

fn variance64(row: &[f32]) -> f64 {
    let mean = mean64(row);
    row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / row.len() as f64
}

/// Largest |a − b| / max(|b|, 1).
fn max_relative(a: &[f32], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (x as f64 - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

const TOLERANCE: f64 = 1e-4;

/// Rows of `n` elements, `rows` of them: `mean_dim`/`sum_dim` over the row.
fn row_reduction_errors(device: &Device, rows: usize, n: usize) -> (f64, f64) {
    let data = values(rows * n, n as u64);
    let x = Tensor::<2>::from_data(TensorData::new(data.clone(), [rows, n]), device);
    let means: Vec<f64> = data.chunks(n).map(mean64).collect();
    let sums: Vec<f64> = means.iter().map(|m| m * n as f64).collect();
    let mean_error = max_relative(&host(x.clone().mean_dim(1)), &means);
    let sum_error = max_relative(&host(x.sum_dim(1)), &sums);
    (mean_error, sum_error)
}

/// Measured on Mesa lavapipe (2026-12-16): right at 2¹⁸ − 4096 elements per row (1.3e-6), off
/// by 75 % at 2¹⁸ − 1, 7.5e-5 at exactly 2¹⁸ (the error depends on how the length divides, so
/// that borderline length is printed, not asserted), wrong again beyond.
#[test]
fn mean_dim_and_sum_dim_are_right_below_2_18_and_wrong_from_it() {
    let Some(device) = wgpu_device() else { return };
    for n in [LIMIT - 4096] {
        for rows in [1, 2] {
            let (mean, sum) = row_reduction_errors(&device, rows, n);
            eprintln!("n = {n}, {rows} row(s): mean_dim {mean:.2e}, sum_dim {sum:.2e}");
            assert!(
                mean <= TOLERANCE && sum <= TOLERANCE,
                "n = {n}: {mean}, {sum}"
            );
        }
    }
    for n in [LIMIT - 1, LIMIT + 1, LIMIT + 4096, 3 * LIMIT] {
        let (mean, sum) = row_reduction_errors(&device, 1, n);
        eprintln!("n = {n}: mean_dim {mean:.2e}, sum_dim {sum:.2e}");
        assert!(
            mean > TOLERANCE,
            "burn-wgpu's mean_dim is right at n = {n} now ({mean:.1e}): the one-axis-at-a-time \
             statistics in tcod_nets::ops::norm can go back to burn's GroupNorm"
        );
    }
}

/// f64 group statistics of `[batch, channels, h, w]` data and the normalised values.
fn normalised64(data: &[f32], dims: [usize; 4], groups: usize) -> Vec<f64> {
    let group_len = dims[1] / groups * dims[2] * dims[3];
    data.chunks(group_len)
        .flat_map(|group| {
            let mean = mean64(group);
            let scale = (variance64(group) + NORM_EPSILON).sqrt();
            group.iter().map(move |&v| (v as f64 - mean) / scale)
        })
        .collect()
}

fn group_norm_errors(device: &Device, kind: NormKind, dims: [usize; 4]) -> (f64, f64) {
    let data = values(dims.iter().product(), 7);
    let x = Tensor::<4>::from_data(TensorData::new(data.clone(), dims), device);
    let groups = kind.groups(dims[1]);
    let expected = normalised64(&data, dims, groups);
    let burn_norm = GroupNormConfig::new(groups, dims[1])
        .with_epsilon(NORM_EPSILON)
        .init(device);
    let ours = norm(kind, dims[1], device);
    (
        max_relative(&host(burn_norm.forward(x.clone())), &expected),
        max_relative(&host(ours.forward(x)), &expected),
    )
}

/// Θ's full-resolution layer norm normalises 24·H·W values per group: below and above 2¹⁸.
#[test]
fn layer_norm_of_more_than_2_18_values_is_wrong_in_burn_and_right_in_ours() {
    let Some(device) = wgpu_device() else { return };
    for (dims, burn_right) in [
        ([1, 24, 64, 160], true),   // 245,760 per group
        ([2, 16, 120, 128], true),  // 245,760 per group, two groups
        ([1, 24, 112, 144], false), // 387,072
        ([1, 48, 80, 80], false),   // 307,200 (Φ's first level at 160²)
    ] {
        let (burn_error, our_error) = group_norm_errors(&device, NormKind::Layer, dims);
        eprintln!("layer norm {dims:?}: burn {burn_error:.2e}, ours {our_error:.2e}");
        assert!(our_error <= TOLERANCE, "ours at {dims:?}: {our_error}");
        if burn_right {
            assert!(burn_error <= TOLERANCE, "burn at {dims:?}: {burn_error}");
        } else {
            assert!(
                burn_error > TOLERANCE,
                "burn's GroupNorm is right at {dims:?} now: tcod_nets::ops::norm can go back to it"
            );
        }
    }
}

/// Instance norm reduces H·W per channel: right in both up to 2¹⁸ per channel, ours beyond.
#[test]
fn instance_norm_is_right_on_wgpu() {
    let Some(device) = wgpu_device() else { return };
    for dims in [[2, 3, 37, 53], [1, 2, 600, 640]] {
        let (burn_error, our_error) = group_norm_errors(&device, NormKind::Instance, dims);
        eprintln!("instance norm {dims:?}: burn {burn_error:.2e}, ours {our_error:.2e}");
        assert!(our_error <= TOLERANCE, "ours at {dims:?}: {our_error}");
    }
}

/// The losses are masked means, `Σ mask·err / Σ mask`, over B·H·W: full-tensor sums and means
/// of up to millions of elements.
#[test]
fn full_sums_and_means_are_right() {
    let Some(device) = wgpu_device() else { return };
    for dims in [[1, 1, 512, 511], [1, 1, 512, 513], [8, 1, 480, 640]] {
        let data = values(dims.iter().product(), 3);
        let x = Tensor::<4>::from_data(TensorData::new(data.clone(), dims), &device);
        let mean = mean64(&data);
        let sum = mean * data.len() as f64;
        let mean_error = max_relative(&host(x.clone().mean()), &[mean]);
        let sum_error = max_relative(&host(x.sum()), &[sum]);
        eprintln!("{dims:?}: mean {mean_error:.2e}, sum {sum_error:.2e}");
        assert!(mean_error <= TOLERANCE, "mean of {dims:?}: {mean_error}");
        assert!(sum_error <= TOLERANCE, "sum of {dims:?}: {sum_error}");
    }
}

/// `pool` (3×3, stride 2, padding 1) on a tensor of more than 2¹⁸ elements per channel.
#[test]
fn max_pool_is_right() {
    let Some(device) = wgpu_device() else { return };
    let dims = [1, 2, 513, 640];
    let [_, channels, height, width] = dims;
    let data = values(dims.iter().product(), 5);
    let x = Tensor::<4>::from_data(TensorData::new(data.clone(), dims), &device);
    let pooled = host(max_pool2d(
        x,
        MaxPoolOptions::new([3, 3])
            .with_stride([2, 2])
            .with_padding([1, 1]),
    ));
    let (out_h, out_w) = (height.div_ceil(2), width.div_ceil(2));
    let mut expected = Vec::with_capacity(channels * out_h * out_w);
    for c in 0..channels {
        for oy in 0..out_h {
            for ox in 0..out_w {
                let mut best = f32::NEG_INFINITY;
                for y in (2 * oy).saturating_sub(1)..(2 * oy + 2).min(height) {
                    for x in (2 * ox).saturating_sub(1)..(2 * ox + 2).min(width) {
                        best = best.max(data[(c * height + y) * width + x]);
                    }
                }
                expected.push(best as f64);
            }
        }
    }
    let error = max_relative(&pooled, &expected);
    assert_eq!(error, 0.0, "max-pool differs by {error}");
}

/// Θ's batch norms in training reduce B·H·W per channel.
#[test]
fn batch_norm_statistics_in_training_are_right() {
    let Some(device) = wgpu_device() else { return };
    for dims in [[2, 3, 256, 500], [4, 2, 300, 320]] {
        let [batch, channels, height, width] = dims;
        let data = values(dims.iter().product(), 11);
        let x = Tensor::<4>::from_data(TensorData::new(data.clone(), dims), &device);
        let result = burn::tensor::module::batch_norm_train(
            x,
            Tensor::ones([channels], &device),
            Tensor::zeros([channels], &device),
            NORM_EPSILON,
        );
        let plane = height * width;
        let per_channel: Vec<Vec<f32>> = (0..channels)
            .map(|c| {
                (0..batch)
                    .flat_map(|b| {
                        let start = (b * channels + c) * plane;
                        data[start..start + plane].iter().copied()
                    })
                    .collect()
            })
            .collect();
        let means: Vec<f64> = per_channel.iter().map(|v| mean64(v)).collect();
        let variances: Vec<f64> = per_channel.iter().map(|v| variance64(v)).collect();
        let mean_error = max_relative(&host(result.mean), &means);
        let variance_error = max_relative(&host(result.variance), &variances);
        eprintln!("batch norm {dims:?}: mean {mean_error:.2e}, variance {variance_error:.2e}");
        if per_channel[0].len() < LIMIT - 4096 {
            assert!(mean_error <= TOLERANCE, "{dims:?}: {mean_error}");
            assert!(variance_error <= TOLERANCE, "{dims:?}: {variance_error}");
        } else {
            // The same defect: Θ's residual blocks' batch norm computes wrong training
            // statistics on wgpu once batch × crop exceeds about 2¹⁸ pixels per channel.
            assert!(
                mean_error > TOLERANCE,
                "burn's batch_norm_train is right at {dims:?} now ({mean_error:.1e})"
            );
        }
    }
}

/// Σ over N, H and W of `seed`, per channel, in f64: the gradient of a per-channel parameter
/// broadcast over `[N, C, H, W]` when the output's gradient is `seed`.
fn channel_sums64(seed: &[f32], dims: [usize; 4]) -> Vec<f64> {
    let [batch, channels, height, width] = dims;
    let plane = height * width;
    (0..channels)
        .map(|c| {
            (0..batch)
                .map(|n| {
                    let start = (n * channels + c) * plane;
                    seed[start..start + plane]
                        .iter()
                        .map(|&v| v as f64)
                        .sum::<f64>()
                })
                .sum()
        })
        .collect()
}

/// The gradient of a per-channel parameter over N·H·W > 2¹⁸ values, as the networks' norms
/// and biases produce it in training: an implicit broadcast (burn-autodiff reduces its gradient
/// with one multi-axis `sum_dims`), an explicit `expand` (one axis at a time, what
/// `tcod_nets::ops::norm` and `batch_norm` use), and a convolution's own bias (burn sums N·H·W in
/// one axis; off flex `tcod_nets::ops::conv` adds conv biases by `expand`).
#[test]
fn per_channel_parameter_gradients_over_more_than_2_18_values() {
    let Some(device) = wgpu_device() else { return };
    let device = device.autodiff();
    let dims = [4, 2, 256, 272]; // 278,528 values per channel
    let seed_data = values(dims.iter().product(), 11);
    let expected = channel_sums64(&seed_data, dims);
    let seed = Tensor::<4>::from_data(TensorData::new(seed_data, dims), &device);
    let x = Tensor::<4>::zeros(dims, &device);
    let gradient_of = |bias: Tensor<1>, output: Tensor<4>| {
        let grads = (output * seed.clone()).sum().backward();
        host(bias.grad(&grads).expect("bias gradient"))
    };

    let bias = Tensor::<1>::zeros([2], &device).require_grad();
    let implicit = gradient_of(bias.clone(), x.clone() + bias.clone().reshape([1, 2, 1, 1]));
    let bias = Tensor::<1>::zeros([2], &device).require_grad();
    let expanded = gradient_of(
        bias.clone(),
        x.clone() + bias.clone().reshape([1, 2, 1, 1]).expand(dims),
    );
    let conv = burn::nn::conv::Conv2dConfig::new([2, 2], [1, 1]).init(&device);
    let conv_bias = conv.bias.clone().unwrap().val();
    let convolved = gradient_of(conv_bias, conv.forward(x));

    // A per-sample statistic broadcast over C·H·W (a layer norm's mean): 2 × 24·112·144.
    let sample_dims = [2, 24, 112, 144];
    let sample_seed_data = values(sample_dims.iter().product(), 13);
    let per_sample: Vec<f64> = sample_seed_data
        .chunks(24 * 112 * 144)
        .map(|chunk| chunk.iter().map(|&v| v as f64).sum())
        .collect();
    let sample_seed =
        Tensor::<4>::from_data(TensorData::new(sample_seed_data, sample_dims), &device);
    let statistic = Tensor::<1>::zeros([2], &device).require_grad();
    let broadcast =
        Tensor::<4>::zeros(sample_dims, &device) + statistic.clone().reshape([2, 1, 1, 1]);
    let grads = (broadcast * sample_seed).sum().backward();
    let sample_broadcast = max_relative(&host(statistic.grad(&grads).unwrap()), &per_sample);
    eprintln!("per-sample statistic broadcast over 387,072 values: {sample_broadcast:.2e}");
    assert!(
        sample_broadcast > TOLERANCE,
        "an implicit broadcast's gradient over C·H·W is right on wgpu now ({sample_broadcast:.1e}): \
         tcod_nets::ops::norm need not expand its statistics"
    );

    let (implicit, expanded, convolved) = (
        max_relative(&implicit, &expected),
        max_relative(&expanded, &expected),
        max_relative(&convolved, &expected),
    );
    eprintln!(
        "per-channel gradient over {} values: implicit broadcast {implicit:.2e}, expand \
         {expanded:.2e}, conv bias {convolved:.2e}",
        dims[0] * dims[2] * dims[3]
    );
    // Measured on lavapipe: implicit (over N, H, W) 2.1e-7, expand 3.6e-8, conv bias 5.9e-2.
    assert!(expanded <= TOLERANCE, "expand's gradient: {expanded}");
    assert!(
        implicit <= TOLERANCE,
        "the implicit broadcast's gradient: {implicit}"
    );
    assert!(
        convolved > TOLERANCE,
        "burn's conv bias gradient is right over {} values now ({convolved:.1e}): \
         tcod_nets::ops::conv can add conv biases through burn's conv again",
        dims[0] * dims[2] * dims[3]
    );
}
