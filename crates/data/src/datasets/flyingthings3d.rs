//! FlyingThings3D of the Scene Flow data sets (docs/method.md §4), read from the data set's root:
//!
//! ```text
//! ROOT/frames_{cleanpass,finalpass}/{TRAIN,TEST}/{A,B,C}/NNNN/{left,right}/FFFF.png   960×540
//! ROOT/disparity/{TRAIN,TEST}/{A,B,C}/NNNN/{left,right}/FFFF.pfm
//! ROOT/camera_data/{TRAIN,TEST}/{A,B,C}/NNNN/camera_data.txt
//! ROOT/optical_flow/{TRAIN,TEST}/{A,B,C}/NNNN/into_future/{left,right}/OpticalFlowIntoFuture_FFFF_{L,R}.pfm
//! ```
//! A scene is named `TRAIN/A/0000`. Depth is `f·B/disparity` with f = 1050 px (35 mm lens) and
//! B = 1.0; the principal point is (479.5, 269.5). `camera_data.txt` holds blocks `Frame N`,
//! `L` + 16 numbers, `R` + 16 numbers (4×4 row-major).
//!
//! **Pose convention.** The file says neither whether the matrices map world to camera or
//! camera to world, nor the camera axes. Unless told, the reader decides by reprojection
//! consistency: the ground-truth depth of the first frames is reprojected between them under
//! each of the four readings (world-to-camera or camera-to-world × Blender or OpenCV axes), and
//! the most consistent one replaces the data set's own reading ([`DATA_SET_CONVENTION`]) only when
//! its error is more than 1.5 times lower ([`CLEAR_RATIO`]), beyond what the test can tell apart;
//! otherwise the data's convention is kept, with a warning naming the alternative. The summary
//! gives every score, and warns when no reading is clearly best.

use super::consistency::{choose, leading_pairs, CLEAR_RATIO};
use super::sintel::{Camera, Pass};
use super::{
    check_size, require_dir, require_file, DatasetFrame, DatasetReader, DatasetSummary,
    ReaderFrame, ReaderHeader,
};
use crate::error::DataError;
use crate::formats::pfm::read_pfm;
use crate::formats::rgb::read_rgb8;
use nalgebra::Matrix4;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use tcod_geometry::camera::{
    pose_from_opengl_camera_to_world, pose_from_opengl_world_to_camera, CameraError,
};
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// The focal length of the 35 mm lens, pixels.
pub const FOCAL_35MM: f64 = 1050.0;
/// The stereo baseline, scene units.
pub const BASELINE: f64 = 1.0;
/// The image size of the data set (the reader takes the size of the first image, and the
/// principal point at its centre, so crops of the layout read too).
pub const SIZE: (usize, usize) = (960, 540);
/// The convention the data set's matrices are published in (Blender's `matrix_world`): kept
/// unless the depth shows another reading clearly more consistent.
pub const DATA_SET_CONVENTION: PoseConvention = PoseConvention::CameraToWorldBlender;
/// Frames whose depth decides the pose convention.
const CONVENTION_FRAMES: usize = 4;

/// How the 4×4 matrices of `camera_data.txt` are meant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseConvention {
    /// Camera-to-world, Blender camera axes (y up, z backward): Blender's `matrix_world`.
    CameraToWorldBlender,
    /// World-to-camera, Blender camera axes (y up, z backward).
    WorldToCameraBlender,
    /// Camera-to-world, OpenCV camera axes.
    CameraToWorldOpenCv,
    /// World-to-camera, OpenCV camera axes (tcod's own).
    WorldToCameraOpenCv,
}

impl PoseConvention {
    /// Every convention, in the order they are scored.
    pub const ALL: [PoseConvention; 4] = [
        Self::CameraToWorldBlender,
        Self::WorldToCameraBlender,
        Self::CameraToWorldOpenCv,
        Self::WorldToCameraOpenCv,
    ];

    /// The convention in words, for the summary.
    pub fn describe(self) -> &'static str {
        match self {
            Self::CameraToWorldBlender => "camera-to-world, Blender axes",
            Self::WorldToCameraBlender => "world-to-camera, Blender axes",
            Self::CameraToWorldOpenCv => "camera-to-world, OpenCV axes",
            Self::WorldToCameraOpenCv => "world-to-camera, OpenCV axes",
        }
    }

    /// Our pose (world-to-camera, OpenCV axes) of a stored matrix.
    pub fn pose(self, m: Matrix4<f64>) -> Result<Pose, CameraError> {
        match self {
            Self::CameraToWorldBlender => pose_from_opengl_camera_to_world(m),
            Self::WorldToCameraBlender => pose_from_opengl_world_to_camera(m),
            Self::CameraToWorldOpenCv => Pose::from_camera_to_world(m),
            Self::WorldToCameraOpenCv => Pose::from_world_to_camera(m),
        }
    }
}

/// How a FlyingThings3D scene is read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlyingThingsOptions {
    /// The render pass: `frames_cleanpass` or `frames_finalpass`.
    pub pass: Pass,
    /// The camera whose frames, disparity and flow are read.
    pub camera: Camera,
    /// Focal length in pixels (1050; 450 for the 15 mm subset of Driving).
    pub focal: f64,
    /// A known pose convention; `None` decides it from the data.
    pub convention: Option<PoseConvention>,
}

impl Default for FlyingThingsOptions {
    fn default() -> Self {
        Self {
            pass: Pass::Clean,
            camera: Camera::Left,
            focal: FOCAL_35MM,
            convention: None,
        }
    }
}

/// The left and right camera matrices of one frame.
pub type StereoMatrices = (Matrix4<f64>, Matrix4<f64>);

/// A `Frame N` block being read: its number and the matrices seen so far.
type OpenBlock = (u32, Option<Matrix4<f64>>, Option<Matrix4<f64>>);

/// The blocks of a `camera_data.txt`: frame number → (left, right) matrices.
pub fn parse_camera_data(path: &Path) -> Result<BTreeMap<u32, StereoMatrices>, DataError> {
    let text = super::text::read_text(path)?;
    let mut frames = BTreeMap::new();
    let mut current: Option<OpenBlock> = None;
    let mut finish = |block: Option<OpenBlock>, line: usize| match block {
        None => Ok(()),
        Some((n, Some(l), Some(r))) => {
            frames.insert(n, (l, r));
            Ok(())
        }
        Some((n, _, _)) => Err(DataError::invalid(
            path,
            format!("line {line}: frame {n} lacks its L or R matrix"),
        )),
    };
    for (i, line) in text.lines().enumerate() {
        let line_number = i + 1;
        let mut tokens = line.split_whitespace();
        match tokens.next() {
            None => continue,
            Some("Frame") => {
                let n = tokens
                    .next()
                    .and_then(|t| t.parse::<u32>().ok())
                    .ok_or_else(|| {
                        DataError::invalid(
                            path,
                            format!("line {line_number}: `Frame` needs a frame number"),
                        )
                    })?;
                finish(current.take(), line_number)?;
                current = Some((n, None, None));
            }
            Some(side @ ("L" | "R")) => {
                let Some(block) = current.as_mut() else {
                    return Err(DataError::invalid(
                        path,
                        format!("line {line_number}: {side} before any `Frame` line"),
                    ));
                };
                let values = tokens
                    .map(|t| super::text::number(path, line_number, t))
                    .collect::<Result<Vec<f64>, _>>()?;
                if values.len() != 16 {
                    return Err(DataError::invalid(
                        path,
                        format!(
                            "line {line_number}: {side} needs 16 numbers, found {}",
                            values.len()
                        ),
                    ));
                }
                let m = Matrix4::from_row_slice(&values);
                if side == "L" {
                    block.1 = Some(m);
                } else {
                    block.2 = Some(m);
                }
            }
            Some(other) => {
                return Err(DataError::invalid(
                    path,
                    format!("line {line_number}: unexpected {other:?}"),
                ));
            }
        }
    }
    finish(current.take(), text.lines().count())?;
    if frames.is_empty() {
        return Err(DataError::invalid(path, "no `Frame` blocks"));
    }
    Ok(frames)
}

/// The scenes (`TRAIN/A/0000`, …) of a split (`TRAIN` or `TEST`), sorted, from the folders of
/// `frames_<pass>pass/<split>/`.
pub fn list_scenes(root: &Path, split: &str, pass: Pass) -> Result<Vec<String>, DataError> {
    let split_dir = root.join(format!("frames_{}pass", pass.name())).join(split);
    require_dir(&split_dir, "FlyingThings3D split")?;
    let mut scenes = Vec::new();
    for letter in ["A", "B", "C"] {
        let dir = split_dir.join(letter);
        if !dir.is_dir() {
            continue;
        }
        let mut numbers: Vec<String> = std::fs::read_dir(&dir)
            .map_err(|e| DataError::io(&dir, e))?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .collect();
        numbers.sort();
        scenes.extend(numbers.into_iter().map(|n| format!("{split}/{letter}/{n}")));
    }
    if scenes.is_empty() {
        return Err(DataError::invalid(
            &split_dir,
            "no scenes under A/, B/ or C/",
        ));
    }
    Ok(scenes)
}

/// Where one frame's data lies.
#[derive(Clone, Debug)]
pub struct Files {
    rgb: PathBuf,
    disparity: PathBuf,
    flow: Option<PathBuf>,
}

/// One opened FlyingThings3D scene and camera.
#[derive(Clone, Debug)]
pub struct FlyingThings3D {
    header: ReaderHeader<Files>,
    focal: f64,
    convention: PoseConvention,
}

impl FlyingThings3D {
    /// Opens scene `TRAIN/A/0000` under `root`.
    pub fn open(
        root: impl AsRef<Path>,
        scene: &str,
        options: FlyingThingsOptions,
    ) -> Result<Self, DataError> {
        let root = root.as_ref();
        require_dir(root, "FlyingThings3D root")?;
        let parts: Vec<&str> = scene.split('/').filter(|p| !p.is_empty()).collect();
        if parts.len() != 3
            || !matches!(parts[0], "TRAIN" | "TEST")
            || !matches!(parts[1], "A" | "B" | "C")
        {
            return Err(DataError::invalid(
                root,
                format!("scene {scene:?} is not of the form TRAIN/A/0000 (split TRAIN or TEST, subset A, B or C)"),
            ));
        }
        if !(options.focal.is_finite() && options.focal > 0.0) {
            return Err(DataError::invalid(
                root,
                format!("focal length {} is not positive", options.focal),
            ));
        }
        let scene_path: PathBuf = parts.iter().collect();
        let side = options.camera.name();
        let letter = if options.camera == Camera::Left {
            "L"
        } else {
            "R"
        };
        let image_dir = root
            .join(format!("frames_{}pass", options.pass.name()))
            .join(&scene_path)
            .join(side);
        let disparity_dir = root.join("disparity").join(&scene_path).join(side);
        let camera_file = root
            .join("camera_data")
            .join(&scene_path)
            .join("camera_data.txt");
        let flow_dir = root
            .join("optical_flow")
            .join(&scene_path)
            .join("into_future")
            .join(side);
        require_dir(
            &image_dir,
            &format!("FlyingThings3D {} pass images", options.pass.name()),
        )?;
        require_dir(&disparity_dir, "FlyingThings3D disparity")?;
        require_file(&camera_file, "the scene's camera data")?;
        let cameras = parse_camera_data(&camera_file)?;
        let has_flow = flow_dir.is_dir();

        let mut frames = Vec::new();
        let mut numbers = Vec::new();
        let mut matrices = Vec::new();
        let mut without_images = Vec::new();
        for (&n, (left, right)) in &cameras {
            let name = format!("{n:04}");
            let rgb = image_dir.join(format!("{name}.png"));
            if std::fs::symlink_metadata(&rgb).is_err() {
                without_images.push(name);
                continue;
            }
            require_file(&rgb, &format!("the image of frame {name}"))?;
            let disparity = disparity_dir.join(format!("{name}.pfm"));
            require_file(&disparity, &format!("the disparity of frame {name}"))?;
            let flow = has_flow
                .then(|| flow_dir.join(format!("OpticalFlowIntoFuture_{name}_{letter}.pfm")))
                .filter(|p| p.is_file());
            numbers.push(n);
            matrices.push(if options.camera == Camera::Left {
                *left
            } else {
                *right
            });
            frames.push(ReaderFrame {
                name,
                pose: Pose::identity(),
                files: Files {
                    rgb,
                    disparity,
                    flow,
                },
            });
        }
        if frames.is_empty() {
            return Err(DataError::invalid(
                &image_dir,
                "no image matches a frame of camera_data.txt",
            ));
        }
        let mut warnings = Vec::new();
        // Scenes of the published set miss frames at times: a known gap, each frame named.
        let mut dropped: Vec<String> = without_images
            .iter()
            .map(|name| {
                format!(
                    "{name} (in camera_data.txt, no image in {})",
                    image_dir.display()
                )
            })
            .collect();
        let listed: std::collections::HashSet<&str> =
            frames.iter().map(|f| f.name.as_str()).collect();
        let mut unlisted: Vec<String> = std::fs::read_dir(&image_dir)
            .map_err(|e| DataError::io(&image_dir, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".png") && !listed.contains(n.trim_end_matches(".png")))
            .collect();
        unlisted.sort();
        dropped.extend(unlisted.iter().map(|n| {
            format!(
                "{} (an image without camera data)",
                n.trim_end_matches(".png")
            )
        }));
        // Flow is kept only when every frame but the last has it and each frame's successor
        // is the next frame of the scene: flow into a frame that was left out must not be
        // paired with the one after it.
        let flows = frames.iter().filter(|f| f.files.flow.is_some()).count();
        let gaps: Vec<String> = numbers
            .windows(2)
            .filter(|w| w[1] != w[0] + 1)
            .map(|w| format!("{:04}→{:04}", w[0], w[1]))
            .collect();
        let flow_complete = frames[..frames.len() - 1]
            .iter()
            .all(|f| f.files.flow.is_some());
        if has_flow && !flow_complete {
            warnings.push(format!(
                "optical flow is incomplete in {} ({flows} files) and is left out",
                flow_dir.display()
            ));
        } else if has_flow && !gaps.is_empty() {
            warnings.push(format!(
                "optical flow is left out: the frames are not consecutive ({}), so a frame's flow would point into one that is not its neighbour",
                gaps.join(", ")
            ));
        }
        let flow_kept = has_flow && flow_complete && gaps.is_empty();
        for frame in &mut frames {
            if !flow_kept {
                frame.files.flow = None;
            }
        }
        if let Some(last) = frames.last_mut() {
            // Its flow points past the end of the sequence.
            last.files.flow = None;
        }
        let size = crate::formats::rgb::image_dimensions(&frames[0].files.rgb)?;
        let (cx, cy) = ((size.0 as f64 - 1.0) / 2.0, (size.1 as f64 - 1.0) / 2.0);
        let intrinsics = Intrinsics::new(options.focal, options.focal, cx, cy)
            .map_err(|e| DataError::invalid(root, e.to_string()))?;
        let summary = DatasetSummary {
            description: format!(
                "FlyingThings3D {scene} ({} pass, {side} camera) in {}",
                options.pass.name(),
                root.display()
            ),
            width: size.0,
            height: size.1,
            has_gt: true,
            has_depth: false,
            has_flow: flow_kept,
            warnings,
            dropped,
            ..DatasetSummary::default()
        };
        let mut reader = Self {
            header: ReaderHeader {
                summary,
                size,
                intrinsics,
                frames,
            },
            focal: options.focal,
            convention: PoseConvention::CameraToWorldBlender,
        };
        reader.header.summary.frames = reader.header.frames.len();
        let convention = match options.convention {
            Some(c) => {
                reader
                    .header
                    .summary
                    .notes
                    .push(format!("poses read as {} (given)", c.describe()));
                c
            }
            None => reader.decide_convention(&camera_file, &matrices)?,
        };
        reader.convention = convention;
        for (frame, m) in reader.header.frames.iter_mut().zip(&matrices) {
            frame.pose = convention.pose(*m).map_err(|e| {
                DataError::invalid(&camera_file, format!("frame {}: {e}", frame.name))
            })?;
        }
        reader.header.summary.notes.push(format!(
            "depth = {} px × {BASELINE} / disparity; principal point ({cx}, {cy})",
            options.focal
        ));
        Ok(reader)
    }

    /// The pose convention in use.
    pub fn convention(&self) -> PoseConvention {
        self.convention
    }

    fn depth_of(&self, index: usize) -> Result<DepthMap, DataError> {
        let path = &self.header.frames[index].files.disparity;
        let disparity = read_pfm(path)?;
        if disparity.channels() != 1 {
            return Err(DataError::unsupported(
                path,
                format!("disparity has one channel, got {}", disparity.channels()),
            ));
        }
        let disparity = check_size(path, disparity, self.header.size)?;
        let fb = self.focal * BASELINE;
        Ok(disparity.map(|&d| {
            let z = (fb / d as f64) as f32;
            if d.is_finite() && d > 0.0 && z.is_finite() {
                z
            } else {
                0.0
            }
        }))
    }

    fn decide_convention(
        &mut self,
        camera_file: &Path,
        matrices: &[Matrix4<f64>],
    ) -> Result<PoseConvention, DataError> {
        let used = self.header.frames.len().min(CONVENTION_FRAMES);
        if used < 2 {
            self.header.summary.warnings.push(
                "one frame only: the pose convention cannot be tested; camera-to-world in Blender axes assumed".into(),
            );
            return Ok(PoseConvention::CameraToWorldBlender);
        }
        let depths = (0..used)
            .map(|i| self.depth_of(i))
            .collect::<Result<Vec<_>, _>>()?;
        let mut candidates = Vec::new();
        for convention in PoseConvention::ALL {
            let poses: Result<Vec<Pose>, _> = matrices[..used]
                .iter()
                .map(|m| convention.pose(*m))
                .collect();
            match poses {
                Ok(poses) => candidates.push((convention, poses)),
                Err(e) => {
                    return Err(DataError::invalid(
                        camera_file,
                        format!("a pose is not rigid: {e}"),
                    ))
                }
            }
        }
        let pairs = leading_pairs(used);
        let Some(choice) = choose(&candidates, &depths, &self.header.intrinsics, &pairs) else {
            self.header.summary.warnings.push(
                "no pose convention reprojects the first frames' depth at all; camera-to-world in Blender axes assumed".into(),
            );
            return Ok(PoseConvention::CameraToWorldBlender);
        };
        let scores: Vec<String> = choice
            .scores
            .iter()
            .map(|(c, e)| {
                format!(
                    "{} {}",
                    c.describe(),
                    e.map_or("n/a".into(), |e| format!("{:.3}%", e * 100.0))
                )
            })
            .collect();
        let own = DATA_SET_CONVENTION;
        let error_of = |c: PoseConvention| {
            choice
                .scores
                .iter()
                .find(|(h, _)| *h == c)
                .and_then(|(_, e)| *e)
        };
        let best = choice.scores[choice.best].0;
        let (best_error, own_error) = (error_of(best), error_of(own));
        let percent = |e: Option<f64>| e.map_or("n/a".into(), |e| format!("{:.3}%", e * 100.0));
        // The data set's own reading is replaced only by one that beats it by more than the
        // noise of the test, i.e. CLEAR_RATIO times lower error.
        let beats_own = match (best_error, own_error) {
            (Some(b), Some(o)) => CLEAR_RATIO * b < o,
            (Some(_), None) => true,
            _ => false,
        };
        let used_convention = if best == own || !beats_own { own } else { best };
        let scored = format!(
            "median reprojection error of the first {used} frames' depth: {}",
            scores.join("; ")
        );
        if used_convention == best && best == own {
            self.header.summary.notes.push(format!(
                "poses read as {}, the data set's own convention, which the depth confirms ({scored})",
                own.describe()
            ));
        } else if used_convention == best {
            self.header.summary.notes.push(format!(
                "poses read as {} instead of the data set's {}: {} against {}, more than {CLEAR_RATIO}x lower, so every pose is re-read ({scored})",
                best.describe(),
                own.describe(),
                percent(best_error),
                percent(own_error)
            ));
        } else {
            self.header.summary.warnings.push(format!(
                "reading the poses as {} would lower the error from {} to {}, not beyond the {CLEAR_RATIO}x the test can tell apart: the data set's own {} is kept (give the convention to choose another; {scored})",
                best.describe(),
                percent(own_error),
                percent(best_error),
                own.describe()
            ));
        }
        if !choice.clear {
            self.header.summary.warnings.push(format!(
                "no pose convention is clearly best (the runner-up is within {CLEAR_RATIO}x of the best); the camera may barely move in the first frames"
            ));
        }
        Ok(used_convention)
    }
}

impl DatasetReader for FlyingThings3D {
    type Files = Files;

    fn header(&self) -> &ReaderHeader<Files> {
        &self.header
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let frame = &self.header.frames[index];
        let flow = match &frame.files.flow {
            Some(path) => {
                let raw = check_size(path, read_pfm(path)?, self.header.size)?;
                if raw.channels() < 2 {
                    return Err(DataError::unsupported(
                        path,
                        "flow needs at least 2 channels",
                    ));
                }
                Some(Image::from_fn(
                    self.header.size.0,
                    self.header.size.1,
                    2,
                    |x, y, c| raw.get(x, y, c),
                ))
            }
            None => None,
        };
        Ok(DatasetFrame {
            rgb: check_size(
                &frame.files.rgb,
                read_rgb8(&frame.files.rgb)?,
                self.header.size,
            )?,
            gt: Some(self.depth_of(index)?),
            depth: None,
            flow,
        })
    }
}
