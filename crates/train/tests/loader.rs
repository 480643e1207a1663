//! The burn loader: batches as the networks see them, the same samples whatever the number of
//! workers, native sequences from disk, and errors that come out naming the file.

mod support;

use std::sync::Arc;

use support::{AnalyticScene, Motion};
use tcod_data::{DepthFormat, FrameData, SequenceWriter};
use tcod_nets::input::inverse_depth;
use tcod_train::augment::Augmentation;
use tcod_train::loader::{theta_loader, LoaderOptions};
use tcod_train::samples::{SampleGenerator, SampleSettings};
use tcod_train::sources::sequence::{FrameCache, NativeSource, SequenceSource};

const MOTION: Motion = Motion {
    camera_step: 0.04,
    yaw_step: 0.01,
    object_step: 0.12,
};

fn settings() -> SampleSettings {
    SampleSettings {
        crop: Some([32, 48]),
        frame_offset: [1, 7],
        augment: true,
        augmentation: Augmentation::default(),
        seed: 5,
        fusion: Default::default(),
    }
}

fn options(batch_size: usize, workers: usize) -> LoaderOptions {
    LoaderOptions {
        batch_size,
        workers,
        shuffle: Some(3),
        inverse_depth: true,
        device: tcod_nets::default_device(),
    }
}

fn values(t: burn::tensor::Tensor<4>) -> Vec<f32> {
    tcod_nets::input::tensor_to_vec(t).unwrap()
}

#[test]
fn batches_hold_inverse_depths_colours_and_the_mask() {
    let generator = Arc::new(
        SampleGenerator::new(
            vec![Arc::new(AnalyticScene::new(96, 64, 8, MOTION)) as Arc<dyn SequenceSource>],
            settings(),
        )
        .unwrap(),
    );
    let in_order = LoaderOptions {
        shuffle: None,
        ..options(3, 0)
    };
    let loader = theta_loader(generator.clone(), 0, &in_order);
    let batch = loader.iter().next().unwrap().unwrap();
    assert_eq!(batch.depth.dims(), [3, 1, 32, 48]);
    assert_eq!(batch.rgb.dims(), [3, 3, 32, 48]);
    assert_eq!(batch.prior_rgb.dims(), [3, 3, 32, 48]);
    let (gt, depth, mask, rgb) = (
        values(batch.gt),
        values(batch.depth),
        values(batch.mask),
        values(batch.rgb),
    );
    let plane = 32 * 48;
    for item in 0..3 {
        let sample = generator.theta_sample(0, item).unwrap();
        for i in (0..plane).step_by(7) {
            let at = item * plane + i;
            // The batcher's inverse depth is the networks' (docs/method.md §1: 1/max(d, 1e-4), 0 if invalid).
            assert_eq!(gt[at], inverse_depth(sample.gt.data()[i]));
            assert_eq!(depth[at], inverse_depth(sample.depth.data()[i]));
            assert_eq!(mask[at], f32::from(sample.valid.data()[i]));
            // Colours planar: channel c of pixel i at c·H·W + i.
            for c in 0..3 {
                assert_eq!(
                    rgb[item * 3 * plane + c * plane + i],
                    sample.rgb.data()[i * 3 + c]
                );
            }
        }
    }
    assert!(
        mask.iter().all(|&m| m == 1.0),
        "the analytic scene is valid everywhere"
    );
    assert_eq!(inverse_depth(0.0), 0.0);
}

#[test]
fn two_workers_make_the_same_samples_as_one_thread() {
    let generator = Arc::new(
        SampleGenerator::new(
            vec![Arc::new(AnalyticScene::new(96, 64, 8, MOTION)) as Arc<dyn SequenceSource>],
            settings(),
        )
        .unwrap(),
    );
    let fingerprints = |workers| {
        let loader = theta_loader(generator.clone(), 1, &options(1, workers));
        let mut all: Vec<u64> = loader
            .iter()
            .map(|b| {
                let b = b.unwrap();
                let sum: f64 = values(b.prior_depth).iter().map(|&v| v as f64).sum::<f64>()
                    + values(b.rgb).iter().map(|&v| v as f64).sum::<f64>();
                sum.to_bits()
            })
            .collect();
        all.sort_unstable();
        all
    };
    let direct: Vec<u64> = {
        let mut all: Vec<u64> = (0..generator.len())
            .map(|i| {
                let s = generator.theta_sample(1, i).unwrap();
                let inv: Vec<f32> = s
                    .prior_depth
                    .data()
                    .iter()
                    .map(|&d| inverse_depth(d))
                    .collect();
                let rgb = tcod_nets::input::hwc_to_chw(s.rgb.data(), 48, 32, 3);
                let sum: f64 = inv.iter().map(|&v| v as f64).sum::<f64>()
                    + rgb.iter().map(|&v| v as f64).sum::<f64>();
                sum.to_bits()
            })
            .collect();
        all.sort_unstable();
        all
    };
    assert_eq!(direct.len(), 8);
    assert_eq!(fingerprints(0), direct);
    assert_eq!(fingerprints(2), direct);
}

fn write_native(dir: &std::path::Path, scene: &AnalyticScene) {
    let mut writer = SequenceWriter::create(
        dir,
        scene.width,
        scene.height,
        scene.intrinsics(),
        DepthFormat::Npy,
    )
    .unwrap();
    for i in 0..scene.frames {
        let frame = scene.frame(i).unwrap();
        let name = format!("{i:06}");
        writer
            .write_frame(FrameData {
                name: &name,
                pose: frame.pose,
                rgb: &frame.rgb.map(|&v| f32::from(v) / 255.0),
                depth: &frame.depth,
                gt: Some(&frame.gt),
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
}

#[test]
fn native_sequences_give_the_samples_of_their_frames_and_name_a_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = AnalyticScene::new(96, 64, 6, MOTION);
    write_native(dir.path(), &scene);
    let native = NativeSource::open(dir.path(), FrameCache::new(4)).unwrap();
    // The frames read back as written.
    let (from_disk, in_memory) = (native.frame(2).unwrap(), scene.frame(2).unwrap());
    assert_eq!(from_disk.gt, in_memory.gt);
    assert_eq!(from_disk.pose, in_memory.pose);
    assert_eq!(from_disk.rgb, in_memory.rgb);

    // A file that disappears after the check comes out of the loader as an error naming it.
    let generator = Arc::new(
        SampleGenerator::new(
            vec![
                Arc::new(NativeSource::open(dir.path(), FrameCache::new(0)).unwrap())
                    as Arc<dyn SequenceSource>,
            ],
            settings(),
        )
        .unwrap(),
    );
    std::fs::remove_file(dir.path().join("gt/000003.npy")).unwrap();
    let loader = theta_loader(generator, 0, &options(1, 2));
    let errors: Vec<String> = loader
        .iter()
        .filter_map(|b| b.err().map(|e| e.to_string()))
        .collect();
    assert!(!errors.is_empty(), "no sample failed");
    assert!(
        errors.iter().all(|e| e.contains("000003.npy")),
        "{errors:?}"
    );
}

#[test]
fn a_sequence_without_ground_truth_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let scene = AnalyticScene::new(32, 32, 3, MOTION);
    let mut writer =
        SequenceWriter::create(dir.path(), 32, 32, scene.intrinsics(), DepthFormat::Npy).unwrap();
    for i in 0..3 {
        let frame = scene.frame(i).unwrap();
        let name = format!("{i:06}");
        writer
            .write_frame(FrameData {
                name: &name,
                pose: frame.pose,
                rgb: &frame.rgb.map(|&v| f32::from(v) / 255.0),
                depth: &frame.depth,
                gt: None,
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    let err = NativeSource::open(dir.path(), FrameCache::new(0))
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("gt/") && err.contains(&dir.path().display().to_string()),
        "{err}"
    );
}
