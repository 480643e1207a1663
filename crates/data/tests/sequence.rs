//! Native sequences: writer → reader round trips, validation, and the real reference sequence.

use std::path::{Path, PathBuf};
use tcod_data::sequence::{FrameData, Sequence, SequenceMeta, SequenceWriter, SEQUENCE_FILE};
use tcod_data::{DataError, DepthFormat};
use tcod_geometry::{Image, Intrinsics, Pose};

const W: usize = 24;
const H: usize = 16;

fn intrinsics() -> Intrinsics {
    Intrinsics::new(20.0, 21.0, 11.5, 7.5).unwrap()
}

fn pose(i: usize) -> Pose {
    let rotation = nalgebra::Rotation3::from_euler_angles(0.01 * i as f64, -0.03 * i as f64, 0.0);
    Pose::from_rotation_translation(
        rotation.into_inner(),
        nalgebra::Vector3::new(0.1 * i as f64, 0.0, 0.02),
    )
}

struct Frame {
    rgb: Image<f32>,
    depth: Image<f32>,
    gt: Image<f32>,
    flow: Image<f32>,
    dynamic: Image<u8>,
}

fn frame(i: usize) -> Frame {
    // Millimetre-exact depths so that the 16-bit PNG format round-trips them too.
    let depth = Image::from_fn(W, H, 1, |x, y, _| {
        (1000 + 37 * x + 101 * y + 7 * i) as f32 / 1000.0
    });
    let gt = Image::from_fn(W, H, 1, |x, y, _| {
        (1500 + 11 * x + 3 * y + i) as f32 / 1000.0
    });
    Frame {
        rgb: Image::from_fn(W, H, 3, |x, y, c| {
            ((x * 10 + y * 3 + c * 70 + i) % 256) as f32 / 255.0
        }),
        depth,
        gt,
        flow: Image::from_fn(W, H, 2, |x, y, c| {
            if c == 0 {
                x as f32 * 0.5
            } else {
                -(y as f32) - i as f32
            }
        }),
        dynamic: Image::from_fn(W, H, 1, |x, y, _| if x > 10 + i && y < 6 { 255 } else { 0 }),
    }
}

fn bits(image: &Image<f32>) -> Vec<u32> {
    image.data().iter().map(|v| v.to_bits()).collect()
}

/// Writes `count` frames with every optional kind (no flow for the last frame).
fn write_sequence(dir: &Path, format: DepthFormat, count: usize) -> Sequence {
    let mut writer = SequenceWriter::create(dir, W, H, intrinsics(), format).unwrap();
    for i in 0..count {
        let f = frame(i);
        let name = format!("{i:06}");
        writer
            .write_frame(FrameData {
                name: &name,
                pose: pose(i),
                rgb: &f.rgb,
                depth: &f.depth,
                gt: Some(&f.gt),
                flow: (i + 1 < count).then_some(&f.flow),
                dynamic: Some(&f.dynamic),
            })
            .unwrap();
    }
    writer.finish().unwrap()
}

#[test]
fn every_depth_format_round_trips_a_whole_sequence() {
    for format in DepthFormat::ALL {
        let dir = tempfile::tempdir().unwrap();
        let seq_dir = dir.path().join("seq");
        write_sequence(&seq_dir, format, 3);
        let seq = Sequence::open(&seq_dir).unwrap();
        assert_eq!(seq.frame_count(), 3);
        assert_eq!(seq.size(), (W, H));
        assert_eq!(seq.depth_format(), format);
        assert_eq!(seq.gt_format(), Some(format));
        assert!(seq.has_gt() && seq.has_flow() && seq.has_dynamic());
        assert_eq!(*seq.intrinsics(), intrinsics());
        seq.verify().unwrap();
        for i in 0..3 {
            let f = frame(i);
            assert_eq!(seq.frame_name(i), format!("{i:06}"));
            assert_eq!(
                seq.pose(i).to_row_major(),
                pose(i).to_row_major(),
                "poses survive JSON bit-exactly"
            );
            assert_eq!(bits(&seq.read_rgb(i).unwrap()), bits(&f.rgb));
            assert_eq!(
                bits(&seq.read_depth(i).unwrap()),
                bits(&f.depth),
                "{format}"
            );
            assert_eq!(
                bits(&seq.read_gt(i).unwrap().unwrap()),
                bits(&f.gt),
                "{format}"
            );
            assert_eq!(seq.read_dynamic(i).unwrap().unwrap(), f.dynamic);
            match seq.read_flow(i).unwrap() {
                Some(flow) => assert_eq!(bits(&flow), bits(&f.flow)),
                None => assert_eq!(i, 2, "only the last frame lacks flow"),
            }
        }
        assert!(!dir.path().join("seq").join(".sequence.json.tmp").exists());
    }
}

#[test]
fn optional_data_is_optional() {
    let dir = tempfile::tempdir().unwrap();
    let mut writer =
        SequenceWriter::create(dir.path(), W, H, intrinsics(), DepthFormat::Npy).unwrap();
    let f = frame(0);
    let data = FrameData {
        name: "a",
        pose: pose(0),
        rgb: &f.rgb,
        depth: &f.depth,
        gt: None,
        flow: None,
        dynamic: None,
    };
    writer.write_frame(data).unwrap();
    writer.write_frame(FrameData { name: "b", ..data }).unwrap();
    let seq = writer.finish().unwrap();
    assert!(!seq.has_gt() && !seq.has_flow() && !seq.has_dynamic());
    assert!(seq.read_gt(1).unwrap().is_none());
    assert!(seq.read_flow(0).unwrap().is_none());
    assert!(seq.read_dynamic(0).unwrap().is_none());
}

#[test]
fn writer_rejects_inconsistent_frames_and_non_empty_folders() {
    let dir = tempfile::tempdir().unwrap();
    let mut writer =
        SequenceWriter::create(dir.path().join("s"), W, H, intrinsics(), DepthFormat::Npy).unwrap();
    let f = frame(0);
    let data = FrameData {
        name: "a",
        pose: pose(0),
        rgb: &f.rgb,
        depth: &f.depth,
        gt: Some(&f.gt),
        flow: None,
        dynamic: None,
    };
    writer.write_frame(data).unwrap();
    let reason = |e: DataError| match e {
        DataError::Invalid { reason, .. } => reason,
        other => panic!("expected Invalid, got {other}"),
    };
    assert!(reason(writer.write_frame(data).unwrap_err()).contains("duplicate"));
    assert!(reason(
        writer
            .write_frame(FrameData {
                name: "b",
                gt: None,
                ..data
            })
            .unwrap_err()
    )
    .contains("every frame"));
    let small = Image::<f32>::new(W - 1, H, 1);
    assert!(reason(
        writer
            .write_frame(FrameData {
                name: "b",
                depth: &small,
                ..data
            })
            .unwrap_err()
    )
    .contains("23x16x1"));
    assert!(reason(
        writer
            .write_frame(FrameData {
                name: "a/b",
                ..data
            })
            .unwrap_err()
    )
    .contains("may only hold"));
    assert!(
        !dir.path().join("s/depth/b.npy").exists(),
        "a rejected frame writes nothing"
    );
    writer.finish().unwrap();
    let again = SequenceWriter::create(dir.path().join("s"), W, H, intrinsics(), DepthFormat::Npy)
        .unwrap_err();
    assert!(reason(again).contains("not empty"));
}

fn rewrite_json(dir: &Path, edit: impl FnOnce(&mut SequenceMeta)) {
    let path = dir.join(SEQUENCE_FILE);
    let mut meta: SequenceMeta =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut meta);
    std::fs::write(&path, serde_json::to_string(&meta).unwrap()).unwrap();
}

fn open_error(dir: &Path) -> String {
    let err = Sequence::open(dir).unwrap_err();
    assert!(matches!(err, DataError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("sequence.json"), "{err}");
    err.to_string()
}

#[test]
fn open_rejects_duplicate_names_bad_poses_and_unsafe_names() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), DepthFormat::Npy, 3);

    rewrite_json(dir.path(), |m| m.frames[2].name = m.frames[0].name.clone());
    assert!(open_error(dir.path()).contains("duplicate frame name \"000000\""));

    rewrite_json(dir.path(), |m| {
        m.frames[2].name = "000002".into();
        m.frames[1].world_to_camera = [0.0; 16];
        m.frames[1].world_to_camera[15] = 1.0;
    });
    let message = open_error(dir.path());
    assert!(
        message.contains("frame 1") && message.contains("not invertible"),
        "{message}"
    );

    rewrite_json(dir.path(), |m| {
        m.frames[1].world_to_camera = pose(1).to_row_major()
    });
    let json = dir.path().join(SEQUENCE_FILE);
    let text = std::fs::read_to_string(&json)
        .unwrap()
        .replace("000001", "a/b");
    std::fs::write(&json, text).unwrap();
    assert!(open_error(dir.path()).contains("\"a/b\""));

    // JSON has no NaN: a non-finite entry can only arrive as a non-number, a JSON error.
    let text = std::fs::read_to_string(&json)
        .unwrap()
        .replace("a/b", "000001");
    let broken = text.replacen("1.0", "null", 1);
    std::fs::write(&json, broken).unwrap();
    let err = Sequence::open(dir.path()).unwrap_err();
    assert!(
        matches!(err, DataError::Json { .. }) && err.to_string().contains("sequence.json"),
        "{err}"
    );
}

#[test]
fn a_bottom_row_off_by_rounding_is_accepted_and_a_wrong_one_is_not() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), DepthFormat::Npy, 2);
    rewrite_json(dir.path(), |m| {
        m.frames[1].world_to_camera[15] = 1.0000000000000002;
        m.frames[1].world_to_camera[12] = -1e-17;
    });
    let seq = Sequence::open(dir.path()).unwrap();
    assert_eq!(seq.pose(1).world_to_camera()[(3, 3)], 1.0);
    assert_eq!(seq.pose(1).world_to_camera()[(3, 0)], 0.0);
    rewrite_json(dir.path(), |m| m.frames[1].world_to_camera[14] = 1e-3);
    assert!(open_error(dir.path()).contains("bottom row"));
}

#[test]
fn open_rejects_a_non_rigid_pose_and_bad_intrinsics() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), DepthFormat::Npy, 2);
    rewrite_json(dir.path(), |m| m.frames[1].world_to_camera[0] = 2.0);
    assert!(open_error(dir.path()).contains("not orthonormal"));
    rewrite_json(dir.path(), |m| {
        m.frames[1].world_to_camera = pose(1).to_row_major();
        m.intrinsics.fx = -1.0;
    });
    assert!(open_error(dir.path()).contains("intrinsics"));
}

#[test]
fn reading_an_image_of_the_wrong_size_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), DepthFormat::Exr, 2);
    tcod_data::formats::exr::write_exr(seq.depth_path(1), &Image::filled(W, H + 1, 1, 1.0))
        .unwrap();
    tcod_data::formats::rgb::write_mask(seq.dynamic_path(0).unwrap(), &Image::new(3, 3, 1))
        .unwrap();
    for err in [
        seq.read_depth(1).unwrap_err(),
        seq.read_dynamic(0).unwrap_err(),
    ] {
        assert!(matches!(err, DataError::SizeMismatch { .. }), "{err}");
    }
    let err = seq.read_depth(1).unwrap_err();
    assert!(
        err.to_string().contains("depth/000001.exr") && err.to_string().contains("24x17"),
        "{err}"
    );
    let err = seq.verify().unwrap_err();
    assert!(matches!(err, DataError::SizeMismatch { .. }), "{err}");
    assert!(
        err.path().ends_with("dynamic/000000.png"),
        "the first problem in frame order: {err}"
    );
    tcod_data::formats::rgb::write_mask(seq.dynamic_path(0).unwrap(), &Image::new(W, H, 1))
        .unwrap();
    tcod_data::formats::rgb::write_rgb(seq.rgb_path(0), &Image::new(W + 2, H, 3)).unwrap();
    let err = seq.verify().unwrap_err();
    assert!(
        err.path().ends_with("rgb/000000.png") && err.to_string().contains("26x16"),
        "{err}"
    );
    std::fs::remove_file(seq.rgb_path(1)).unwrap();
    let err = seq.verify_files().unwrap_err();
    assert!(
        matches!(err, DataError::Io { .. }) && err.path().ends_with("rgb/000001.png"),
        "{err}"
    );
}

#[test]
fn missing_and_ambiguous_depth_files_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let seq = write_sequence(dir.path(), DepthFormat::Npy, 2);
    let png = dir.path().join("depth/000000.png");
    tcod_data::formats::png16::write_png16_depth(&png, &frame(0).depth).unwrap();
    let err = Sequence::open(dir.path()).unwrap_err();
    assert!(err.to_string().contains("several depth files"), "{err}");
    std::fs::remove_file(&png).unwrap();
    std::fs::remove_file(seq.depth_path(0)).unwrap();
    let err = Sequence::open(dir.path()).unwrap_err();
    assert!(err.to_string().contains("no depth file 000000"), "{err}");
    std::fs::remove_file(dir.path().join(SEQUENCE_FILE)).unwrap();
    assert!(matches!(
        Sequence::open(dir.path()).unwrap_err(),
        DataError::Io { .. }
    ));
}

fn reference_room() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/metrics/room");
    if !dir.is_dir() {
        eprintln!("note: {} is absent, skipping", dir.display());
        return None;
    }
    Some(dir)
}

#[test]
fn reads_the_reference_room_sequence() {
    let Some(dir) = reference_room() else { return };
    let seq = Sequence::open(&dir).unwrap();
    assert_eq!(seq.frame_count(), 8);
    assert_eq!(seq.size(), (96, 72));
    assert_eq!(seq.depth_format(), DepthFormat::Npy);
    assert!(seq.has_gt() && seq.has_flow() && seq.has_dynamic());
    seq.verify().unwrap();
    for i in 0..seq.frame_count() {
        let rgb = seq.read_rgb(i).unwrap();
        assert_eq!(rgb.channels(), 3);
        let depth = seq.read_depth(i).unwrap();
        let gt = seq.read_gt(i).unwrap().unwrap();
        let valid = gt
            .data()
            .iter()
            .filter(|&&d| tcod_geometry::is_valid_depth(d))
            .count();
        assert!(valid > gt.pixel_count() / 2, "ground truth mostly valid");
        assert!(
            gt.data()
                .iter()
                .all(|&d| d == 0.0 || (0.1..100.0).contains(&d)),
            "metres"
        );
        assert!(depth.data().iter().any(|&d| d != 0.0));
        let dynamic = seq.read_dynamic(i).unwrap().unwrap();
        let moving = dynamic.data().iter().filter(|&&m| m != 0).count();
        assert!(
            moving > 0 && moving < dynamic.pixel_count() / 2,
            "frame {i}: {moving} moving pixels"
        );
        let flow = seq.read_flow(i).unwrap();
        assert_eq!(flow.is_some(), i + 1 < seq.frame_count());
        if let Some(flow) = flow {
            assert_eq!(flow.channels(), 2);
            assert!(flow.data().iter().all(|v| v.is_finite() && v.abs() < 96.0));
        }
    }
}

#[test]
fn reference_npy_and_flo_files_re_encode_byte_for_byte() {
    let Some(dir) = reference_room() else { return };
    // Written by NumPy and by a Middlebury writer: ours must produce the very same bytes.
    let npy_path = dir.join("gt/000003.npy");
    let original = std::fs::read(&npy_path).unwrap();
    let depth = tcod_data::formats::npy::read_npy(&npy_path).unwrap();
    assert_eq!(tcod_data::formats::npy::encode_npy(&depth), original);

    let flo_path = dir.join("flow/000002.flo");
    let flow = tcod_data::formats::flo::read_flo(&flo_path).unwrap();
    let out = tempfile::tempdir().unwrap();
    let written = out.path().join("f.flo");
    tcod_data::formats::flo::write_flo(&written, &flow).unwrap();
    assert_eq!(
        std::fs::read(&written).unwrap(),
        std::fs::read(&flo_path).unwrap()
    );
}

#[test]
fn a_sequence_with_gt_but_no_depth_folder_opens_and_says_it_has_no_estimate() {
    let dir = tempfile::tempdir().unwrap();
    write_sequence(dir.path(), DepthFormat::Npy, 2);
    std::fs::remove_dir_all(dir.path().join("depth")).unwrap();
    let seq = Sequence::open(dir.path()).unwrap();
    assert!(!seq.has_depth() && seq.has_gt());
    assert_eq!(seq.depth_format(), DepthFormat::Npy);
    seq.verify().unwrap();
    assert_eq!(bits(&seq.read_gt(1).unwrap().unwrap()), bits(&frame(1).gt));
    let err = seq.read_depth(0).unwrap_err().to_string();
    assert!(
        err.contains("depth") && err.contains("no estimated depth"),
        "{err}"
    );
    std::fs::remove_dir_all(dir.path().join("gt")).unwrap();
    let err = Sequence::open(dir.path()).unwrap_err();
    assert!(matches!(err, DataError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("depth/, gt/ or both"), "{err}");
}
