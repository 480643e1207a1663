//! Estimated-depth sources (a folder of depth, inverse-depth or disparity maps; the simulator),
//! native folders without `depth/`, and conversion to a native sequence that passes the
//! reprojection check.

mod datasets_fixture;

use datasets_fixture::*;
use indicatif::ProgressBar;
use std::path::Path;
use tcod_data::datasets::estimated::{DepthEncoding, EstimatedDepth, EstimatedFolder};
use tcod_data::datasets::native::NativeFolder;
use tcod_data::datasets::sintel::{Camera, Pass, Sintel};
use tcod_data::datasets::write::write_native;
use tcod_data::datasets::DatasetSequence;
use tcod_data::formats::npy::write_npy;
use tcod_data::formats::pfm::write_pfm;
use tcod_data::formats::Endian;
use tcod_data::{check_sequence, CheckOptions, DepthFormat, FrameData, Sequence, SequenceWriter};
use tcod_geometry::DepthMap;

/// A native sequence with gt/ but no depth/.
fn write_without_depth(dir: &Path, truth: &Truth) {
    let mut writer = SequenceWriter::create(
        dir,
        truth.width,
        truth.height,
        truth.intrinsics,
        DepthFormat::Npy,
    )
    .unwrap();
    for (i, frame) in truth.frames.iter().enumerate() {
        writer
            .write_frame(FrameData {
                name: &format!("{i:06}"),
                pose: frame.pose,
                rgb: &to_float(&frame.rgb),
                depth: &frame.depth,
                gt: Some(&frame.depth),
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    std::fs::remove_dir_all(dir.join("depth")).unwrap();
}

#[test]
fn a_native_folder_without_depth_gets_its_estimate_from_the_simulator_or_fails_saying_so() {
    let truth = scene(3, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq");
    write_without_depth(&seq, &truth);
    let folder = NativeFolder::open(&seq).unwrap();
    assert!(
        folder.has_gt() && !folder.summary().has_depth,
        "{}",
        folder.summary()
    );
    let frame = folder.read_frame(1).unwrap();
    assert_eq!(frame.gt.as_ref(), Some(&truth.frames[1].depth));
    let simulated = EstimatedDepth::simulator("stereo", 5).unwrap();
    let a = simulated
        .depth_for(&seq, "000001", 1, &frame, (64, 48))
        .unwrap();
    let b = simulated
        .depth_for(&seq, "000001", 1, &frame, (64, 48))
        .unwrap();
    assert_eq!(a, b, "the same frame gets the same estimate");
    assert_ne!(
        &a,
        frame.gt.as_ref().unwrap(),
        "the simulator adds the estimator's errors"
    );
    let gt = frame.gt.as_ref().unwrap();
    let mut relative: Vec<f32> = a
        .data()
        .iter()
        .zip(gt.data())
        .filter(|(&e, &g)| e > 0.0 && g > 0.0)
        .map(|(&e, &g)| (e - g).abs() / g)
        .collect();
    relative.sort_by(f32::total_cmp);
    let median = relative[relative.len() / 2];
    assert!(
        median > 1e-4 && median < 0.1,
        "a stereo-like error: {median}"
    );
    let err = EstimatedDepth::Own
        .depth_for(&seq, "000001", 1, &frame, (64, 48))
        .unwrap_err();
    assert!(err.to_string().contains("--estimator"), "{err}");
    assert!(EstimatedDepth::simulator("lidar", 0)
        .unwrap_err()
        .contains("stereo or mono"));
}

#[test]
fn estimated_folders_of_depth_inverse_depth_and_disparity_give_the_same_metres() {
    let truth = scene(1, 64, 48);
    let depth = &truth.frames[0].depth;
    let dir = tempfile::tempdir().unwrap();
    let make = |name: &str| {
        let d = dir.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        d
    };
    let (baseline, focal) = (0.12, truth.intrinsics.fx);
    write_npy(make("depth").join("000000.npy"), depth).unwrap();
    write_pfm(
        make("inverse").join("000000.pfm"),
        &depth.map(|&z| if z > 0.0 { 1.0 / z } else { 0.0 }),
        Endian::Big,
    )
    .unwrap();
    let disparity: DepthMap = depth.map(|&z| {
        if z > 0.0 {
            (focal * baseline / z as f64) as f32
        } else {
            0.0
        }
    });
    write_pfm(
        make("disparity").join("000000.pfm"),
        &disparity,
        Endian::Little,
    )
    .unwrap();
    for (name, encoding) in [
        ("depth", DepthEncoding::Depth),
        ("inverse", DepthEncoding::Inverse),
        ("disparity", DepthEncoding::Disparity { baseline, focal }),
    ] {
        let folder = EstimatedFolder::new(dir.path().join(name), encoding).unwrap();
        let read = folder.read("000000", (64, 48)).unwrap();
        let error = max_relative_depth_error(&read, depth);
        println!("estimated {name}: max relative error {error:.2e}");
        assert!(error < 1e-6, "{name}: {error}");
    }
    let folder = EstimatedFolder::new(dir.path().join("depth"), DepthEncoding::Depth).unwrap();
    let err = folder.read("000001", (64, 48)).unwrap_err();
    assert!(err.to_string().contains("000001"), "{err}");
    let err = folder.read("000000", (32, 48)).unwrap_err();
    assert!(err.to_string().contains("000000.npy"), "{err}");
    let err = EstimatedFolder::new(dir.path().join("absent"), DepthEncoding::Depth).unwrap_err();
    assert!(err.to_string().contains("absent"), "{err}");
    let err = EstimatedFolder::new(
        dir.path().join("depth"),
        DepthEncoding::Disparity {
            baseline: 0.0,
            focal,
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("baseline"), "{err}");
}

#[test]
fn a_converted_sintel_scene_passes_the_reprojection_check() {
    let truth = scene(6, 96, 64);
    let dir = tempfile::tempdir().unwrap();
    let training = dir.path().join("training");
    for (i, frame) in truth.frames.iter().enumerate() {
        let name = format!("frame_{:04}", i + 1);
        for d in ["final", "depth", "camdata_left", "flow"] {
            std::fs::create_dir_all(training.join(d).join("s")).unwrap();
        }
        tcod_data::formats::rgb::write_rgb8(
            training.join(format!("final/s/{name}.png")),
            &frame.rgb,
        )
        .unwrap();
        tcod_data::formats::sintel::write_dpt(
            training.join(format!("depth/s/{name}.dpt")),
            &frame.depth,
        )
        .unwrap();
        tcod_data::formats::sintel::write_cam(
            training.join(format!("camdata_left/s/{name}.cam")),
            &truth.intrinsics,
            &frame.pose,
        )
        .unwrap();
        if let Some(flow) = &frame.flow {
            tcod_data::formats::flo::write_flo(training.join(format!("flow/s/{name}.flo")), flow)
                .unwrap();
        }
    }
    let reader = Sintel::open(dir.path(), "s", Pass::Final, Camera::Left).unwrap();
    let out = dir.path().join("native");
    let written = write_native(
        &reader,
        &EstimatedDepth::simulator("stereo", 1).unwrap(),
        &out,
        DepthFormat::Npy,
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!(written.frame_count(), 6);
    assert!(written.has_gt() && written.has_flow());
    let seq = Sequence::open(&out).unwrap();
    assert_eq!(
        seq.read_gt(2).unwrap().as_ref(),
        Some(&truth.frames[2].depth)
    );
    let report = check_sequence(&seq, &CheckOptions::default()).unwrap();
    let error = report.median_reprojection_error.unwrap();
    println!(
        "converted Sintel fixture: check median error {:.4}%, warnings {:?}",
        error * 100.0,
        report.warnings
    );
    assert!(error < 0.01, "{error}");
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
}
