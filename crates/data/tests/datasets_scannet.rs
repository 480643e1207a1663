//! ScanNet exports: a synthetic scene written as SensReader does (JPEG colour at twice the depth
//! resolution, 16-bit millimetre depth, camera-to-world pose text, 4×4 intrinsics) reads back to
//! the same depth, poses and intrinsics; a frame with a `-inf` pose is skipped with a warning
//! naming it; the real sample in ../shared is read when present.

mod datasets_fixture;

use datasets_fixture::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tcod_data::datasets::scannet::{ScanNet, ScanNetOptions};
use tcod_data::datasets::DatasetSequence;
use tcod_data::formats::png16::write_png16_depth;
use tcod_data::formats::rgb::write_rgb8;
use tcod_geometry::{Image, Intrinsics};

fn matrix_text(m: &nalgebra::Matrix4<f64>) -> String {
    let mut s = String::new();
    for r in 0..4 {
        let row: Vec<String> = (0..4).map(|c| format!("{:.12}", m[(r, c)])).collect();
        writeln!(s, "{}", row.join(" ")).unwrap();
    }
    s
}

fn intrinsic_text(k: &Intrinsics) -> String {
    format!(
        "{} 0 {} 0\n0 {} {} 0\n0 0 1 0\n0 0 0 1\n",
        k.fx, k.cx, k.fy, k.cy
    )
}

/// Colour upsampled ×2 (nearest) and written as JPEG, as ScanNet's colour is larger than depth.
fn write_scene(dir: &Path, truth: &Truth) {
    for folder in ["color", "depth", "pose", "intrinsic"] {
        std::fs::create_dir_all(dir.join(folder)).unwrap();
    }
    std::fs::write(
        dir.join("intrinsic/intrinsic_depth.txt"),
        intrinsic_text(&truth.intrinsics),
    )
    .unwrap();
    let colour_k = truth.intrinsics.rescaled(
        (truth.width, truth.height),
        (2 * truth.width, 2 * truth.height),
    );
    std::fs::write(
        dir.join("intrinsic/intrinsic_color.txt"),
        intrinsic_text(&colour_k),
    )
    .unwrap();
    for (i, frame) in truth.frames.iter().enumerate() {
        let big = Image::from_fn(2 * truth.width, 2 * truth.height, 3, |x, y, c| {
            frame.rgb.get(x / 2, y / 2, c)
        });
        write_rgb8(dir.join(format!("color/{i}.jpg")), &big).unwrap();
        write_png16_depth(dir.join(format!("depth/{i}.png")), &frame.depth).unwrap();
        std::fs::write(
            dir.join(format!("pose/{i}.txt")),
            matrix_text(frame.pose.camera_to_world()),
        )
        .unwrap();
    }
}

#[test]
fn an_export_reads_back_and_frames_with_infinite_poses_are_skipped_by_name() {
    let truth = scene(12, 96, 64);
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), &truth);
    std::fs::write(
        dir.path().join("pose/11.txt"),
        "-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n-inf -inf -inf -inf\n",
    )
    .unwrap();
    let reader = ScanNet::open(dir.path(), ScanNetOptions::default()).unwrap();
    println!("{}", reader.summary());
    assert_eq!(
        reader.summary().dropped,
        ["11 (pose/11.txt is not finite)"],
        "every frame left out is named"
    );
    assert!(reader
        .summary()
        .to_string()
        .contains("1 frame(s) left out: 11"));
    assert_eq!(reader.frame_count(), 11);
    // Numeric order: 10 comes after 9.
    assert_eq!((reader.frame_name(9), reader.frame_name(10)), ("9", "10"));
    let mut truth = truth;
    truth.frames.pop();
    assert_eq!(reader.size(), (96, 64));
    let intrinsics_error = intrinsics_error(&reader.intrinsics(), &truth.intrinsics);
    let pose_error = relative_pose_error(&reader, &truth);
    let (mut depth_error, mut rgb_error): (f64, f64) = (0.0, 0.0);
    for (i, frame) in truth.frames.iter().enumerate() {
        let read = reader.read_frame(i).unwrap();
        let gt = read.gt.unwrap();
        assert_eq!(
            read.depth.as_ref(),
            Some(&gt),
            "the sensor depth is the estimate too"
        );
        let worst = gt
            .data()
            .iter()
            .zip(frame.depth.data())
            .filter(|(_, &t)| t > 0.0)
            .map(|(&r, &t)| (r - t).abs() as f64)
            .fold(0.0, f64::max);
        depth_error = depth_error.max(worst);
        rgb_error = rgb_error.max(mean_rgb_error(&read.rgb, &frame.rgb));
    }
    println!("ScanNet round trip: intrinsics {intrinsics_error:.2e} px, relative poses {pose_error:.2e}, depth {:.3} mm, colour {rgb_error:.2}/255 mean (JPEG, resized)", depth_error * 1000.0);
    assert!(intrinsics_error < 1e-9);
    assert!(pose_error < 1e-9, "{pose_error}");
    assert!(
        depth_error <= 0.0005 + 1e-6,
        "millimetre rounding only: {depth_error}"
    );
    assert!(rgb_error < 8.0, "{rgb_error}");

    // A chosen size scales the intrinsics.
    let half = ScanNet::open(
        dir.path(),
        ScanNetOptions {
            size: Some((48, 32)),
        },
    )
    .unwrap();
    let expected = truth.intrinsics.rescaled((96, 64), (48, 32));
    assert!(intrinsics_error_of(&half.intrinsics(), &expected) < 1e-12);
    assert_eq!(half.read_frame(0).unwrap().rgb.size(), (48, 32));
}

fn intrinsics_error_of(a: &Intrinsics, b: &Intrinsics) -> f64 {
    intrinsics_error(a, b)
}

#[test]
fn missing_depth_wrong_sizes_and_broken_pose_files_are_errors_naming_the_file() {
    let truth = scene(3, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    write_scene(dir.path(), &truth);
    let open = || ScanNet::open(dir.path(), ScanNetOptions::default());

    std::fs::write(dir.path().join("pose/1.txt"), "1 0 0\n0 1 0\n").unwrap();
    let err = open().unwrap_err();
    assert!(
        err.to_string().contains("pose/1.txt") && err.to_string().contains("16 numbers"),
        "{err}"
    );
    std::fs::write(
        dir.path().join("pose/1.txt"),
        matrix_text(truth.frames[1].pose.camera_to_world()),
    )
    .unwrap();

    std::fs::remove_file(dir.path().join("depth/2.png")).unwrap();
    let err = open().unwrap_err();
    assert!(err.to_string().contains("depth/2.png"), "{err}");
    write_png16_depth(
        dir.path().join("depth/2.png"),
        &Image::filled(10, 10, 1, 1.0),
    )
    .unwrap();
    let err = open().unwrap().read_frame(2).unwrap_err();
    assert!(
        err.to_string().contains("depth/2.png") && err.to_string().contains("10x10"),
        "{err}"
    );

    std::fs::remove_dir_all(dir.path().join("intrinsic")).unwrap();
    let err = open().unwrap_err();
    assert!(err.to_string().contains("intrinsic"), "{err}");
}

fn shared_sample() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/scannet-sample");
    dir.is_dir().then_some(dir)
}

#[test]
fn the_shared_sample_has_11_frames_of_metric_depth_at_640x480() {
    let Some(dir) = shared_sample() else {
        eprintln!("skipped: ../shared/data/scannet-sample is not in this checkout");
        return;
    };
    let reader = ScanNet::open(&dir, ScanNetOptions::default()).unwrap();
    println!("{}", reader.summary());
    assert_eq!(reader.frame_count(), 11);
    assert_eq!(reader.size(), (640, 480));
    let frame = reader.read_frame(0).unwrap();
    let gt = frame.gt.unwrap();
    let mut valid: Vec<f32> = gt.data().iter().copied().filter(|&d| d > 0.0).collect();
    valid.sort_by(f32::total_cmp);
    let median = valid[valid.len() / 2];
    println!(
        "frame 0: {} valid depths, median {median:.3} m, range {:.3}–{:.3} m",
        valid.len(),
        valid[0],
        valid[valid.len() - 1]
    );
    assert!(valid.len() > gt.pixel_count() / 2);
    assert!((0.3..8.0).contains(&median), "an indoor scene: {median}");
    assert!(valid[valid.len() - 1] < 15.0);
}
