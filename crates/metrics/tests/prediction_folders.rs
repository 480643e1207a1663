//! Prediction folders: DIR or DIR/depth, and errors that name the file or frame at fault.

use std::path::Path;
use tcod_data::formats::npy::write_npy;
use tcod_data::formats::DepthFormat;
use tcod_data::sequence::{FrameData, SequenceWriter};
use tcod_geometry::{Image, Intrinsics, Pose};
use tcod_metrics::evaluate::{evaluate, EvalOptions};
use tcod_metrics::frames::EvalError;
use tcod_metrics::source::{Prediction, SequenceFrames};

const W: usize = 24;
const H: usize = 16;

fn truth(t: usize) -> Image<f32> {
    Image::from_fn(W, H, 1, |x, y, _| {
        2.0 + 0.02 * x as f32 + 0.01 * (y + t) as f32
    })
}

/// A three-frame sequence with ground truth and a prediction folder `pred/depth` holding the
/// ground truth plus 0.1 m.
fn fixture(root: &Path) {
    let k = Intrinsics::new(30.0, 30.0, 11.5, 7.5).unwrap();
    let mut writer = SequenceWriter::create(root.join("seq"), W, H, k, DepthFormat::Npy).unwrap();
    for t in 0..3 {
        let rgb = Image::from_fn(W, H, 3, |x, y, c| ((x * 3 + y * 5 + c) % 7) as f32 / 7.0);
        let gt = truth(t);
        writer
            .write_frame(FrameData {
                name: &format!("f{t}"),
                pose: Pose::identity(),
                rgb: &rgb,
                depth: &gt,
                gt: Some(&gt),
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    std::fs::create_dir_all(root.join("pred/depth")).unwrap();
    for t in 0..3 {
        write_npy(
            root.join(format!("pred/depth/f{t}.npy")),
            &truth(t).map(|&g| g + 0.1),
        )
        .unwrap();
    }
}

#[test]
fn a_folder_or_its_depth_subfolder_is_scored() {
    let dir = tempfile::tempdir().unwrap();
    fixture(dir.path());
    for folder in [dir.path().join("pred"), dir.path().join("pred/depth")] {
        let source =
            SequenceFrames::open(&dir.path().join("seq"), Prediction::Folder(folder)).unwrap();
        let report = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap();
        assert!((report.rms - 0.1).abs() < 1e-5, "{report:?}");
        assert_eq!(report.flow_source, "estimated (TV-L1)");
    }
    let input = SequenceFrames::open(&dir.path().join("seq"), Prediction::Input).unwrap();
    assert_eq!(
        evaluate(&input, &EvalOptions::default(), &mut |_, _| {})
            .unwrap()
            .rms,
        0.0
    );
}

#[test]
fn missing_and_misshapen_frames_name_the_culprit() {
    let dir = tempfile::tempdir().unwrap();
    fixture(dir.path());
    let seq = dir.path().join("seq");
    std::fs::remove_file(dir.path().join("pred/depth/f1.npy")).unwrap();
    let source = SequenceFrames::open(&seq, Prediction::Folder(dir.path().join("pred"))).unwrap();
    let error = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(
        matches!(&error, EvalError::MissingPrediction { frame, .. } if frame == "f1"),
        "{error}"
    );
    assert!(error.to_string().contains("f1.npy"));

    write_npy(
        dir.path().join("pred/depth/f1.npy"),
        &Image::filled(W + 1, H, 1, 1.0f32),
    )
    .unwrap();
    let error = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap_err();
    let message = error.to_string();
    assert!(
        message.contains("f1.npy") && message.contains("25x16"),
        "{message}"
    );

    // A file whose name merely contains another extension is no prediction of frame f1.
    std::fs::remove_file(dir.path().join("pred/depth/f1.npy")).unwrap();
    write_npy(dir.path().join("pred/depth/f1.exr.npy"), &truth(1)).unwrap();
    let error = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(
        matches!(&error, EvalError::MissingPrediction { frame, .. } if frame == "f1"),
        "{error}"
    );

    let missing =
        SequenceFrames::open(&seq, Prediction::Folder(dir.path().join("nowhere"))).unwrap_err();
    assert!(missing.to_string().contains("nowhere"), "{missing}");
}

/// What `tcod infer --save exr,npy,png16` writes: every frame in three formats.
fn write_all_formats(depth_dir: &Path, frames: std::ops::Range<usize>) {
    for t in frames {
        let predicted = truth(t).map(|&g| g + 0.1);
        for format in DepthFormat::ALL {
            let path = depth_dir.join(format!("f{t}.{}", format.extension()));
            format.write(&path, &predicted).unwrap();
        }
    }
}

#[test]
fn a_folder_of_several_formats_is_scored_in_the_most_precise() {
    let dir = tempfile::tempdir().unwrap();
    fixture(dir.path());
    let seq = dir.path().join("seq");
    let npy_only = SequenceFrames::open(&seq, Prediction::Folder(dir.path().join("pred"))).unwrap();
    let expected = evaluate(&npy_only, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(npy_only.scored_format().unwrap().ignored, vec![]);
    assert!(!npy_only.describe().contains("left unread"));

    let depth_dir = dir.path().join("all/depth");
    std::fs::create_dir_all(&depth_dir).unwrap();
    write_all_formats(&depth_dir, 0..3);
    let all = SequenceFrames::open(&seq, Prediction::Folder(dir.path().join("all"))).unwrap();
    let format = all.scored_format().unwrap();
    assert_eq!(format.scored, DepthFormat::Npy);
    assert_eq!(format.ignored, vec![DepthFormat::Exr, DepthFormat::Png16]);
    assert!(
        all.describe().ends_with("(npy; exr, png left unread)"),
        "{}",
        all.describe()
    );
    let report = evaluate(&all, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(format!("{report:?}"), format!("{expected:?}"));

    // Without the npy files the exr ones are read, bit for bit the same float32 values.
    for t in 0..3 {
        std::fs::remove_file(depth_dir.join(format!("f{t}.npy"))).unwrap();
    }
    let exr = SequenceFrames::open(&seq, Prediction::Folder(dir.path().join("all"))).unwrap();
    assert_eq!(exr.scored_format().unwrap().scored, DepthFormat::Exr);
    let report = evaluate(&exr, &EvalOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(format!("{report:?}"), format!("{expected:?}"));

    // A later frame lacking the first frame's format is missing, not read at another precision.
    std::fs::remove_file(depth_dir.join("f2.exr")).unwrap();
    let error = evaluate(&exr, &EvalOptions::default(), &mut |_, _| {}).unwrap_err();
    let message = error.to_string();
    assert!(
        matches!(&error, EvalError::MissingPrediction { frame, .. } if frame == "f2")
            && message.contains("f2.exr")
            && message.contains("first frame f0"),
        "{message}"
    );
}
