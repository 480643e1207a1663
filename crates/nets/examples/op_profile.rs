//! Times the operators the networks are made of, at one U-Net level's size, on flex.
//! `cargo run --release -p tcod-nets --example op_profile`

use std::time::Instant;

use burn::tensor::activation::relu;
use burn::tensor::ops::PadMode;
use burn::tensor::{Device, Tensor};
use tcod_nets::input::tensor_to_vec;
use tcod_nets::layers::{
    max_pool, norm, rconv, reflect_conv, reflect_pad1, resize_bilinear, upsample2, NormKind,
};

fn time(name: &str, macs: f64, mut f: impl FnMut() -> Tensor<4>) {
    tensor_to_vec(f().slice([0..1, 0..1, 0..1, 0..1])).unwrap();
    let mut best = f64::MAX;
    for _ in 0..3 {
        let start = Instant::now();
        let y = f();
        tensor_to_vec(y.slice([0..1, 0..1, 0..1, 0..1])).unwrap();
        best = best.min(start.elapsed().as_secs_f64());
    }
    if macs > 0.0 {
        println!(
            "{name:32} {:8.2} ms  {:6.1} GMAC/s",
            best * 1e3,
            macs / best / 1e9
        );
    } else {
        println!("{name:32} {:8.2} ms", best * 1e3);
    }
}

/// Θ's stages at 512×512, to see where the time goes besides the convolutions.
fn temporal_stages(device: &Device) {
    use tcod_nets::layers::{downsample2, max_pool as pool};
    let net = tcod_nets::TemporalFusionNet::new(NormKind::Layer, device);
    let (h, w) = (512, 512);
    let input = |c| Tensor::<4>::random([1, c, h, w], burn::tensor::Distribution::Default, device);
    let (d, c) = (input(2), input(6));
    let tower = |blocks: &[tcod_nets::layers::ResBlock], x: Tensor<4>| {
        upsample2(
            blocks.iter().fold(downsample2(x), |x, b| b.forward(x)),
            true,
        )
    };
    time("Θ depth tower", 0.0, || tower(&net.dfeats, d.clone()));
    time("Θ colour tower", 0.0, || tower(&net.cfeats, c.clone()));
    let x = input(52);
    time(
        "Θ pre (52→24→24 @512)",
        (52 * 24 * 9 + 24 * 24 * 9) as f64 * (h * w) as f64,
        || net.pre.forward(x.clone()),
    );
    let f = input(24);
    let unet_macs = tcod_nets::complexity::layers(tcod_nets::NetKind::Temporal)
        .convs
        .iter()
        .filter(|c| c.name.starts_with("unet"))
        .map(|c| c.macs(h, w))
        .sum::<u64>() as f64;
    time("Θ U-Net (@256 and below)", unet_macs, || {
        net.unet.forward(pool(f.clone()))
    });
    let y = input(72);
    time(
        "Θ post (72→24→1 @512)",
        (72 * 24 * 9 + 24 * 9) as f64 * (h * w) as f64,
        || {
            let y = relu(
                net.post_norm
                    .forward(reflect_conv(&net.post_conv1, y.clone())),
            );
            reflect_conv(&net.post_conv2, y)
        },
    );
}

fn main() {
    let device = Device::flex();
    temporal_stages(&device);
    let (c, h, w) = (48usize, 256usize, 256usize);
    let x = Tensor::<4>::random([1, c, h, w], burn::tensor::Distribution::Default, &device);
    let conv = rconv(c, c, &device);
    let macs = (c * c * 9 * h * w) as f64;
    let padded = x.clone().pad((1, 1, 1, 1), PadMode::Reflect);
    time("conv3x3 valid (pre-padded)", macs, || {
        conv.forward(padded.clone())
    });
    time("reflect pad (burn pad)", 0.0, || {
        x.clone().pad((1, 1, 1, 1), PadMode::Reflect)
    });
    time("reflect pad (two cats)", 0.0, || reflect_pad1(x.clone()));
    time("rconv (pad + conv)", macs, || {
        reflect_conv(&conv, x.clone())
    });
    let layer = norm(NormKind::Layer, c, &device);
    let instance = norm(NormKind::Instance, c, &device);
    time("layer norm", 0.0, || layer.forward(x.clone()));
    time("instance norm", 0.0, || instance.forward(x.clone()));
    time("relu", 0.0, || relu(x.clone()));
    time("cat (2 tensors)", 0.0, || {
        Tensor::cat(vec![x.clone(), x.clone()], 1)
    });
    time("max pool (burn max_pool2d)", 0.0, || {
        burn::tensor::module::max_pool2d(
            x.clone(),
            burn::tensor::ops::MaxPoolOptions::new([3, 3])
                .with_stride([2, 2])
                .with_padding([1, 1]),
        )
    });
    let half = max_pool(x.clone());
    time("bilinear x2 (interpolate)", 0.0, || {
        resize_bilinear(half.clone(), [h, w], false)
    });
    time("bilinear x2 (separable)", 0.0, || {
        upsample2(half.clone(), false)
    });
    time("bilinear x2 align_corners", 0.0, || {
        upsample2(half.clone(), true)
    });
}
