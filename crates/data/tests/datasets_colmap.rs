//! COLMAP: the text and the binary model of the same synthetic scene give the same sequence;
//! the model's arbitrary scale is recovered from the depth maps; distortion is rejected; broken
//! models are errors naming the file.

mod datasets_fixture;

use datasets_fixture::*;
use nalgebra::UnitQuaternion;
use std::fmt::Write as _;
use std::path::Path;
use tcod_data::datasets::colmap::{Colmap, ColmapOptions};
use tcod_data::datasets::DatasetSequence;
use tcod_data::formats::npy::write_npy;
use tcod_data::formats::rgb::write_rgb8;

/// The model's unit is this many metres⁻¹: translations are written multiplied by it.
const MODEL_SCALE: f64 = 0.37;

struct ModelImage {
    id: u32,
    q: [f64; 4],
    t: [f64; 3],
    name: String,
}

fn model_images(truth: &Truth) -> Vec<ModelImage> {
    // Ids out of name order, as COLMAP's are.
    truth
        .frames
        .iter()
        .enumerate()
        .map(|(i, frame)| {
            let q = UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(frame.pose.rotation()),
            );
            let t = frame.pose.translation() * MODEL_SCALE;
            ModelImage {
                id: (truth.frames.len() - i) as u32 * 3,
                q: [q.w, q.i, q.j, q.k],
                t: [t.x, t.y, t.z],
                name: format!("img_{i:03}.png"),
            }
        })
        .collect()
}

/// COLMAP's principal point: the centre of the top-left pixel is (0.5, 0.5).
fn camera_params(truth: &Truth) -> [f64; 4] {
    let k = truth.intrinsics;
    [k.fx, k.fy, k.cx + 0.5, k.cy + 0.5]
}

fn write_images_and_depth(scene: &Path, truth: &Truth) {
    std::fs::create_dir_all(scene.join("images")).unwrap();
    std::fs::create_dir_all(scene.join("depth")).unwrap();
    for (i, frame) in truth.frames.iter().enumerate() {
        write_rgb8(scene.join(format!("images/img_{i:03}.png")), &frame.rgb).unwrap();
        write_npy(scene.join(format!("depth/img_{i:03}.npy")), &frame.depth).unwrap();
    }
}

fn write_text_model(dir: &Path, truth: &Truth, model: &str, params: &[f64]) {
    std::fs::create_dir_all(dir).unwrap();
    let p: Vec<String> = params.iter().map(|v| format!("{v:.17e}")).collect();
    std::fs::write(
        dir.join("cameras.txt"),
        format!(
            "# Camera list\n# Number of cameras: 1\n1 {model} {} {} {}\n",
            truth.width,
            truth.height,
            p.join(" ")
        ),
    )
    .unwrap();
    let mut images = String::from("# Image list with two lines of data per image:\n");
    for image in model_images(truth) {
        let v: Vec<String> = image
            .q
            .iter()
            .chain(&image.t)
            .map(|v| format!("{v:.17e}"))
            .collect();
        writeln!(
            images,
            "{} {} 1 {}\n10.5 20.5 -1 30.0 40.0 7",
            image.id,
            v.join(" "),
            image.name
        )
        .unwrap();
    }
    std::fs::write(dir.join("images.txt"), images).unwrap();
}

fn write_binary_model(dir: &Path, truth: &Truth) {
    std::fs::create_dir_all(dir).unwrap();
    let mut cameras = Vec::new();
    cameras.extend(1u64.to_le_bytes());
    cameras.extend(1u32.to_le_bytes());
    cameras.extend(1u32.to_le_bytes()); // PINHOLE
    cameras.extend((truth.width as u64).to_le_bytes());
    cameras.extend((truth.height as u64).to_le_bytes());
    for v in camera_params(truth) {
        cameras.extend(v.to_le_bytes());
    }
    std::fs::write(dir.join("cameras.bin"), cameras).unwrap();
    let mut images = Vec::new();
    let list = model_images(truth);
    images.extend((list.len() as u64).to_le_bytes());
    for image in list {
        images.extend(image.id.to_le_bytes());
        for v in image.q.iter().chain(&image.t) {
            images.extend(v.to_le_bytes());
        }
        images.extend(1u32.to_le_bytes());
        images.extend(image.name.as_bytes());
        images.push(0);
        images.extend(2u64.to_le_bytes());
        for (x, y, id) in [(10.5f64, 20.5f64, -1i64), (30.0, 40.0, 7)] {
            images.extend(x.to_le_bytes());
            images.extend(y.to_le_bytes());
            images.extend(id.to_le_bytes());
        }
    }
    std::fs::write(dir.join("images.bin"), images).unwrap();
}

fn compare(reader: &Colmap, truth: &Truth) -> (f64, f64, f64) {
    let pose_error = relative_pose_error(reader, truth);
    let mut depth_error: f64 = 0.0;
    for (i, frame) in truth.frames.iter().enumerate() {
        let read = reader.read_frame(i).unwrap();
        assert_eq!(read.rgb, frame.rgb);
        depth_error = depth_error.max(max_relative_depth_error(
            read.depth.as_ref().unwrap(),
            &frame.depth,
        ));
    }
    (
        intrinsics_error(&reader.intrinsics(), &truth.intrinsics),
        pose_error,
        depth_error,
    )
}

#[test]
fn text_and_binary_models_give_the_same_sequence_at_the_depth_maps_scale() {
    let truth = scene(5, 96, 64);
    let text = tempfile::tempdir().unwrap();
    let binary = tempfile::tempdir().unwrap();
    write_images_and_depth(text.path(), &truth);
    write_images_and_depth(binary.path(), &truth);
    write_text_model(
        &text.path().join("sparse/0"),
        &truth,
        "PINHOLE",
        &camera_params(&truth),
    );
    write_binary_model(&binary.path().join("sparse"), &truth);

    let from_text = Colmap::open(text.path(), ColmapOptions::default()).unwrap();
    let from_binary = Colmap::open(binary.path(), ColmapOptions::default()).unwrap();
    println!("{}{}", from_text.summary(), from_binary.summary());
    assert_eq!(from_text.frame_count(), 5);
    assert_eq!(
        from_text.frame_name(0),
        "img_000",
        "sorted by name, not by id"
    );
    for i in 0..5 {
        assert_eq!(from_text.frame_name(i), from_binary.frame_name(i));
        assert_eq!(from_text.pose(i), from_binary.pose(i), "frame {i}");
    }
    assert_eq!(from_text.intrinsics(), from_binary.intrinsics());
    assert_eq!(from_text.scale(), from_binary.scale());

    let (k_error, pose_error, depth_error) = compare(&from_text, &truth);
    let scale_error = (from_text.scale() * MODEL_SCALE - 1.0).abs();
    println!("COLMAP round trip: intrinsics {k_error:.2e} px, recovered scale off by {scale_error:.2e} (relative), relative poses {pose_error:.2e}, depth {depth_error:.2e}");
    assert!(k_error < 1e-12);
    // The fixture's moving objects bias the scale search slightly.
    assert!(
        scale_error < 1e-2,
        "scale {} for a model at {MODEL_SCALE}",
        from_text.scale()
    );
    assert!(pose_error < 5e-3, "{pose_error}");
    assert_eq!(depth_error, 0.0);

    // Without alignment the model's own unit stays.
    let raw = Colmap::open(
        text.path(),
        ColmapOptions {
            align_scale: false,
            ..ColmapOptions::default()
        },
    )
    .unwrap();
    let expected = truth.frames[1].pose.translation() * MODEL_SCALE;
    assert!((raw.pose(1).translation() - expected).abs().max() < 1e-12);
}

#[test]
fn simple_pinhole_and_undistorted_opencv_are_read_and_distortion_is_rejected() {
    let truth = scene(2, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    write_images_and_depth(dir.path(), &truth);
    let [f, _, cx, cy] = camera_params(&truth);
    let model = dir.path().join("sparse/0");
    write_text_model(&model, &truth, "SIMPLE_PINHOLE", &[f, cx, cy]);
    let reader = Colmap::open(dir.path(), ColmapOptions::default()).unwrap();
    assert!(intrinsics_error(&reader.intrinsics(), &truth.intrinsics) < 1e-12);
    write_text_model(
        &model,
        &truth,
        "OPENCV",
        &[f, f, cx, cy, 0.0, 0.0, 0.0, 0.0],
    );
    assert!(Colmap::open(dir.path(), ColmapOptions::default()).is_ok());
    write_text_model(
        &model,
        &truth,
        "OPENCV",
        &[f, f, cx, cy, -0.1, 0.01, 0.0, 0.0],
    );
    let err = Colmap::open(dir.path(), ColmapOptions::default()).unwrap_err();
    assert!(
        err.to_string().contains("cameras.txt") && err.to_string().contains("image_undistorter"),
        "{err}"
    );
    write_text_model(
        &model,
        &truth,
        "OPENCV_FISHEYE",
        &[f, f, cx, cy, 0.0, 0.0, 0.0, 0.0],
    );
    let err = Colmap::open(dir.path(), ColmapOptions::default()).unwrap_err();
    assert!(err.to_string().contains("OPENCV_FISHEYE"), "{err}");
}

#[test]
fn broken_models_missing_depth_and_wrong_sizes_are_errors_naming_the_file() {
    let truth = scene(3, 64, 48);
    let dir = tempfile::tempdir().unwrap();
    let open = || Colmap::open(dir.path(), ColmapOptions::default());
    let err = open().unwrap_err();
    assert!(err.to_string().contains("no COLMAP model"), "{err}");
    write_images_and_depth(dir.path(), &truth);
    let model = dir.path().join("sparse");
    write_binary_model(&model, &truth);
    let bytes = std::fs::read(model.join("images.bin")).unwrap();
    std::fs::write(model.join("images.bin"), &bytes[..bytes.len() - 10]).unwrap();
    let err = open().unwrap_err();
    assert!(
        err.to_string().contains("images.bin") && err.to_string().contains("truncated"),
        "{err}"
    );
    write_binary_model(&model, &truth);

    std::fs::remove_file(dir.path().join("depth/img_001.npy")).unwrap();
    let err = open().unwrap_err();
    assert!(
        err.to_string().contains("depth") && err.to_string().contains("img_001"),
        "{err}"
    );
    write_npy(dir.path().join("depth/img_001.npy"), &truth.frames[1].depth).unwrap();

    let small = tcod_geometry::Image::filled(10, 10, 3, 0u8);
    write_rgb8(dir.path().join("images/img_002.png"), &small).unwrap();
    let err = open().unwrap().read_frame(2).unwrap_err();
    assert!(
        err.to_string().contains("img_002.png") && err.to_string().contains("10x10"),
        "{err}"
    );

    std::fs::remove_file(model.join("cameras.bin")).unwrap();
    std::fs::remove_file(model.join("images.bin")).unwrap();
    std::fs::write(model.join("cameras.txt"), "1 PINHOLE 64 48 50 50\n").unwrap();
    std::fs::write(model.join("images.txt"), "").unwrap();
    let err = open().unwrap_err();
    assert!(
        err.to_string().contains("cameras.txt") && err.to_string().contains("line 1"),
        "{err}"
    );
}

/// A conversion never changes what was right: a model whose translations already share the
/// depth maps' unit is estimated at ×1 within the estimate's noise, and keeps its own values.
#[test]
fn a_model_already_at_the_depth_maps_scale_keeps_its_translations() {
    let truth = scene(5, 96, 64);
    let dir = tempfile::tempdir().unwrap();
    write_images_and_depth(dir.path(), &truth);
    let model = dir.path().join("sparse/0");
    write_text_model(&model, &truth, "PINHOLE", &camera_params(&truth));
    // Rewritten in metres, as COLMAP leaves none of its images' POINTS2D lines behind here.
    let images = tcod_data::datasets::colmap::read_images_text(&model.join("images.txt")).unwrap();
    let mut text = String::new();
    for image in &images {
        let t = image.translation.map(|v| v / MODEL_SCALE);
        let [w, x, y, z] = image.quaternion;
        writeln!(
            text,
            "{} {w:.17e} {x:.17e} {y:.17e} {z:.17e} {:.17e} {:.17e} {:.17e} 1 {}",
            image.id, t[0], t[1], t[2], image.name
        )
        .unwrap();
    }
    std::fs::write(model.join("images.txt"), text).unwrap();
    let reader = Colmap::open(dir.path(), ColmapOptions::default()).unwrap();
    let summary = reader.summary().to_string();
    println!("{summary}");
    assert_eq!(
        reader.frame_count(),
        5,
        "every image, without POINTS2D lines"
    );
    assert_eq!(reader.scale(), 1.0, "{summary}");
    assert!(
        summary.contains("scale estimate ×") && summary.contains("the model's scale is kept"),
        "the estimate, its confidence and the decision are printed: {summary}"
    );
    for i in 0..5 {
        let written = truth.frames[i].pose.translation();
        let read = reader.pose(i).translation();
        assert!(
            (written - read).norm() < 1e-12,
            "frame {i}: {read} for {written}"
        );
    }
}

/// A model at an arbitrary scale is corrected, and the summary says so with the confidence.
#[test]
fn a_model_at_another_scale_is_corrected_and_the_summary_says_by_how_much_and_how_sure() {
    let truth = scene(5, 96, 64);
    let dir = tempfile::tempdir().unwrap();
    write_images_and_depth(dir.path(), &truth);
    write_text_model(
        &dir.path().join("sparse/0"),
        &truth,
        "PINHOLE",
        &camera_params(&truth),
    );
    let reader = Colmap::open(dir.path(), ColmapOptions::default()).unwrap();
    let summary = reader.summary().to_string();
    assert!(
        (reader.scale() * MODEL_SCALE - 1.0).abs() < 1e-2,
        "{summary}"
    );
    assert!(
        summary.contains("applied to the translations") && summary.contains("pairs' own estimates"),
        "{summary}"
    );
}
