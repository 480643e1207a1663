//! Times every convolution shape of Θ and Φ at the resolution it runs at for a 512×512 input,
//! burn's kernel (pad + im2col + gemm) beside `cpu_conv`'s, interleaved, plus the operators
//! around them, on flex.
//!
//! `RAYON_NUM_THREADS=2 cargo run --release -p tcod-nets --example op_profile [SIZE] [--isa NAME]
//! [--ours-only]`

use std::collections::BTreeSet;
use std::time::Instant;

use burn::tensor::{Device, Distribution, Tensor};
use tcod_nets::complexity::layers;
use tcod_nets::input::tensor_to_vec;
use tcod_nets::layers::{
    max_pool, norm, rconv, reflect_pad1, same_conv, upsample2, zero_pad_conv, NormKind,
};
use tcod_nets::ops::cpu_conv::{conv2d_with, ConvShape, Isa, Padding};
use tcod_nets::NetKind;

/// CPU time of every thread of this process so far (Linux `schedstat`), in ms; 0 elsewhere.
fn cpu_ms() -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    tasks
        .filter_map(|task| std::fs::read_to_string(task.ok()?.path().join("schedstat")).ok())
        .filter_map(|stat| stat.split_whitespace().next()?.parse::<f64>().ok())
        .sum::<f64>()
        / 1e6
}

/// Best of three runs of `f` (after one warm-up), in ms of wall time, or with
/// `TCOD_PROFILE_CPU_TIME=1` of CPU time summed over threads (steadier on a shared machine).
fn best_ms(mut f: impl FnMut()) -> f64 {
    let cpu_time = std::env::var("TCOD_PROFILE_CPU_TIME").is_ok_and(|v| v == "1");
    f();
    (0..3)
        .map(|_| {
            let (start, start_cpu) = (Instant::now(), cpu_ms());
            f();
            if cpu_time {
                cpu_ms() - start_cpu
            } else {
                start.elapsed().as_secs_f64() * 1e3
            }
        })
        .fold(f64::MAX, f64::min)
}

fn sync(y: Tensor<4>) {
    tensor_to_vec(y.slice([0..1, 0..1, 0..1, 0..1])).unwrap();
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size: usize = args.first().and_then(|a| a.parse().ok()).unwrap_or(512);
    let isa = match args.iter().position(|a| a == "--isa") {
        Some(i) => match args.get(i + 1).map(String::as_str) {
            Some("portable") => Isa::Portable,
            Some("avx2") => Isa::Avx2,
            Some("avx512") => Isa::Avx512,
            other => panic!("--isa portable|avx2|avx512, not {other:?}"),
        },
        None => Isa::detect(),
    };
    // `--ours-only`: skip burn's kernel (several times slower) when tuning this one.
    let ours_only = args.iter().any(|a| a == "--ours-only");
    let device = Device::flex();
    println!(
        "{:<34} {:>9} {:>8} {:>9} {:>8} {:>6}",
        "convolution",
        "burn ms",
        "GMAC/s",
        format!("{} ms", isa.name()),
        "GMAC/s",
        "ratio"
    );
    let mut seen = BTreeSet::new();
    let (mut burn_total, mut ours_total) = (0.0, 0.0);
    for net in [NetKind::Temporal, NetKind::Spatial] {
        for layer in layers(net).convs {
            let tower = layer.name.starts_with("dfeats") || layer.name.starts_with("cfeats");
            let side = size / layer.scale;
            let key = (
                layer.channels_in,
                layer.channels_out,
                layer.kernel,
                side,
                tower,
            );
            if !seen.insert(key) {
                continue;
            }
            let (ci, co, k) = (layer.channels_in, layer.channels_out, layer.kernel);
            let x = Tensor::<4>::random([1, ci, side, side], Distribution::Default, &device);
            let conv = if tower {
                same_conv(ci, co, k, &device)
            } else {
                rconv(ci, co, &device)
            };
            let burn_ms = if ours_only {
                f64::NAN
            } else {
                best_ms(|| {
                    let y = if tower {
                        conv.forward(x.clone())
                    } else {
                        conv.forward(reflect_pad1(x.clone()))
                    };
                    sync(y)
                })
            };
            let shape = ConvShape {
                batch: 1,
                channels_in: ci,
                height: side,
                width: side,
                channels_out: co,
                kernel: k,
                padding: if tower {
                    Padding::Zero((k - 1) / 2)
                } else {
                    Padding::Reflect1
                },
            };
            let input = tensor_to_vec(x.clone()).unwrap();
            let weight = tensor_to_vec(conv.weight.val()).unwrap();
            let bias = tensor_to_vec(conv.bias.as_ref().unwrap().val()).unwrap();
            let ours_ms = best_ms(|| {
                conv2d_with(isa, &shape, &input, &weight, Some(&bias)).unwrap();
            });
            let macs = (ci * co * k * k * side * side) as f64;
            burn_total += burn_ms;
            ours_total += ours_ms;
            println!(
                "{:<34} {:>9.2} {:>8.1} {:>9.2} {:>8.1} {:>6.2}",
                format!(
                    "{k}x{k} {ci}→{co} @{side}² {}",
                    if tower { "zero" } else { "reflect" }
                ),
                burn_ms,
                macs / burn_ms / 1e6,
                ours_ms,
                macs / ours_ms / 1e6,
                ours_ms / burn_ms
            );
        }
    }
    println!(
        "distinct shapes once each: burn {burn_total:.1} ms, {} {ours_total:.1} ms",
        isa.name()
    );

    let (c, side) = (48usize, size / 2);
    let x = Tensor::<4>::random([1, c, side, side], Distribution::Default, &device);
    let layer_norm = norm(NormKind::Layer, c, &device);
    let instance_norm = norm(NormKind::Instance, c, &device);
    let half = max_pool(x.clone());
    let conv = same_conv(c, c, 3, &device);
    type Op<'a> = Box<dyn Fn() -> Tensor<4> + 'a>;
    let ops: Vec<(&str, Op)> = vec![
        ("reflect pad", Box::new(|| reflect_pad1(x.clone()))),
        ("layer norm", Box::new(|| layer_norm.forward(x.clone()))),
        (
            "instance norm",
            Box::new(|| instance_norm.forward(x.clone())),
        ),
        (
            "relu",
            Box::new(|| burn::tensor::activation::relu(x.clone())),
        ),
        (
            "cat (2 tensors)",
            Box::new(|| Tensor::cat(vec![x.clone(), x.clone()], 1)),
        ),
        ("max pool", Box::new(|| max_pool(x.clone()))),
        ("bilinear x2", Box::new(|| upsample2(half.clone(), false))),
        (
            "bilinear x2 align_corners",
            Box::new(|| upsample2(half.clone(), true)),
        ),
        (
            "conv3x3 zero pad (seam)",
            Box::new(|| zero_pad_conv(&conv, x.clone())),
        ),
    ];
    println!("\n{c} channels at {side}²:");
    for (name, op) in ops {
        println!("{name:<32} {:8.2} ms", best_ms(|| sync(op())));
    }
}
