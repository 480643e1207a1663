//! tcod's training convolution (`tcod_nets::ops::train_conv`) against burn's convolution under
//! autodiff on flex: the output, the input gradient and the weight and bias gradients of every
//! convolution shape of Θ and Φ, batch 1 and 4, odd sizes; and its gradient kernels' bits across
//! instruction sets and thread counts.

mod common;

use burn::nn::conv::Conv2d;
use burn::tensor::{Distribution, Tensor, TensorData};
use common::convs::{layer_on, network_shapes, relative_error, values};
use tcod_nets::layers::{reflect_conv, reflect_pad1, zero_pad_conv};
use tcod_nets::ops::cpu_conv::{
    input_gradient_with, parameter_gradients_with, ConvShape, Isa, Padding,
};
use tcod_nets::ops::train_conv;
use tcod_nets::Device;

/// The four results of one convolution under autodiff: `y`, `dL/dx`, `dL/dW`, `dL/db` for
/// `L = Σ y·r`, `r` fixed pseudo-random values of `y`'s shape.
struct Results {
    output: Vec<f32>,
    input: Vec<f32>,
    weight: Vec<f32>,
    bias: Vec<f32>,
    /// `r`.
    loss_weights: Vec<f32>,
    /// `[N, out, H', W']`.
    output_dims: [usize; 4],
}

/// `dL/db = Σ_{n,y,x} r[n][o][y][x]`, summed in f64. The bias gradient is compared with this,
/// not with burn's, whose f32 sum is itself off by up to 2e-5 where the terms cancel.
fn exact_bias_gradient(loss_weights: &[f32], output_dims: [usize; 4]) -> Vec<f32> {
    let [_, channels, height, width] = output_dims;
    let mut sums = vec![0f64; channels];
    for (plane, values) in loss_weights.chunks_exact(height * width).enumerate() {
        sums[plane % channels] += values.iter().map(|v| *v as f64).sum::<f64>();
    }
    sums.into_iter().map(|sum| sum as f32).collect()
}

fn run(conv: &Conv2d, x: &Tensor<4>, op: impl Fn(&Conv2d, Tensor<4>) -> Tensor<4>) -> Results {
    let x = x.clone().require_grad();
    let y = op(conv, x.clone());
    let dims = y.dims();
    // Mostly positive, so that sums over positions do not cancel to nothing.
    let loss_weights: Vec<f32> = pseudo_random(dims.iter().product(), 9)
        .into_iter()
        .map(|v| v + 0.5)
        .collect();
    let r = Tensor::<4>::from_data(TensorData::new(loss_weights.clone(), dims), &x.device());
    let gradients = (y.clone() * r).sum().backward();
    let grad = |t: Option<Tensor<4>>| values(t.expect("a gradient"));
    Results {
        output: values(y),
        input: grad(x.grad(&gradients)),
        weight: grad(conv.weight.grad(&gradients)),
        bias: values(conv.bias.as_ref().unwrap().grad(&gradients).unwrap()),
        loss_weights,
        output_dims: dims,
    }
}

/// burn's own path: its padding (the house's index selections for a reflection), then
/// `Conv2d::forward` under autodiff.
fn burn_conv(reflect: bool) -> impl Fn(&Conv2d, Tensor<4>) -> Tensor<4> {
    move |conv, x| {
        if reflect {
            conv.forward(reflect_pad1(x))
        } else {
            conv.forward(x)
        }
    }
}

fn tcod_conv(reflect: bool) -> impl Fn(&Conv2d, Tensor<4>) -> Tensor<4> {
    move |conv, x| {
        if reflect {
            reflect_conv(conv, x)
        } else {
            zero_pad_conv(conv, x)
        }
    }
}

#[test]
fn every_network_convolution_and_its_gradients_match_burn_under_autodiff() {
    let device = Device::flex().autodiff();
    let shapes = network_shapes();
    assert!(shapes.len() >= 20, "{shapes:?}");
    // Batch 1 and 4, odd sizes, one-pixel sides (reflection becomes repetition), small images
    // the weight gradient stacks side by side, and a wide one.
    let sizes = [(1, 13, 11), (4, 6, 9), (1, 1, 7), (4, 5, 1), (2, 3, 130)];
    // An image the weight gradient cuts into several bands of rows, for the layers that see
    // large images in the networks (the deep ones never do, and would cost minutes in CI).
    let large = (1, 40, 130);
    let mut worst = [0.0f32; 4];
    for &(channels_in, channels_out, kernel, reflect) in &shapes {
        let conv = layer_on(channels_in, channels_out, kernel, reflect, &device);
        let few_channels = channels_in * channels_out <= 72 * 48;
        for (batch, height, width) in sizes.into_iter().chain(few_channels.then_some(large)) {
            let x = Tensor::random(
                [batch, channels_in, height, width],
                Distribution::Normal(0.0, 1.0),
                &device,
            );
            assert!(
                train_conv::applies(&conv, &x, reflect),
                "{channels_in}→{channels_out} k{kernel} reflect {reflect} would run burn's"
            );
            let expected = run(&conv, &x, burn_conv(reflect));
            let got = run(&conv, &x, tcod_conv(reflect));
            let errors = [
                relative_error(&got.output, &expected.output),
                relative_error(&got.input, &expected.input),
                relative_error(&got.weight, &expected.weight),
                relative_error(
                    &got.bias,
                    &exact_bias_gradient(&got.loss_weights, got.output_dims),
                ),
            ];
            for (name, (error, worst)) in ["output", "dx", "dW", "db"]
                .iter()
                .zip(errors.iter().zip(worst.iter_mut()))
            {
                assert!(
                    *error <= 1e-5,
                    "{channels_in}→{channels_out} k{kernel} reflect {reflect} at \
                     {batch}x{height}x{width}: {name} relative error {error:e}"
                );
                *worst = worst.max(*error);
            }
        }
    }
    eprintln!(
        "{} shapes × {} sizes (and 40x130 for the wide layers), worst relative error: output \
         {:e}, dx {:e}, dW {:e}, db {:e}",
        shapes.len(),
        sizes.len(),
        worst[0],
        worst[1],
        worst[2],
        worst[3]
    );
}

/// Deterministic pseudo-random values in [−1, 1).
fn pseudo_random(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| ((((i + 1) * 2654435761 + seed * 40503) % 4001) as f32 / 2000.0) - 1.0)
        .collect()
}

#[test]
fn the_gradient_kernels_give_the_same_bits_on_every_instruction_set_and_thread_count() {
    let shapes = [
        (4, 24, 24, 3, Padding::Reflect1, 37, 29),
        (2, 5, 24, 3, Padding::Zero(1), 16, 16),
        (1, 24, 48, 5, Padding::Zero(2), 9, 21),
        (3, 48, 24, 1, Padding::Zero(0), 11, 7),
        (4, 24, 1, 3, Padding::Reflect1, 64, 64),
    ];
    let mut compared = Vec::new();
    for (batch, channels_in, channels_out, kernel, padding, height, width) in shapes {
        let shape = ConvShape {
            batch,
            channels_in,
            height,
            width,
            channels_out,
            kernel,
            padding,
        };
        let [out_height, out_width] = shape.output_size();
        let input = pseudo_random(batch * channels_in * height * width, 1);
        let weight = pseudo_random(channels_out * channels_in * kernel * kernel, 2);
        let grad = pseudo_random(batch * channels_out * out_height * out_width, 3);
        let reference_input = input_gradient_with(Isa::Portable, &shape, &weight, &grad).unwrap();
        let reference_params =
            parameter_gradients_with(Isa::Portable, &shape, &input, &grad).unwrap();
        for threads in [1, 2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
                if !isa.is_available() {
                    continue;
                }
                let (input_grad, params) = pool.install(|| {
                    (
                        input_gradient_with(isa, &shape, &weight, &grad).unwrap(),
                        parameter_gradients_with(isa, &shape, &input, &grad).unwrap(),
                    )
                });
                assert!(
                    input_grad == reference_input && params == reference_params,
                    "{shape:?} on {} with {threads} threads differs from portable on one",
                    isa.name()
                );
                compared.push((isa.name(), threads));
            }
        }
    }
    compared.sort();
    compared.dedup();
    eprintln!("bit-identical to portable: {compared:?}");
}

#[test]
fn gradient_kernels_refuse_wrong_lengths_and_name_the_buffer() {
    let shape = ConvShape {
        batch: 1,
        channels_in: 2,
        height: 4,
        width: 5,
        channels_out: 3,
        kernel: 3,
        padding: Padding::Zero(1),
    };
    let error = parameter_gradients_with(Isa::detect(), &shape, &[0.0; 40], &[0.0; 59])
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("output gradient") && error.contains("60"),
        "{error}"
    );
    let error = input_gradient_with(Isa::detect(), &shape, &[0.0; 53], &[0.0; 60])
        .unwrap_err()
        .to_string();
    assert!(error.contains("weights") && error.contains("54"), "{error}");
}
