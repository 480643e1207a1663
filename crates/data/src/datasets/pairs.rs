//! Rectified stereo pairs of the data sets, for a stereo matcher: each frame's left and right
//! image file, with the focal length (pixels) and baseline that turn disparity into z-depth.
//!
//! ```text
//! Sintel (stereo layout)  ROOT/training/{clean,final}_left/SCENE/frame_NNNN.png   (or {clean,final}/,
//!                                                                  the depth set's left images)
//!                         ROOT/training/{clean,final}_right/SCENE/frame_NNNN.png
//!                         ROOT/training/camdata_left/SCENE/frame_NNNN.cam        (the focal length)
//!                         baseline 10 cm
//! FlyingThings3D          ROOT/frames_{clean,final}pass/SPLIT/L/NNNN/{left,right}/FFFF.png
//!                         f = 1050 px (or the given focal), baseline 1 scene unit
//! native (Blender renders, tcod synth --stereo)
//!                         LEFT/ and RIGHT/ sequences; the baseline is the right camera's
//!                         centre along the left camera's x axis
//! ```
//! Frame names are those the data set's own reader gives, so a matcher's output folder serves
//! as `--estimated` for the same scene.

use super::require_dir;
use super::sintel::Pass;
use crate::error::DataError;
use crate::formats::sintel::read_cam;
use crate::sequence::Sequence;
use std::path::{Path, PathBuf};

/// Sintel's stereo baseline, metres.
pub const SINTEL_BASELINE: f64 = 0.1;

/// One frame's two images.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoFrame {
    /// The frame's name, as the data set's own reader gives it.
    pub name: String,
    /// The left image file.
    pub left: PathBuf,
    /// The right image file, rectified with the left.
    pub right: PathBuf,
}

/// The pairs of one scene.
#[derive(Clone, Debug, PartialEq)]
pub struct StereoPairs {
    /// The frames, in order.
    pub frames: Vec<StereoFrame>,
    /// Horizontal focal length, pixels.
    pub focal: f64,
    /// Distance between the cameras, in the unit of the data set's depth.
    pub baseline: f64,
    /// What was read, for the user.
    pub description: String,
}

/// The frames `<name>.png` of `left_dir` (sorted), each with its namesake in `right_dir`.
fn pair_folder(
    left_dir: &Path,
    right_dir: &Path,
    prefix: &str,
) -> Result<Vec<StereoFrame>, DataError> {
    let mut names: Vec<String> = std::fs::read_dir(left_dir)
        .map_err(|e| DataError::io(left_dir, e))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .filter(|n| n.starts_with(prefix) && n.ends_with(".png"))
        .map(|n| n.trim_end_matches(".png").to_string())
        .collect();
    names.sort();
    if names.is_empty() {
        return Err(DataError::invalid(
            left_dir,
            format!("no {prefix}*.png images"),
        ));
    }
    names
        .into_iter()
        .map(|name| {
            let left = left_dir.join(format!("{name}.png"));
            let right = right_dir.join(format!("{name}.png"));
            if !right.is_file() {
                return Err(DataError::invalid(
                    &right,
                    format!(
                        "the right image of frame {name} is missing (left: {})",
                        left.display()
                    ),
                ));
            }
            Ok(StereoFrame { name, left, right })
        })
        .collect()
}

/// The stereo pairs of a Sintel scene.
pub fn sintel_pairs(root: &Path, scene: &str, pass: Pass) -> Result<StereoPairs, DataError> {
    require_dir(root, "Sintel root")?;
    let nested = root.join("training");
    let training = if nested.is_dir() {
        nested
    } else {
        root.to_path_buf()
    };
    let stereo_left = training.join(format!("{}_left", pass.name())).join(scene);
    let left_dir = if stereo_left.is_dir() {
        stereo_left
    } else {
        training.join(pass.name()).join(scene)
    };
    let right_dir = training.join(format!("{}_right", pass.name())).join(scene);
    require_dir(&left_dir, &format!("Sintel {}_left images", pass.name()))?;
    require_dir(
        &right_dir,
        &format!("Sintel {}_right images (the stereo layout)", pass.name()),
    )?;
    let frames = pair_folder(&left_dir, &right_dir, "frame_")?;
    let cam = training
        .join("camdata_left")
        .join(scene)
        .join(format!("{}.cam", frames[0].name));
    if !cam.is_file() {
        return Err(super::missing_file(
            &cam,
            "the left camera of the first frame (its focal length)",
        ));
    }
    let (intrinsics, _) = read_cam(&cam)?;
    Ok(StereoPairs {
        description: format!(
            "MPI Sintel {scene} stereo ({} pass): {} pairs from {} and {}, baseline {SINTEL_BASELINE} m",
            pass.name(),
            frames.len(),
            left_dir.display(),
            right_dir.display()
        ),
        frames,
        focal: intrinsics.fx,
        baseline: SINTEL_BASELINE,
    })
}

/// The stereo pairs of a FlyingThings3D scene (`TRAIN/A/0000`) with focal length `focal`.
pub fn flyingthings3d_pairs(
    root: &Path,
    scene: &str,
    pass: Pass,
    focal: f64,
) -> Result<StereoPairs, DataError> {
    require_dir(root, "FlyingThings3D root")?;
    let scene_dir: PathBuf = scene.split('/').filter(|p| !p.is_empty()).collect();
    let frames_dir = root
        .join(format!("frames_{}pass", pass.name()))
        .join(&scene_dir);
    let (left_dir, right_dir) = (frames_dir.join("left"), frames_dir.join("right"));
    require_dir(&left_dir, "FlyingThings3D left images")?;
    require_dir(&right_dir, "FlyingThings3D right images")?;
    let frames = pair_folder(&left_dir, &right_dir, "")?;
    Ok(StereoPairs {
        description: format!(
            "FlyingThings3D {scene} stereo ({} pass): {} pairs, f = {focal} px, baseline {} unit",
            pass.name(),
            frames.len(),
            super::flyingthings3d::BASELINE
        ),
        frames,
        focal,
        baseline: super::flyingthings3d::BASELINE,
    })
}

/// The pairs of two native sequences of one rig (a Blender render's `left/` and `right/`,
/// tcod synth's `<name>` and `<name>_right`). The baseline is the right camera's centre along
/// the left camera's x axis in the first frame; whether the pair is rectified is the matcher's
/// check to make.
pub fn native_pairs(left: &Path, right: &Path) -> Result<StereoPairs, DataError> {
    let left_sequence = Sequence::open(left)?;
    let right_sequence = Sequence::open(right)?;
    if left_sequence.size() != right_sequence.size()
        || left_sequence.frame_count() != right_sequence.frame_count()
    {
        return Err(DataError::invalid(
            right,
            format!(
                "{} frames of {}x{}, but the left sequence {} has {} of {}x{}",
                right_sequence.frame_count(),
                right_sequence.width(),
                right_sequence.height(),
                left.display(),
                left_sequence.frame_count(),
                left_sequence.width(),
                left_sequence.height()
            ),
        ));
    }
    let frames = (0..left_sequence.frame_count())
        .map(|i| {
            let name = left_sequence.frame_name(i).to_string();
            if right_sequence.frame_name(i) != name {
                return Err(DataError::invalid(
                    right,
                    format!(
                        "frame {i} is {:?} but the left sequence's is {name:?}",
                        right_sequence.frame_name(i)
                    ),
                ));
            }
            Ok(StereoFrame {
                name,
                left: left_sequence.rgb_path(i),
                right: right_sequence.rgb_path(i),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let offset = left_sequence
        .pose(0)
        .world_to_camera_point(&right_sequence.pose(0).centre());
    Ok(StereoPairs {
        description: format!(
            "native stereo sequences {} and {}: {} pairs",
            left.display(),
            right.display(),
            frames.len()
        ),
        frames,
        focal: left_sequence.intrinsics().fx,
        baseline: offset.x,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::rgb::write_rgb8;
    use crate::formats::sintel::write_cam;
    use tcod_geometry::{Image, Intrinsics, Pose};

    fn image(shade: u8) -> Image<u8> {
        Image::filled(8, 6, 3, shade)
    }

    #[test]
    fn sintel_stereo_layout_reads_as_pairs() {
        let root = tempfile::tempdir().unwrap();
        let training = root.path().join("training");
        for side in ["final_left", "final_right"] {
            let dir = training.join(side).join("alley_1");
            std::fs::create_dir_all(&dir).unwrap();
            for n in [1, 2] {
                write_rgb8(dir.join(format!("frame_{n:04}.png")), &image(n as u8)).unwrap();
            }
        }
        let cams = training.join("camdata_left").join("alley_1");
        std::fs::create_dir_all(&cams).unwrap();
        let intrinsics = Intrinsics::new(688.0, 688.0, 3.5, 2.5).unwrap();
        write_cam(cams.join("frame_0001.cam"), &intrinsics, &Pose::identity()).unwrap();
        let pairs = sintel_pairs(root.path(), "alley_1", Pass::Final).unwrap();
        assert_eq!(pairs.frames.len(), 2);
        assert_eq!(pairs.frames[1].name, "frame_0002");
        assert!(pairs.frames[1]
            .right
            .ends_with("final_right/alley_1/frame_0002.png"));
        assert_eq!((pairs.focal, pairs.baseline), (688.0, 0.1));
        // The clean pass has no right images in this fixture: named in the error.
        let error = sintel_pairs(root.path(), "alley_1", Pass::Clean).unwrap_err();
        assert!(error.to_string().contains("clean"), "{error}");
    }

    #[test]
    fn flyingthings3d_right_camera_reads_as_pairs_and_a_missing_twin_is_named() {
        let root = tempfile::tempdir().unwrap();
        let scene = root.path().join("frames_cleanpass/TRAIN/A/0000");
        for side in ["left", "right"] {
            std::fs::create_dir_all(scene.join(side)).unwrap();
            for n in [6, 7] {
                write_rgb8(scene.join(side).join(format!("{n:04}.png")), &image(9)).unwrap();
            }
        }
        let pairs = flyingthings3d_pairs(root.path(), "TRAIN/A/0000", Pass::Clean, 1050.0).unwrap();
        let names: Vec<&str> = pairs.frames.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["0006", "0007"]);
        assert_eq!((pairs.focal, pairs.baseline), (1050.0, 1.0));
        std::fs::remove_file(scene.join("right/0007.png")).unwrap();
        let error =
            flyingthings3d_pairs(root.path(), "TRAIN/A/0000", Pass::Clean, 1050.0).unwrap_err();
        assert!(error.to_string().contains("0007"), "{error}");
    }
}
