//! Times tcod's convolution kernels (forward, input gradient, weight gradient) on a few of Θ's
//! training shapes: `cargo run --release -p tcod-nets --example conv_grad_timing`.

use std::time::Instant;

use tcod_nets::ops::cpu_conv::{conv2d, input_gradient, parameter_gradients, ConvShape, Padding};

fn time(mut f: impl FnMut()) -> f64 {
    f();
    let mut best = f64::MAX;
    for _ in 0..5 {
        let start = Instant::now();
        f();
        best = best.min(start.elapsed().as_secs_f64() * 1e3);
    }
    best
}

fn main() {
    let shapes = [
        (4, 576, 192, 16, 16),
        (4, 72, 24, 128, 128),
        (4, 288, 96, 32, 32),
        (4, 384, 384, 8, 8),
        (4, 24, 24, 128, 128),
        (4, 96, 96, 32, 32),
    ];
    println!(
        "{:<26} {:>8} {:>8} {:>8}  GMAC/s fwd dx dW",
        "shape", "fwd", "dx", "dW"
    );
    for (batch, channels_in, channels_out, height, width) in shapes {
        let shape = ConvShape {
            batch,
            channels_in,
            height,
            width,
            channels_out,
            kernel: 3,
            padding: Padding::Reflect1,
        };
        let x = vec![0.5f32; batch * channels_in * height * width];
        let w = vec![0.01f32; channels_out * channels_in * 9];
        let g = vec![0.1f32; batch * channels_out * height * width];
        let b = vec![0.0f32; channels_out];
        let forward = time(|| drop(conv2d(&shape, &x, &w, Some(&b)).unwrap()));
        let dx = time(|| drop(input_gradient(&shape, &w, &g).unwrap()));
        let dw = time(|| drop(parameter_gradients(&shape, &x, &g).unwrap()));
        let gmac = (batch * channels_in * channels_out * 9 * height * width) as f64 / 1e9;
        println!(
            "{:<26} {forward:>8.2} {dx:>8.2} {dw:>8.2}  {:.1} {:.1} {:.1}",
            format!("{channels_in}→{channels_out} @{width}x{height} b{batch}"),
            gmac / forward * 1e3,
            gmac / dx * 1e3,
            gmac / dw * 1e3
        );
    }
}
