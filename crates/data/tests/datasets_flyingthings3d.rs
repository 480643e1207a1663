//! FlyingThings3D: a synthetic scene written in the data set's layout and byte formats (PNG,
//! little-endian PFM disparity and flow, camera_data.txt) reads back to the same depth, poses,
//! intrinsics and flow, with the pose convention found from the data for either direction.

mod datasets_fixture;

use datasets_fixture::*;
use nalgebra::Matrix4;
use std::fmt::Write as _;
use std::path::Path;
use tcod_data::datasets::flyingthings3d::{FlyingThings3D, FlyingThingsOptions, PoseConvention};
use tcod_data::datasets::DatasetSequence;
use tcod_data::formats::pfm::write_pfm;
use tcod_data::formats::rgb::write_rgb8;
use tcod_data::formats::Endian;
use tcod_data::DataError;
use tcod_geometry::camera::opengl_to_opencv_axes;
use tcod_geometry::{Image, Pose};

const FIRST_FRAME: usize = 6;

fn encode(pose: &Pose, convention: PoseConvention) -> Matrix4<f64> {
    let flip = opengl_to_opencv_axes();
    match convention {
        PoseConvention::CameraToWorldBlender => pose.camera_to_world() * flip,
        PoseConvention::WorldToCameraBlender => flip * pose.world_to_camera(),
        PoseConvention::CameraToWorldOpenCv => *pose.camera_to_world(),
        PoseConvention::WorldToCameraOpenCv => *pose.world_to_camera(),
    }
}

fn row(m: &Matrix4<f64>) -> String {
    let mut s = String::new();
    for r in 0..4 {
        for c in 0..4 {
            write!(s, " {:.17e}", m[(r, c)]).unwrap();
        }
    }
    s
}

/// Writes scene TRAIN/A/0000 (left camera; R holds the same matrices) under `root`.
fn write_scene(root: &Path, truth: &Truth, convention: PoseConvention, focal: f64) {
    let scene = "TRAIN/A/0000";
    let rgb_dir = root.join("frames_cleanpass").join(scene).join("left");
    let disparity_dir = root.join("disparity").join(scene).join("left");
    let flow_dir = root
        .join("optical_flow")
        .join(scene)
        .join("into_future/left");
    let camera_dir = root.join("camera_data").join(scene);
    for dir in [&rgb_dir, &disparity_dir, &flow_dir, &camera_dir] {
        std::fs::create_dir_all(dir).unwrap();
    }
    let mut camera_data = String::new();
    for (i, frame) in truth.frames.iter().enumerate() {
        let n = FIRST_FRAME + i;
        write_rgb8(rgb_dir.join(format!("{n:04}.png")), &frame.rgb).unwrap();
        let disparity = frame.depth.map(|&z| {
            if z > 0.0 {
                (focal / z as f64) as f32
            } else {
                0.0
            }
        });
        write_pfm(
            disparity_dir.join(format!("{n:04}.pfm")),
            &disparity,
            Endian::Little,
        )
        .unwrap();
        let flow = frame
            .flow
            .clone()
            .unwrap_or_else(|| Image::new(truth.width, truth.height, 2));
        let flow3 = Image::from_fn(truth.width, truth.height, 3, |x, y, c| {
            if c < 2 {
                flow.get(x, y, c)
            } else {
                0.0
            }
        });
        write_pfm(
            flow_dir.join(format!("OpticalFlowIntoFuture_{n:04}_L.pfm")),
            &flow3,
            Endian::Little,
        )
        .unwrap();
        let m = encode(&frame.pose, convention);
        writeln!(camera_data, "Frame {n}\nL{}\nR{}\n", row(&m), row(&m)).unwrap();
    }
    std::fs::write(camera_dir.join("camera_data.txt"), camera_data).unwrap();
}

fn options(focal: f64) -> FlyingThingsOptions {
    FlyingThingsOptions {
        focal,
        ..FlyingThingsOptions::default()
    }
}

fn round_trip(convention: PoseConvention) {
    let truth = scene(6, 96, 64);
    let focal = truth.intrinsics.fx;
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), &truth, convention, focal);
    let reader = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap();
    println!("{}", reader.summary());
    assert_eq!(reader.convention(), convention, "{}", reader.summary());
    assert!(reader.summary().warnings.is_empty(), "{}", reader.summary());
    assert_eq!(reader.frame_count(), 6);
    assert_eq!(reader.frame_name(0), "0006");
    let intrinsics_error = intrinsics_error(&reader.intrinsics(), &truth.intrinsics);
    let pose_error = relative_pose_error(&reader, &truth);
    let mut depth_error: f64 = 0.0;
    let mut flow_error: f64 = 0.0;
    for (i, frame) in truth.frames.iter().enumerate() {
        let read = reader.read_frame(i).unwrap();
        assert_eq!(read.rgb, frame.rgb);
        depth_error = depth_error.max(max_relative_depth_error(
            read.gt.as_ref().unwrap(),
            &frame.depth,
        ));
        if let Some(flow) = &frame.flow {
            flow_error = flow_error.max(max_flow_error(read.flow.as_ref().unwrap(), flow));
        }
    }
    println!(
        "FlyingThings3D round trip ({}): intrinsics {intrinsics_error:.2e} px, relative poses {pose_error:.2e}, depth {depth_error:.2e} (relative), flow {flow_error:.2e} px",
        convention.describe()
    );
    assert!(intrinsics_error < 1e-12);
    assert!(pose_error < 1e-9, "{pose_error}");
    assert!(depth_error < 1e-6, "{depth_error}");
    assert!(flow_error == 0.0, "{flow_error}");
}

#[test]
fn camera_to_world_blender_poses_are_found_and_read_back() {
    round_trip(PoseConvention::CameraToWorldBlender);
}

#[test]
fn world_to_camera_blender_poses_are_found_and_read_back() {
    round_trip(PoseConvention::WorldToCameraBlender);
}

#[test]
fn a_camera_that_does_not_move_gets_a_warning_that_no_convention_is_clearly_best() {
    let mut truth = scene(3, 64, 48);
    let first = truth.frames[0].depth.clone();
    let pose = truth.frames[0].pose;
    for frame in &mut truth.frames {
        frame.depth = first.clone();
        frame.pose = pose;
    }
    let dir = tempfile::tempdir().unwrap();
    write_scene(
        dir.path(),
        &truth,
        PoseConvention::CameraToWorldBlender,
        truth.intrinsics.fx,
    );
    let reader =
        FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(truth.intrinsics.fx)).unwrap();
    let warnings = reader.summary().warnings.join("\n");
    assert!(
        warnings.contains("no pose convention is clearly best"),
        "{}",
        reader.summary()
    );
    // A given convention is used without a test.
    let given = FlyingThingsOptions {
        convention: Some(PoseConvention::WorldToCameraOpenCv),
        ..options(truth.intrinsics.fx)
    };
    let reader = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", given).unwrap();
    assert_eq!(reader.convention(), PoseConvention::WorldToCameraOpenCv);
    assert!(reader.summary().warnings.is_empty());
}

#[test]
fn missing_files_bad_scene_names_and_broken_camera_data_are_errors_naming_the_file() {
    let truth = scene(3, 64, 48);
    let focal = truth.intrinsics.fx;
    let dir = tempfile::tempdir().unwrap();
    write_scene(
        dir.path(),
        &truth,
        PoseConvention::CameraToWorldBlender,
        focal,
    );

    let err = FlyingThings3D::open(dir.path(), "TRAIN/D/0000", options(focal)).unwrap_err();
    assert!(err.to_string().contains("TRAIN/A/0000"), "{err}");
    let err = FlyingThings3D::open(dir.path(), "TEST/A/0000", options(focal)).unwrap_err();
    assert!(
        err.to_string()
            .contains("frames_cleanpass/TEST/A/0000/left"),
        "{err}"
    );

    let disparity = dir.path().join("disparity/TRAIN/A/0000/left/0007.pfm");
    std::fs::remove_file(&disparity).unwrap();
    let err = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap_err();
    assert!(err.to_string().contains("0007.pfm"), "{err}");
    write_scene(
        dir.path(),
        &truth,
        PoseConvention::CameraToWorldBlender,
        focal,
    );

    // A disparity of the wrong size.
    let small = Image::filled(10, 10, 1, 1.0f32);
    write_pfm(&disparity, &small, Endian::Little).unwrap();
    let reader = FlyingThings3D::open(
        dir.path(),
        "TRAIN/A/0000",
        FlyingThingsOptions {
            convention: Some(PoseConvention::CameraToWorldBlender),
            ..options(focal)
        },
    )
    .unwrap();
    let err = reader.read_frame(1).unwrap_err();
    assert!(
        matches!(err, DataError::SizeMismatch { .. }) && err.to_string().contains("0007.pfm"),
        "{err}"
    );

    let camera_file = dir.path().join("camera_data/TRAIN/A/0000/camera_data.txt");
    let text = std::fs::read_to_string(&camera_file).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines[1] = "L 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0";
    std::fs::write(&camera_file, lines.join("\n")).unwrap();
    let err = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap_err();
    let message = err.to_string();
    assert!(
        message.contains("camera_data.txt")
            && message.contains("line 2")
            && message.contains("16 numbers"),
        "{err}"
    );
    lines[1] = "L 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 one";
    std::fs::write(&camera_file, lines.join("\n")).unwrap();
    let err = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap_err();
    assert!(err.to_string().contains("\"one\" is not a number"), "{err}");
}

/// FlyingThings3D is known to miss frames: one left out is named in `dropped`, and since the
/// frames are then not consecutive, no frame's flow is paired with a frame that is not its
/// neighbour (the flow is left out, saying why).
#[test]
fn a_frame_without_its_image_is_named_and_flow_is_never_paired_across_the_gap() {
    let truth = scene(5, 64, 48);
    let focal = truth.intrinsics.fx;
    let dir = tempfile::tempdir().unwrap();
    write_scene(
        dir.path(),
        &truth,
        PoseConvention::CameraToWorldBlender,
        focal,
    );
    let missing = FIRST_FRAME + 2;
    std::fs::remove_file(dir.path().join(format!(
        "frames_cleanpass/TRAIN/A/0000/left/{missing:04}.png"
    )))
    .unwrap();
    let reader = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap();
    let summary = reader.summary();
    assert_eq!(reader.frame_count(), 4);
    assert_eq!(summary.dropped.len(), 1, "{summary}");
    assert!(
        summary.dropped[0].starts_with(&format!("{missing:04}")),
        "{summary}"
    );
    assert!(!summary.has_flow, "{summary}");
    assert!(
        summary
            .warnings
            .iter()
            .any(|w| w.contains("not consecutive")),
        "{summary}"
    );
    for i in 0..4 {
        assert!(reader.read_frame(i).unwrap().flow.is_none(), "frame {i}");
    }
}

/// The data set's own convention is kept unless another is clearly more consistent; the
/// decision names both errors.
#[test]
fn the_data_sets_own_convention_is_kept_when_the_depth_confirms_it() {
    let truth = scene(5, 64, 48);
    let focal = truth.intrinsics.fx;
    let dir = tempfile::tempdir().unwrap();
    write_scene(
        dir.path(),
        &truth,
        PoseConvention::CameraToWorldBlender,
        focal,
    );
    let reader = FlyingThings3D::open(dir.path(), "TRAIN/A/0000", options(focal)).unwrap();
    assert_eq!(reader.convention(), PoseConvention::CameraToWorldBlender);
    let notes = reader.summary().notes.join("\n");
    assert!(notes.contains("the data set's own convention"), "{notes}");
}
