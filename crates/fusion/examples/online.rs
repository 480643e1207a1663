//! tcod as a library inside a camera loop: load a model bundle (or use untrained networks),
//! then hand the fuser one frame at a time — RGB, the estimator's depth, the pose and the
//! intrinsics, as an AR or robotics pipeline has them — and print each frame's latency.
//!
//! The frames here come from tcod's synthetic scenes, rendered one by one inside the loop as a
//! camera would deliver them (rendering is not counted in the latency).
//!
//!     cargo run --release -p tcod-fusion --example online -- [BUNDLE] [--frames N] [--size WxH]

use std::path::PathBuf;
use std::time::Instant;

use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_fusion::bundle::load_bundle;
use tcod_fusion::{FusionConfig, OnlineFuser};
use tcod_nets::{Device, NormKind, SpatialFusionNet, TemporalFusionNet};

struct Options {
    bundle: Option<PathBuf>,
    frames: usize,
    width: usize,
    height: usize,
}

fn parse_options() -> Result<Options, String> {
    let mut options = Options {
        bundle: None,
        frames: 8,
        width: 128,
        height: 96,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--frames" => {
                let value = args.next().ok_or("--frames needs a number")?;
                options.frames = value
                    .parse()
                    .ok()
                    .filter(|&n| (1..=10_000).contains(&n))
                    .ok_or(format!("--frames {value}: not a count from 1 to 10000"))?;
            }
            "--size" => {
                let value = args.next().ok_or("--size needs WIDTHxHEIGHT")?;
                let parsed = value
                    .split_once('x')
                    .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                    .filter(|&(w, h): &(usize, usize)| {
                        (16..=4096).contains(&w) && (16..=4096).contains(&h)
                    });
                (options.width, options.height) = parsed.ok_or(format!(
                    "--size {value}: not WIDTHxHEIGHT with sides 16–4096"
                ))?;
            }
            flag if flag.starts_with("--") => return Err(format!("unknown option {flag}")),
            path => options.bundle = Some(PathBuf::from(path)),
        }
    }
    Ok(options)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let options = parse_options().map_err(|message| {
        format!("{message}\nusage: online [BUNDLE] [--frames N] [--size WxH]")
    })?;
    let device = Device::flex();
    let (temporal, spatial, config) = match &options.bundle {
        Some(dir) => {
            let bundle = load_bundle(dir, &device)?;
            (bundle.temporal, bundle.spatial, bundle.config)
        }
        None => {
            eprintln!("no bundle given: untrained networks (same latency, meaningless depth)");
            (
                TemporalFusionNet::new(NormKind::Layer, &device),
                SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &device),
                FusionConfig::default(),
            )
        }
    };
    let mut fuser = OnlineFuser::new(temporal, spatial, config)?;

    // The "camera": one synthetic evaluation scene, delivered frame by frame.
    let camera = SynthOptions {
        frames: options.frames,
        width: options.width,
        height: options.height,
        sequences: 1,
        ..SynthOptions::from_preset(Preset::Eval)
    };
    let plan = plan_sequences(&camera).remove(0);
    let intrinsics = plan.camera.intrinsics;
    println!("frame  latency ms  points");
    for index in 0..options.frames {
        let frame = synthesize_frame(&plan, &camera, index);
        let rgb = frame.render.rgb.map(|&v| v as f32 / 255.0);

        let start = Instant::now();
        let out = fuser.step(&rgb, &frame.estimate, &frame.render.pose, &intrinsics)?;
        let latency = start.elapsed();

        println!(
            "{index:>5}  {:>10.1}  {}",
            latency.as_secs_f64() * 1e3,
            out.point_count
        );
    }
    Ok(())
}
