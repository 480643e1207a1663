//! The CPU convolution kernel (`tcod_nets::ops::cpu_conv`) against burn's own convolution on flex,
//! its fused reflection padding against padding first, its instruction sets against each other
//! and its results across thread counts.

mod common;

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::module::{interpolate, max_pool2d};
use burn::tensor::ops::{InterpolateMode, InterpolateOptions, MaxPoolOptions};
use burn::tensor::Tensor;
use common::convs::{layer, network_shapes, random, relative_error, values};
use tcod_nets::layers::{
    downsample2, max_pool, reflect_conv, reflect_pad1, resize_bilinear, upsample2, zero_pad_conv,
};
use tcod_nets::ops::cpu_conv::{conv2d, conv2d_with, ConvError, ConvShape, Isa, Padding};
use tcod_nets::Device;

/// Burn's convolution of the same layer, padding by burn's own pad first for an `rconv`.
fn burn_reference(conv: &Conv2d, x: Tensor<4>, reflect: bool) -> Tensor<4> {
    if reflect {
        conv.forward(reflect_pad1(x))
    } else {
        conv.forward(x)
    }
}

fn through_seam(conv: &Conv2d, x: Tensor<4>, reflect: bool) -> Tensor<4> {
    if reflect {
        reflect_conv(conv, x)
    } else {
        zero_pad_conv(conv, x)
    }
}

#[test]
fn every_network_convolution_matches_burn_on_flex() {
    let device = Device::flex();
    let shapes = network_shapes();
    assert!(shapes.len() >= 20, "{shapes:?}");
    assert!(shapes.iter().any(|s| s.2 == 5) && shapes.iter().any(|s| s.2 == 1));
    // Odd sizes, a batch of 4, and one-pixel sides (reflection becomes repetition).
    // Widths past one tile (48 or 128 positions) store most tiles straight to the output.
    let sizes = [
        (1, 13, 11),
        (4, 6, 9),
        (1, 1, 7),
        (2, 5, 1),
        (1, 16, 16),
        (2, 3, 130),
    ];
    let mut worst = 0.0f32;
    for &(channels_in, channels_out, kernel, reflect) in &shapes {
        let conv = layer(channels_in, channels_out, kernel, reflect);
        for (batch, height, width) in sizes {
            let x = random([batch, channels_in, height, width], &device);
            let expected = burn_reference(&conv, x.clone(), reflect);
            let got = through_seam(&conv, x, reflect);
            assert_eq!(got.dims(), expected.dims());
            let error = relative_error(&values(got), &values(expected));
            assert!(
                error <= 1e-5,
                "{channels_in}→{channels_out} k{kernel} reflect {reflect} at \
                 {batch}x{height}x{width}: relative error {error}"
            );
            worst = worst.max(error);
        }
    }
    eprintln!(
        "{} shapes × {} sizes, worst relative error {worst:e}",
        shapes.len(),
        sizes.len()
    );
}

#[test]
fn fused_reflection_gives_the_bits_of_padding_first() {
    let device = Device::flex();
    for (batch, channels_in, height, width) in [(1, 5, 7, 9), (4, 3, 2, 2), (1, 2, 1, 6)] {
        let x = random([batch, channels_in, height, width], &device);
        let weight = values(random([6, channels_in, 3, 3], &device));
        let bias = values(random([1, 1, 1, 6], &device));
        let fused_shape = ConvShape {
            batch,
            channels_in,
            height,
            width,
            channels_out: 6,
            kernel: 3,
            padding: Padding::Reflect1,
        };
        let fused = conv2d(&fused_shape, &values(x.clone()), &weight, Some(&bias)).unwrap();
        let padded_shape = ConvShape {
            height: height + 2,
            width: width + 2,
            padding: Padding::Zero(0),
            ..fused_shape
        };
        let unfused = conv2d(
            &padded_shape,
            &values(reflect_pad1(x)),
            &weight,
            Some(&bias),
        )
        .unwrap();
        assert_eq!(fused, unfused, "{batch}x{channels_in}x{height}x{width}");
    }
}

#[test]
fn zero_padding_in_the_kernel_gives_the_bits_of_padding_first() {
    let device = Device::flex();
    let x = random([2, 4, 6, 5], &device);
    let weight = values(random([3, 4, 5, 5], &device));
    let shape = ConvShape {
        batch: 2,
        channels_in: 4,
        height: 6,
        width: 5,
        channels_out: 3,
        kernel: 5,
        padding: Padding::Zero(2),
    };
    let fused = conv2d(&shape, &values(x.clone()), &weight, None).unwrap();
    let padded = x.pad((2, 2, 2, 2), burn::tensor::ops::PadMode::Constant(0.0));
    let padded_shape = ConvShape {
        height: 10,
        width: 9,
        padding: Padding::Zero(0),
        ..shape
    };
    let unfused = conv2d(&padded_shape, &values(padded), &weight, None).unwrap();
    assert_eq!(fused, unfused);
}

fn large_case() -> (ConvShape, Vec<f32>, Vec<f32>, Vec<f32>) {
    let device = Device::flex();
    let shape = ConvShape {
        batch: 2,
        channels_in: 19,
        height: 37,
        width: 103,
        channels_out: 10,
        kernel: 3,
        padding: Padding::Reflect1,
    };
    let input = values(random([2, 19, 37, 103], &device));
    let weight = values(random([10, 19, 3, 3], &device));
    let bias = values(random([1, 1, 1, 10], &device));
    (shape, input, weight, bias)
}

#[test]
fn one_two_and_four_threads_give_the_same_bits() {
    let (shape, input, weight, bias) = large_case();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| conv2d(&shape, &input, &weight, Some(&bias)).unwrap())
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(4));
}

#[test]
fn every_instruction_set_gives_the_portable_bits() {
    let (shape, input, weight, bias) = large_case();
    let portable = conv2d_with(Isa::Portable, &shape, &input, &weight, Some(&bias)).unwrap();
    let mut compared = vec![];
    for isa in Isa::ALL {
        if !isa.is_available() {
            eprintln!("{}: not on this CPU, skipped", isa.name());
            continue;
        }
        for kernel in [1, 3, 5] {
            let shape = ConvShape {
                kernel,
                padding: Padding::Zero((kernel - 1) / 2),
                ..shape
            };
            let weight: Vec<f32> = (0..10 * 19 * kernel * kernel)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) / 70.0)
                .collect();
            let reference = conv2d_with(Isa::Portable, &shape, &input, &weight, None).unwrap();
            let got = conv2d_with(isa, &shape, &input, &weight, None).unwrap();
            assert_eq!(got, reference, "{} k{kernel}", isa.name());
        }
        let got = conv2d_with(isa, &shape, &input, &weight, Some(&bias)).unwrap();
        assert_eq!(got, portable, "{}", isa.name());
        // One output channel has a tile shape of its own.
        let single = ConvShape {
            channels_out: 1,
            ..shape
        };
        let filter = &weight[..19 * 9];
        let reference = conv2d_with(Isa::Portable, &single, &input, filter, Some(&bias[..1]));
        let got = conv2d_with(isa, &single, &input, filter, Some(&bias[..1]));
        assert_eq!(
            got.unwrap(),
            reference.unwrap(),
            "{} single channel",
            isa.name()
        );
        compared.push(isa.name());
    }
    eprintln!("compared with portable: {compared:?}");
}

#[test]
fn layers_it_does_not_cover_go_to_burn_and_autodiff_keeps_its_gradients() {
    let device = Device::flex();
    // Stride 2: not covered, burn's result exactly.
    let strided = Conv2dConfig::new([3, 4], [3, 3])
        .with_stride([2, 2])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(&device);
    let x = random([1, 3, 9, 8], &device);
    assert_eq!(
        values(zero_pad_conv(&strided, x.clone())),
        values(strided.forward(x))
    );
    // Under autodiff the seam hands over to the training kernels (tests/train_conv.rs).
    let autodiff = device.clone().autodiff();
    let conv = Conv2dConfig::new([2, 3], [3, 3]).init(&autodiff);
    let x = random([1, 2, 5, 6], &autodiff).require_grad();
    let y = reflect_conv(&conv, x.clone());
    let gradients = y.sum().backward();
    let grad = x.grad(&gradients).expect("a gradient for the input");
    assert_eq!(grad.dims(), [1, 2, 5, 6]);
    assert!(values(grad).iter().any(|g| *g != 0.0));
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let shape = ConvShape {
        batch: 1,
        channels_in: 2,
        height: 4,
        width: 4,
        channels_out: 3,
        kernel: 3,
        padding: Padding::Zero(1),
    };
    let error = conv2d(&shape, &[0.0; 31], &[0.0; 54], None).unwrap_err();
    assert!(matches!(
        error,
        ConvError::Length {
            what: "the input",
            got: 31,
            expected: 32
        }
    ));
    let error = conv2d(&shape, &[0.0; 32], &[0.0; 54], Some(&[0.0; 2])).unwrap_err();
    assert!(error.to_string().contains("the bias"), "{error}");
    let too_small = ConvShape { kernel: 7, ..shape };
    let error = conv2d(&too_small, &[0.0; 32], &[0.0; 2 * 3 * 49], None).unwrap_err();
    assert!(matches!(error, ConvError::KernelTooLarge { .. }), "{error}");
}

#[test]
fn max_pool_gives_burns_bits() {
    let device = Device::flex();
    for dims in [[1, 3, 8, 8], [4, 2, 7, 5], [1, 1, 1, 4], [2, 5, 2, 1]] {
        let x = random(dims, &device);
        let expected = max_pool2d(
            x.clone(),
            MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        );
        let got = max_pool(x);
        assert_eq!(got.dims(), expected.dims(), "{dims:?}");
        assert_eq!(values(got), values(expected), "{dims:?}");
    }
}

#[test]
fn bilinear_resizes_match_burns_interpolate() {
    let device = Device::flex();
    let burn_resize = |x: Tensor<4>, size: [usize; 2], align_corners: bool| {
        interpolate(
            x,
            InterpolateOptions::new(InterpolateMode::Bilinear)
                .with_align_corners(align_corners)
                .with_output_size(size),
        )
    };
    for dims in [[1, 3, 8, 6], [4, 2, 5, 7], [1, 1, 1, 3], [2, 2, 3, 1]] {
        let [_, _, h, w] = dims;
        let x = random(dims, &device);
        for align_corners in [false, true] {
            let expected = burn_resize(x.clone(), [2 * h, 2 * w], align_corners);
            let got = upsample2(x.clone(), align_corners);
            let error = relative_error(&values(got), &values(expected));
            assert!(error <= 1e-6, "up {dims:?} align {align_corners}: {error}");
            let size = [h / 2 + 1, 3 * w / 2 + 1];
            let expected = burn_resize(x.clone(), size, align_corners);
            let got = resize_bilinear(x.clone(), size, align_corners);
            let error = relative_error(&values(got), &values(expected));
            assert!(
                error <= 1e-6,
                "{dims:?} → {size:?} align {align_corners}: {error}"
            );
        }
        if h >= 2 && w >= 2 {
            let expected = burn_resize(x.clone(), [h / 2, w / 2], false);
            let error = relative_error(&values(downsample2(x)), &values(expected));
            assert!(error <= 1e-6, "down {dims:?}: {error}");
        }
    }
}
