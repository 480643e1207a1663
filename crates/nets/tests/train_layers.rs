//! tcod's training operations for the layers between the convolutions, against burn's forms
//! under autodiff on flex: the group norm with or without its ReLU (`ops::train_norm`, through
//! `layers::norm_relu`: output and the gradients of the input, γ and β, layer and instance
//! norms), the max-pool (`ops::train_pool`, through `layers::max_pool`) and the (leaky) ReLU
//! (`ops::train_activation`, through `layers::relu_layer` and `leaky_relu_layer`); batch 1 and
//! 4, the networks' channel counts at odd sizes.

mod common;

use burn::module::Param;
use burn::tensor::activation::{leaky_relu, relu};
use burn::tensor::module::max_pool2d;
use burn::tensor::ops::MaxPoolOptions;
use burn::tensor::{Distribution, Tensor, TensorData};
use common::convs::{relative_error, values};
use tcod_nets::layers::{
    leaky_relu_layer, max_pool, norm_relu, relu_layer, GroupNorm, NormKind, LEAKY_SLOPE,
};
use tcod_nets::ops::{train_activation, train_norm, train_pool};
use tcod_nets::Device;

/// `y`, `dL/dx`, `dL/dγ`, `dL/dβ` for `L = Σ y·r`, `r` fixed values of `y`'s shape.
struct Results([Vec<f32>; 4]);

fn norm_on(kind: NormKind, channels: usize, device: &Device) -> GroupNorm {
    // γ and β away from 1 and 0, so a swapped or dropped parameter shows.
    let mut norm = GroupNorm::new(kind, channels, device);
    norm.gamma = Param::from_tensor(Tensor::random(
        [channels],
        Distribution::Uniform(0.5, 1.5),
        device,
    ));
    norm.beta = Param::from_tensor(Tensor::random(
        [channels],
        Distribution::Uniform(-0.5, 0.5),
        device,
    ));
    norm
}

fn run(
    norm: &GroupNorm,
    x: &Tensor<4>,
    op: impl Fn(&GroupNorm, Tensor<4>) -> Tensor<4>,
) -> Results {
    let x = x.clone().require_grad();
    let y = op(norm, x.clone());
    let dims = y.dims();
    let r: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|i| ((i * 7919 % 1000) as f32 / 1000.0) - 0.3)
        .collect();
    let r = Tensor::<4>::from_data(TensorData::new(r, dims), &x.device());
    let gradients = (y.clone() * r).sum().backward();
    Results([
        values(y),
        values(x.grad(&gradients).expect("dx")),
        values(norm.gamma.grad(&gradients).expect("dγ")),
        values(norm.beta.grad(&gradients).expect("dβ")),
    ])
}

#[test]
fn fused_norm_matches_the_composed_layers_in_value_and_gradient() {
    let device = Device::flex().autodiff();
    let mut worst = 0.0f32;
    for kind in [NormKind::Layer, NormKind::Instance] {
        for (batch, channels, height, width) in [
            (1, 24, 13, 17),
            (4, 48, 9, 7),
            (4, 384, 4, 5),
            (1, 1, 31, 3),
        ] {
            for relu_after in [false, true] {
                let norm = norm_on(kind, channels, &device);
                // A mean well away from 0, as a convolution's bias gives.
                let x = Tensor::<4>::random(
                    [batch, channels, height, width],
                    Distribution::Normal(2.0, 1.5),
                    &device,
                );
                assert!(
                    train_norm::applies(&norm, &x),
                    "the fused norm runs on Autodiff<Flex>"
                );
                let fused = run(&norm, &x, |norm, x| norm_relu(norm, x, relu_after));
                let composed = run(&norm, &x, |norm, x| {
                    let y = norm.forward(x);
                    if relu_after {
                        relu(y)
                    } else {
                        y
                    }
                });
                for (what, (got, expected)) in ["y", "dx", "dγ", "dβ"]
                    .iter()
                    .zip(fused.0.iter().zip(&composed.0))
                {
                    let error = relative_error(got, expected);
                    worst = worst.max(error);
                    assert!(
                        error <= 1e-5,
                        "{kind:?} {batch}x{channels}x{height}x{width} relu {relu_after}: {what} off by {error:e}"
                    );
                }
            }
        }
    }
    eprintln!("worst relative difference: {worst:e}");
}

#[test]
fn inference_and_other_backends_keep_the_composed_form() {
    let norm = GroupNorm::new(NormKind::Layer, 4, &Device::flex());
    let x = Tensor::<4>::zeros([1, 4, 3, 3], &Device::flex());
    assert!(
        !train_norm::applies(&norm, &x),
        "inference on flex keeps the composed form"
    );
    #[cfg(feature = "ndarray")]
    {
        let device = tcod_nets::device_by_name("ndarray").unwrap().autodiff();
        let norm = GroupNorm::new(NormKind::Layer, 4, &device);
        let x = Tensor::<4>::zeros([1, 4, 3, 3], &device);
        assert!(
            !train_norm::applies(&norm, &x),
            "ndarray keeps the composed form"
        );
    }
}

/// `y` and `dL/dx` of one layer.
type Pass = [Vec<f32>; 2];

/// `y` and `dL/dx` for `L = Σ y·r` of a parameter-free layer.
fn input_gradient(x: &Tensor<4>, op: impl Fn(Tensor<4>) -> Tensor<4>) -> Pass {
    let x = x.clone().require_grad();
    let y = op(x.clone());
    let dims = y.dims();
    let r: Vec<f32> = (0..dims.iter().product::<usize>())
        .map(|i| ((i * 7919 % 1000) as f32 / 1000.0) - 0.3)
        .collect();
    let r = Tensor::<4>::from_data(TensorData::new(r, dims), &x.device());
    let gradients = (y.clone() * r).sum().backward();
    [values(y), values(x.grad(&gradients).expect("dx"))]
}

#[test]
fn pool_and_activations_match_burns_in_value_and_gradient() {
    let device = Device::flex().autodiff();
    let burn_pool = |x| {
        max_pool2d(
            x,
            MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        )
    };
    for dims in [[1, 24, 13, 17], [4, 48, 8, 8], [4, 6, 1, 5], [2, 3, 2, 2]] {
        // Normal values: no two equal maxima in a window, so both pick the same winner.
        let x = Tensor::<4>::random(dims, Distribution::Normal(0.0, 1.0), &device);
        assert!(
            train_pool::try_max_pool3(x.clone()).is_ok(),
            "tcod's pool runs on Autodiff<Flex>"
        );
        assert!(train_activation::try_leaky_relu(x.clone(), 0.0).is_ok());
        let cases: [(&str, Pass, Pass); 3] = [
            (
                "max pool",
                input_gradient(&x, max_pool),
                input_gradient(&x, burn_pool),
            ),
            (
                "relu",
                input_gradient(&x, relu_layer),
                input_gradient(&x, relu),
            ),
            (
                "leaky relu",
                input_gradient(&x, leaky_relu_layer),
                input_gradient(&x, |x| leaky_relu(x, LEAKY_SLOPE)),
            ),
        ];
        for (what, tcod, burn) in cases {
            assert_eq!(tcod[0].len(), burn[0].len(), "{what} {dims:?}: output size");
            for (part, (got, expected)) in ["y", "dx"].iter().zip(tcod.iter().zip(&burn)) {
                let error = relative_error(got, expected);
                assert!(error <= 1e-6, "{what} {dims:?}: {part} off by {error:e}");
            }
        }
    }
}
