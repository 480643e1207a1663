//! `tcod convert --from colmap` of text models written as COLMAP's own tools and people write
//! them: without the (empty) POINTS2D line of each image, with comments and blank lines
//! between images, or in COLMAP's two-line form. Every image is a frame of the written sequence,
//! in name order and at its pose; a reader that paired lines would keep half of them. A scene
//! missing a frame's depth or image, or a model file, is an error naming it.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::OnceLock;

use serde_json::Value;
use tcod_e2e::{path_str, synth_sequence, tcod};

/// Frames of the scene: even, so that a reader pairing lines keeps a whole half of them.
const FRAMES: usize = 6;

/// A synthetic native sequence the COLMAP scenes are made from, made once.
fn source() -> &'static Path {
    static FIXTURE: OnceLock<(tempfile::TempDir, std::path::PathBuf)> = OnceLock::new();
    &FIXTURE
        .get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let sequence = synth_sequence(dir.path(), FRAMES, "64x48", 12);
            (dir, sequence)
        })
        .1
}

fn sequence_json(sequence: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(sequence.join("sequence.json")).unwrap()).unwrap()
}

/// The unit quaternion `QW QX QY QZ` of a rotation matrix (Shepperd's method: the largest
/// diagonal term divides, so no branch loses precision).
fn quaternion(r: [[f64; 3]; 3]) -> [f64; 4] {
    let trace = r[0][0] + r[1][1] + r[2][2];
    if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        [
            s / 4.0,
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            s / 4.0,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            s / 4.0,
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            s / 4.0,
        ]
    }
}

/// How each image's entry of `images.txt` is written.
#[derive(Clone, Copy, Debug)]
enum Layout {
    /// COLMAP's: the pose line, then a POINTS2D line (here with two observations).
    TwoLines,
    /// The pose line alone, as some exporters write images without observations.
    NoPoints2d,
    /// Comments and blank lines between images, and an empty POINTS2D line for each.
    CommentsAndBlanks,
}

/// Writes a COLMAP scene of the source sequence under `scene`: images/, depth/, gt/ and a
/// text model in sparse/0 whose images.txt is in `layout`, image ids out of name order.
fn write_scene(scene: &Path, layout: Layout) {
    let meta = sequence_json(source());
    for folder in ["images", "depth", "gt", "sparse/0"] {
        std::fs::create_dir_all(scene.join(folder)).unwrap();
    }
    let k = &meta["intrinsics"];
    let (fx, fy) = (k["fx"].as_f64().unwrap(), k["fy"].as_f64().unwrap());
    // COLMAP's principal point puts the top-left pixel's centre at (0.5, 0.5).
    let (cx, cy) = (
        k["cx"].as_f64().unwrap() + 0.5,
        k["cy"].as_f64().unwrap() + 0.5,
    );
    std::fs::write(
        scene.join("sparse/0/cameras.txt"),
        format!(
            "# Camera list with one line of data per camera:\n1 PINHOLE {} {} {fx:.17e} {fy:.17e} {cx:.17e} {cy:.17e}\n",
            meta["width"], meta["height"]
        ),
    )
    .unwrap();
    let mut images = String::from(
        "# Image list with two lines of data per image:\n\
         #   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n\
         #   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    for (i, frame) in meta["frames"].as_array().unwrap().iter().enumerate() {
        let name = frame["name"].as_str().unwrap();
        for (from, to) in [
            (format!("rgb/{name}.png"), format!("images/{name}.png")),
            (format!("depth/{name}.npy"), format!("depth/{name}.npy")),
            (format!("gt/{name}.npy"), format!("gt/{name}.npy")),
        ] {
            std::fs::copy(source().join(from), scene.join(to)).unwrap();
        }
        let m: Vec<f64> = frame["world_to_camera"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let rotation = [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]];
        let values: Vec<String> = quaternion(rotation)
            .into_iter()
            .chain([m[3], m[7], m[11]])
            .map(|v| format!("{v:.17e}"))
            .collect();
        let id = (FRAMES - i) * 7;
        if let Layout::CommentsAndBlanks = layout {
            writeln!(images, "\n# image {name}\n").unwrap();
        }
        writeln!(images, "{id} {} 1 {name}.png", values.join(" ")).unwrap();
        match layout {
            Layout::TwoLines => writeln!(images, "10.5 20.5 -1 30.0 40.0 -1").unwrap(),
            Layout::CommentsAndBlanks => writeln!(images).unwrap(),
            Layout::NoPoints2d => {}
        }
    }
    std::fs::write(scene.join("sparse/0/images.txt"), images).unwrap();
}

/// Converts the scene of `layout` and checks the written sequence: every frame, in name
/// order, each at the source's pose.
fn converted_in_full(layout: Layout) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    let (scene, out) = (dir.path().join("scene"), dir.path().join("out"));
    write_scene(&scene, layout);
    let output = tcod(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&scene),
        "--no-scale-alignment",
        "--out",
        path_str(&out),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if output.status.code() != Some(0) {
        return Err(format!("exit {:?}: {stderr}", output.status.code()));
    }
    let written = sequence_json(&out);
    let expected = sequence_json(source());
    let frames = written["frames"].as_array().unwrap();
    if frames.len() != FRAMES {
        return Err(format!("{} of {FRAMES} frames written", frames.len()));
    }
    for (frame, truth) in frames.iter().zip(expected["frames"].as_array().unwrap()) {
        if frame["name"] != truth["name"] {
            return Err(format!(
                "frame {} where {} was",
                frame["name"], truth["name"]
            ));
        }
        let pose = |f: &Value| -> Vec<f64> {
            let values = f["world_to_camera"].as_array().unwrap();
            values.iter().map(|v| v.as_f64().unwrap()).collect()
        };
        let worst = pose(frame)
            .iter()
            .zip(pose(truth))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if worst > 1e-9 {
            return Err(format!("frame {}: pose off by {worst:e}", frame["name"]));
        }
    }
    let depth_files = std::fs::read_dir(out.join("depth")).unwrap().count();
    if depth_files != FRAMES {
        return Err(format!("{depth_files} depth files for {FRAMES} frames"));
    }
    Ok(())
}

#[test]
fn every_image_of_a_text_model_is_a_frame_however_images_txt_is_laid_out() {
    let failures: Vec<String> = [
        Layout::TwoLines,
        Layout::NoPoints2d,
        Layout::CommentsAndBlanks,
    ]
    .into_iter()
    .filter_map(|layout| {
        converted_in_full(layout)
            .err()
            .map(|e| format!("{layout:?}: {e}"))
    })
    .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Converts a COLMAP scene with one file taken away (`break_it`: a frame's depth or image, or
/// a model file): an error naming it, not a shorter sequence, and nothing written.
fn broken_scene_is_refused(break_it: &str) -> Result<(), String> {
    let dir = tempfile::tempdir().unwrap();
    let (scene, out) = (dir.path().join("scene"), dir.path().join("out"));
    write_scene(&scene, Layout::NoPoints2d);
    let name = sequence_json(source())["frames"][2]["name"]
        .as_str()
        .unwrap()
        .to_string();
    let culprit = match break_it {
        "depth" => scene.join(format!("depth/{name}.npy")),
        "image" => scene.join(format!("images/{name}.png")),
        "images.txt" => scene.join("sparse/0/images.txt"),
        "cameras.txt" => scene.join("sparse/0/cameras.txt"),
        other => unreachable!("no case {other}"),
    };
    std::fs::remove_file(&culprit).unwrap();
    let output = tcod(&[
        "convert",
        "--from",
        "colmap",
        "--input",
        path_str(&scene),
        "--out",
        path_str(&out),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    if output.status.code() != Some(1) || stderr.contains("panicked") {
        return Err(format!("exit {:?}: {stderr}", output.status.code()));
    }
    // A depth map may have any of several extensions, so its folder and frame name it.
    let names: Vec<String> = match break_it {
        "depth" => vec![path_str(&scene.join("depth")).into(), name],
        _ => vec![culprit.file_name().unwrap().to_string_lossy().into_owned()],
    };
    if !names.iter().all(|n| stderr.contains(n.as_str())) {
        return Err(format!("does not name {names:?}: {stderr}"));
    }
    if out.exists() {
        return Err("a sequence was written".into());
    }
    Ok(())
}

#[test]
fn a_scene_missing_a_frames_file_or_a_model_file_is_an_error_naming_it() {
    let failures: Vec<String> = ["depth", "image", "images.txt", "cameras.txt"]
        .into_iter()
        .filter_map(|what| {
            broken_scene_is_refused(what)
                .err()
                .map(|e| format!("{what}: {e}"))
        })
        .collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
