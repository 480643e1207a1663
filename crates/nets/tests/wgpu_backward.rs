//! Each layer form the networks train with, forward and backward on wgpu against burn-flex from
//! the same inputs, parameters and output gradient: the output, the input gradient and every
//! parameter gradient agree within 1e-4 of their largest value (issue 17; measured: ≤ 8e-6).
//! Shapes are those of Θ and Φ on 2 × 112×144 crops, as in `tests/wgpu_step.rs`, which checks
//! whole steps (where f32 rounding alone makes two CPU backends disagree by up to ~1e-2).
//!
//! In CI wgpu runs on Mesa's software Vulkan (lavapipe); without an adapter the tests skip.
#![cfg(feature = "wgpu")]

mod common;

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::PaddingConfig2d;
use burn::tensor::{Gradients, Tensor, TensorData};
use common::wgpu_device;
use tcod_nets::layers::{
    concat_channels, downsample2, leaky_relu_layer, max_pool, norm, reflect_conv, reflect_pad1,
    upsample2, zero_pad_conv, BatchNorm, NormKind,
};
use tcod_nets::Device;

const TOLERANCE: f64 = 1e-4;

/// Deterministic values in [−1.5, 1.5) (an LCG).
fn values(count: usize, seed: u64) -> Vec<f32> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..count)
        .map(|_| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 3.0
        })
        .collect()
}

fn host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

/// max |a − b| / max |b|.
fn relative(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-20) as f64;
    a.iter().zip(b).fold(0f32, |m, (p, q)| m.max((p - q).abs())) as f64 / scale
}

/// A layer under test on one device: its output for the inputs, and a reader of its parameter
/// gradients by name.
struct Run {
    output: Vec<f32>,
    input_grads: Vec<Vec<f32>>,
    param_grads: Vec<(String, Vec<f32>)>,
}

/// Runs `layer` on `device`'s autodiff version: inputs from `dims` (seeded), the output's
/// gradient seeded too, then every gradient read back.
fn run<M: Module + Clone>(
    device: &Device,
    module: &M,
    dims: &[[usize; 4]],
    layer: impl Fn(&M, Vec<Tensor<4>>) -> Tensor<4>,
    params: impl Fn(&M) -> Vec<(String, Param<Tensor<1>>, Option<Param<Tensor<4>>>)>,
) -> Run {
    let device = device.clone().autodiff();
    let module = module.clone().to_device(&device).train();
    let inputs: Vec<Tensor<4>> = dims
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let count = d.iter().product();
            Tensor::<4>::from_data(TensorData::new(values(count, 10 + i as u64), d), &device)
                .require_grad()
        })
        .collect();
    let output = layer(&module, inputs.clone());
    let seed_values = values(output.dims().iter().product(), 99);
    let seed = Tensor::<4>::from_data(TensorData::new(seed_values, output.dims()), &device);
    let grads: Gradients = (output.clone() * seed).sum().backward();
    let input_grads = inputs
        .iter()
        .map(|x| host(x.grad(&grads).expect("input gradient")))
        .collect();
    let param_grads = params(&module)
        .into_iter()
        .flat_map(|(name, vector, matrix)| {
            let mut found = Vec::new();
            if let Some(g) = vector.val().grad(&grads) {
                found.push((format!("{name} (1-d)"), host(g)));
            }
            if let Some(m) = matrix {
                if let Some(g) = m.val().grad(&grads) {
                    found.push((format!("{name} (4-d)"), host(g)));
                }
            }
            found
        })
        .collect();
    Run {
        output: host(output),
        input_grads,
        param_grads,
    }
}

/// Runs on both devices and returns the worst relative difference with its name.
fn compare<M: Module + Clone>(
    wgpu: &Device,
    module: &M,
    dims: &[[usize; 4]],
    layer: impl Fn(&M, Vec<Tensor<4>>) -> Tensor<4> + Copy,
    params: impl Fn(&M) -> Vec<(String, Param<Tensor<1>>, Option<Param<Tensor<4>>>)> + Copy,
) -> Vec<(String, f64)> {
    let flex = run(&Device::flex(), module, dims, layer, params);
    let gpu = run(wgpu, module, dims, layer, params);
    let mut differences = vec![("output".to_string(), relative(&gpu.output, &flex.output))];
    for (i, (a, b)) in gpu.input_grads.iter().zip(&flex.input_grads).enumerate() {
        differences.push((format!("input {i} gradient"), relative(a, b)));
    }
    assert_eq!(gpu.param_grads.len(), flex.param_grads.len());
    for ((name, a), (_, b)) in gpu.param_grads.iter().zip(&flex.param_grads) {
        differences.push((format!("{name} gradient"), relative(a, b)));
    }
    differences
}

fn no_params<M>(_: &M) -> Vec<(String, Param<Tensor<1>>, Option<Param<Tensor<4>>>)> {
    Vec::new()
}

fn conv_params(conv: &Conv2d) -> Vec<(String, Param<Tensor<1>>, Option<Param<Tensor<4>>>)> {
    vec![(
        "bias/weight".into(),
        conv.bias.clone().expect("bias"),
        Some(conv.weight.clone()),
    )]
}

fn check(name: &str, differences: Vec<(String, f64)>, failures: &mut Vec<String>) {
    for (what, difference) in differences {
        eprintln!("{name:44} {what:28} {difference:.2e}");
        if difference > TOLERANCE {
            failures.push(format!("{name}: {what} {difference:.2e}"));
        }
    }
}

#[test]
fn every_layer_form_trains_the_same_on_wgpu_and_flex() {
    let Some(wgpu) = wgpu_device() else { return };
    let device = Device::flex();
    let mut failures = Vec::new();
    let (n, h, w) = (2, 56, 72);

    // Θ's tower convolutions (zero padding, at half resolution), its rconvs, a 1×1 skip.
    for (cin, cout, kernel) in [(6, 8, 3), (8, 8, 5), (16, 16, 3), (8, 16, 1)] {
        let conv = Conv2dConfig::new([cin, cout], [kernel, kernel])
            .with_padding(PaddingConfig2d::Explicit(
                kernel / 2,
                kernel / 2,
                kernel / 2,
                kernel / 2,
            ))
            .init(&device);
        let differences = compare(
            &wgpu,
            &conv,
            &[[n, cin, h, w]],
            |c, mut x| zero_pad_conv(c, x.remove(0)),
            conv_params,
        );
        check(
            &format!("conv {kernel}x{kernel} {cin}→{cout} (zero pad)"),
            differences,
            &mut failures,
        );
    }
    for (cin, cout, size) in [
        (52, 24, [112, 144]),
        (24, 1, [112, 144]),
        (96, 96, [28, 36]),
        (192, 384, [7, 9]),
        (384, 384, [7, 9]),
    ] {
        let conv = Conv2dConfig::new([cin, cout], [3, 3])
            .with_padding(PaddingConfig2d::Valid)
            .init(&device);
        let differences = compare(
            &wgpu,
            &conv,
            &[[n, cin, size[0], size[1]]],
            |c, mut x| reflect_conv(c, x.remove(0)),
            conv_params,
        );
        check(
            &format!("rconv {cin}→{cout} @{size:?}"),
            differences,
            &mut failures,
        );
    }

    // Norms: layer (Θ, full resolution: 24·112·144 > 2¹⁸ per group), instance (Φ), batch.
    for (kind, channels, size) in [
        (NormKind::Layer, 24, [112, 144]),
        (NormKind::Instance, 48, [56, 72]),
        (NormKind::Instance, 384, [7, 9]),
        (NormKind::Layer, 96, [28, 36]),
        (NormKind::Layer, 192, [14, 18]),
        (NormKind::Layer, 384, [7, 9]),
    ] {
        let group_norm = norm(kind, channels, &device);
        let differences = compare(
            &wgpu,
            &group_norm,
            &[[n, channels, size[0], size[1]]],
            |m, mut x| m.forward(x.remove(0)),
            |m| {
                vec![
                    ("gamma".into(), m.gamma.clone(), None),
                    ("beta".into(), m.beta.clone(), None),
                ]
            },
        );
        check(
            &format!("{} norm {channels}ch @{size:?}", kind.name()),
            differences,
            &mut failures,
        );
    }
    let batch_norm = BatchNorm::new(8, &device);
    let differences = compare(
        &wgpu,
        &batch_norm,
        &[[n, 8, h, w]],
        |m, mut x| m.forward(x.remove(0)),
        |m| {
            vec![
                ("gamma".into(), m.gamma.clone(), None),
                ("beta".into(), m.beta.clone(), None),
            ]
        },
    );
    check("batch norm 8ch", differences, &mut failures);

    // Parameter-free forms.
    // A parameter-free "module" for the forms without parameters.
    let unit: Vec<Conv2d> = Vec::new();
    type Op = fn(&Vec<Conv2d>, Vec<Tensor<4>>) -> Tensor<4>;
    let forms: [(&str, [usize; 4], Op); 6] = [
        ("reflect pad", [n, 24, h, w], |_, mut x| {
            reflect_pad1(x.remove(0))
        }),
        ("up x2 aligned", [n, 24, h, w], |_, mut x| {
            upsample2(x.remove(0), true)
        }),
        ("up x2", [n, 48, 28, 36], |_, mut x| {
            upsample2(x.remove(0), false)
        }),
        ("down x1/2", [n, 6, 112, 144], |_, mut x| {
            downsample2(x.remove(0))
        }),
        ("max pool", [n, 24, 112, 144], |_, mut x| {
            max_pool(x.remove(0))
        }),
        ("leaky relu", [n, 16, h, w], |_, mut x| {
            leaky_relu_layer(x.remove(0))
        }),
    ];
    for (name, dims, op) in forms {
        check(
            name,
            compare(&wgpu, &unit, &[dims], op, no_params),
            &mut failures,
        );
    }
    let differences = compare(
        &wgpu,
        &unit,
        &[[n, 24, h, w], [n, 48, h, w]],
        |_, x| concat_channels(x),
        no_params,
    );
    check("cat 24+48", differences, &mut failures);

    assert!(
        failures.is_empty(),
        "differences above {TOLERANCE}: {failures:#?}"
    );
}
