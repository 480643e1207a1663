//! MPI Sintel: a synthetic scene written in the training set's layout (.png, .dpt, .cam, .flo)
//! reads back to the same depth, poses, intrinsics and flow; broken files are errors naming them.

mod datasets_fixture;

use datasets_fixture::*;
use std::path::Path;
use tcod_data::datasets::sintel::{list_scenes, Camera, Pass, Sintel};
use tcod_data::datasets::DatasetSequence;
use tcod_data::formats::flo::write_flo;
use tcod_data::formats::rgb::write_rgb8;
use tcod_data::formats::sintel::{write_cam, write_dpt};
use tcod_geometry::Intrinsics;

fn write_scene(root: &Path, scene: &str, truth: &Truth) {
    let training = root.join("training");
    let dirs = ["final", "depth", "camdata_left", "flow"].map(|d| training.join(d).join(scene));
    for dir in &dirs {
        std::fs::create_dir_all(dir).unwrap();
    }
    for (i, frame) in truth.frames.iter().enumerate() {
        let name = format!("frame_{:04}", i + 1);
        write_rgb8(dirs[0].join(format!("{name}.png")), &frame.rgb).unwrap();
        write_dpt(dirs[1].join(format!("{name}.dpt")), &frame.depth).unwrap();
        write_cam(
            dirs[2].join(format!("{name}.cam")),
            &truth.intrinsics,
            &frame.pose,
        )
        .unwrap();
        if let Some(flow) = &frame.flow {
            write_flo(dirs[3].join(format!("{name}.flo")), flow).unwrap();
        }
    }
}

#[test]
fn a_scene_reads_back_to_its_depth_poses_intrinsics_and_flow() {
    let truth = scene(4, 96, 64);
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), "alley_1", &truth);
    assert_eq!(
        list_scenes(dir.path(), Pass::Final).unwrap(),
        vec!["alley_1".to_string()]
    );
    let reader = Sintel::open(dir.path(), "alley_1", Pass::Final, Camera::Left).unwrap();
    println!("{}", reader.summary());
    assert_eq!(reader.frame_count(), 4);
    assert_eq!(reader.frame_name(0), "frame_0001");
    let intrinsics_error = intrinsics_error(&reader.intrinsics(), &truth.intrinsics);
    let pose_error = relative_pose_error(&reader, &truth);
    let (mut depth_error, mut flow_error): (f64, f64) = (0.0, 0.0);
    for (i, frame) in truth.frames.iter().enumerate() {
        let read = reader.read_frame(i).unwrap();
        assert_eq!(read.rgb, frame.rgb);
        depth_error = depth_error.max(max_relative_depth_error(
            read.gt.as_ref().unwrap(),
            &frame.depth,
        ));
        match &frame.flow {
            Some(flow) => {
                flow_error = flow_error.max(max_flow_error(read.flow.as_ref().unwrap(), flow))
            }
            None => assert!(read.flow.is_none(), "the last frame has no flow"),
        }
    }
    println!("Sintel round trip: intrinsics {intrinsics_error:.2e} px, relative poses {pose_error:.2e}, depth {depth_error:.2e}, flow {flow_error:.2e} px");
    assert_eq!(intrinsics_error, 0.0);
    assert!(pose_error < 1e-12);
    assert_eq!(depth_error, 0.0);
    assert_eq!(flow_error, 0.0);
}

#[test]
fn missing_and_broken_files_are_errors_naming_them() {
    let truth = scene(3, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), "cave_2", &truth);
    let training = dir.path().join("training");

    let err = Sintel::open(dir.path(), "nowhere", Pass::Final, Camera::Left).unwrap_err();
    assert!(err.to_string().contains("final/nowhere"), "{err}");
    let err = Sintel::open(dir.path(), "cave_2", Pass::Clean, Camera::Left).unwrap_err();
    assert!(err.to_string().contains("clean/cave_2"), "{err}");
    let err = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Right).unwrap_err();
    assert!(err.to_string().contains("left camera only"), "{err}");

    // A truncated camera file.
    let cam = training.join("camdata_left/cave_2/frame_0002.cam");
    let bytes = std::fs::read(&cam).unwrap();
    std::fs::write(&cam, &bytes[..bytes.len() - 8]).unwrap();
    let err = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Left).unwrap_err();
    assert!(err.to_string().contains("frame_0002.cam"), "{err}");
    // Another focal length in one frame.
    let zoomed = Intrinsics {
        fx: truth.intrinsics.fx * 1.1,
        ..truth.intrinsics
    };
    write_cam(&cam, &zoomed, &truth.frames[1].pose).unwrap();
    let err = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Left).unwrap_err();
    assert!(
        err.to_string().contains("frame_0002.cam") && err.to_string().contains("one camera"),
        "{err}"
    );
    write_cam(&cam, &truth.intrinsics, &truth.frames[1].pose).unwrap();

    // A frame without depth; a depth map of the wrong size.
    let depth = training.join("depth/cave_2/frame_0003.dpt");
    std::fs::remove_file(&depth).unwrap();
    let err = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Left).unwrap_err();
    assert!(err.to_string().contains("frame_0003.dpt"), "{err}");
    write_dpt(&depth, &tcod_geometry::Image::filled(8, 8, 1, 1.0)).unwrap();
    let reader = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Left).unwrap();
    let err = reader.read_frame(2).unwrap_err();
    assert!(
        err.to_string().contains("frame_0003.dpt") && err.to_string().contains("8x8"),
        "{err}"
    );

    // Flow missing in the middle of the scene.
    std::fs::remove_file(training.join("flow/cave_2/frame_0001.flo")).unwrap();
    let err = Sintel::open(dir.path(), "cave_2", Pass::Final, Camera::Left).unwrap_err();
    assert!(err.to_string().contains("frame_0001.flo"), "{err}");
}

/// No frame is dropped silently: a gap in the numbering is the missing image, named; a file
/// that is a link to a device is called that, not missing; a missing flow between frames is
/// named; the last frame has no flow even when a file is there (it would point past the end).
#[test]
fn gaps_special_files_and_missing_flow_are_errors_naming_the_file() {
    let truth = scene(4, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), "bamboo_1", &truth);
    let training = dir.path().join("training");
    let open = || Sintel::open(dir.path(), "bamboo_1", Pass::Final, Camera::Left);

    let image = training.join("final/bamboo_1/frame_0002.png");
    let kept = std::fs::read(&image).unwrap();
    std::fs::remove_file(&image).unwrap();
    let err = open().unwrap_err().to_string();
    assert!(
        err.contains("frame_0002.png") && err.contains("missing"),
        "{err}"
    );
    std::fs::write(&image, kept).unwrap();

    let depth = training.join("depth/bamboo_1/frame_0001.dpt");
    std::fs::remove_file(&depth).unwrap();
    std::os::unix::fs::symlink("/dev/zero", &depth).unwrap();
    let err = open().unwrap_err().to_string();
    assert!(
        err.contains("frame_0001.dpt")
            && err.contains("not a regular file")
            && !err.contains("is missing"),
        "{err}"
    );
    std::fs::remove_file(&depth).unwrap();
    write_dpt(&depth, &truth.frames[0].depth).unwrap();

    let flow = training.join("flow/bamboo_1/frame_0002.flo");
    std::fs::remove_file(&flow).unwrap();
    let err = open().unwrap_err().to_string();
    assert!(err.contains("frame_0002.flo"), "{err}");
    write_flo(&flow, truth.frames[1].flow.as_ref().unwrap()).unwrap();

    write_flo(
        training.join("flow/bamboo_1/frame_0004.flo"),
        truth.frames[0].flow.as_ref().unwrap(),
    )
    .unwrap();
    let reader = open().unwrap();
    assert!(reader.read_frame(3).unwrap().flow.is_none());
    assert!(reader.read_frame(2).unwrap().flow.is_some());
}
