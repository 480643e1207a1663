//! A small synthetic scene (known truth) shared by the dataset-reader tests, and comparisons of
//! what a reader gives back with the truth.
#![allow(dead_code)]

use tcod_data::datasets::DatasetSequence;
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// One frame of the truth.
pub struct TruthFrame {
    pub pose: Pose,
    pub rgb: Image<u8>,
    pub depth: DepthMap,
    /// Forward flow (all frames but the last), unknown vectors as non-finite.
    pub flow: Option<Image<f32>>,
}

pub struct Truth {
    pub width: usize,
    pub height: usize,
    pub intrinsics: Intrinsics,
    pub frames: Vec<TruthFrame>,
}

/// `frames` frames of a ray-cast room at `width × height`.
pub fn scene(frames: usize, width: usize, height: usize) -> Truth {
    let options = SynthOptions {
        sequences: 1,
        frames,
        width,
        height,
        seed: 7,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let plan = plan_sequences(&options).remove(0);
    let frames = (0..frames)
        .map(|i| {
            let frame = synthesize_frame(&plan, &options, i);
            TruthFrame {
                pose: frame.render.pose,
                rgb: frame.render.rgb,
                depth: frame.render.depth,
                flow: frame.render.flow.map(|f| f.vectors),
            }
        })
        .collect();
    Truth {
        width,
        height,
        intrinsics: plan.camera.intrinsics,
        frames,
    }
}

/// The largest entry of `|a − b|` over the 4×4 matrices of the relative poses `T_i·T_0⁻¹`
/// (poses compared up to the global frame), translation entries relative to the largest
/// camera displacement.
pub fn relative_pose_error(reader: &dyn DatasetSequence, truth: &Truth) -> f64 {
    assert_eq!(reader.frame_count(), truth.frames.len());
    let reference_read = reader.pose(0);
    let reference_truth = truth.frames[0].pose;
    let mut worst: f64 = 0.0;
    for (i, frame) in truth.frames.iter().enumerate() {
        let read = reader.pose(i).world_to_camera() * reference_read.camera_to_world();
        let expected = frame.pose.world_to_camera() * reference_truth.camera_to_world();
        worst = worst.max((read - expected).abs().max());
    }
    worst
}

/// The largest relative depth error `|a − b| / b` over pixels valid in `b`.
pub fn max_relative_depth_error(a: &DepthMap, b: &DepthMap) -> f64 {
    assert_eq!(a.size(), b.size());
    a.data()
        .iter()
        .zip(b.data())
        .filter(|(_, &t)| t > 0.0 && t.is_finite())
        .map(|(&r, &t)| ((r - t).abs() / t) as f64)
        .fold(0.0, f64::max)
}

/// The largest difference of two flows over vectors finite in `b`.
pub fn max_flow_error(a: &Image<f32>, b: &Image<f32>) -> f64 {
    a.data()
        .iter()
        .zip(b.data())
        .filter(|(_, &t)| t.is_finite() && t.abs() < 1e9)
        .map(|(&r, &t)| (r - t).abs() as f64)
        .fold(0.0, f64::max)
}

/// Mean absolute difference of two 8-bit images, in units of 1/255.
pub fn mean_rgb_error(a: &Image<u8>, b: &Image<u8>) -> f64 {
    assert_eq!(a.size(), b.size());
    let total: f64 = a
        .data()
        .iter()
        .zip(b.data())
        .map(|(&x, &y)| (x as f64 - y as f64).abs())
        .sum();
    total / a.data().len() as f64
}

pub fn intrinsics_error(a: &Intrinsics, b: &Intrinsics) -> f64 {
    [(a.fx, b.fx), (a.fy, b.fy), (a.cx, b.cx), (a.cy, b.cy)]
        .iter()
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Colour as 3 channels in [0, 1].
pub fn to_float(rgb: &Image<u8>) -> Image<f32> {
    rgb.map(|&v| v as f32 / 255.0)
}
