//! MPI Sintel, the depth/flow training set (docs/method.md §4), read from the data set's root:
//!
//! ```text
//! ROOT/training/{clean,final}/SCENE/frame_NNNN.png     colour, 1024×436, from 0001
//! ROOT/training/depth/SCENE/frame_NNNN.dpt             z-depth, metres
//! ROOT/training/camdata_left/SCENE/frame_NNNN.cam      intrinsics M and extrinsic N, x = M·N·X
//! ROOT/training/flow/SCENE/frame_NNNN.flo              forward flow (none for the last frame)
//! ```
//! `N` is world-to-camera in OpenCV axes already, so poses pass through unchanged. Only the left
//! camera has depth and camera files in this set; the right camera is refused. A scene whose
//! intrinsics change between frames is refused too (a native sequence has one camera).

use super::{
    check_size, missing_file, require_dir, require_file, DatasetFrame, DatasetReader,
    DatasetSummary, ReaderFrame, ReaderHeader,
};
use crate::error::DataError;
use crate::formats::flo::read_flo;
use crate::formats::rgb::{image_dimensions, read_rgb8};
use crate::formats::sintel::{read_cam, read_dpt};
use std::path::{Path, PathBuf};
use tcod_geometry::Intrinsics;

/// Rendering pass of the colour images (Sintel and FlyingThings3D).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pass {
    /// Without motion blur, defocus or atmospheric effects (`clean`).
    Clean,
    /// With motion blur, defocus and atmospheric effects (`final`).
    #[default]
    Final,
}

impl Pass {
    /// The pass of its name, `clean` or `final`.
    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "clean" => Ok(Self::Clean),
            "final" => Ok(Self::Final),
            other => Err(format!("unknown pass {other:?}: choose clean or final")),
        }
    }

    /// The pass's name, `clean` or `final` (its folder in Sintel).
    pub fn name(self) -> &'static str {
        match self {
            Self::Clean => "clean",
            Self::Final => "final",
        }
    }
}

/// Left or right camera of a stereo data set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Camera {
    /// The left camera.
    #[default]
    Left,
    /// The right camera.
    Right,
}

impl Camera {
    /// The camera of its name, `left` or `right`.
    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "left" => Ok(Self::Left),
            "right" => Ok(Self::Right),
            other => Err(format!("unknown camera {other:?}: choose left or right")),
        }
    }

    /// The camera's name, `left` or `right`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Left => "left",
            Self::Right => "right",
        }
    }
}

/// How intrinsics of two frames may differ and still count as one camera.
const INTRINSICS_TOLERANCE: f64 = 1e-6;

/// Where one frame's data lies.
#[derive(Clone, Debug)]
pub struct Files {
    rgb: PathBuf,
    depth: PathBuf,
    flow: Option<PathBuf>,
}

/// One opened Sintel scene.
#[derive(Clone, Debug)]
pub struct Sintel {
    header: ReaderHeader<Files>,
}

/// `ROOT/training`, or `ROOT` itself when it is the training folder.
fn training_dir(root: &Path) -> PathBuf {
    let nested = root.join("training");
    if nested.is_dir() {
        nested
    } else {
        root.to_path_buf()
    }
}

/// The scene names of the training set (folders of `training/<pass>/`), sorted.
pub fn list_scenes(root: &Path, pass: Pass) -> Result<Vec<String>, DataError> {
    let dir = training_dir(root).join(pass.name());
    require_dir(&dir, "Sintel pass")?;
    let mut scenes: Vec<String> = std::fs::read_dir(&dir)
        .map_err(|e| DataError::io(&dir, e))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .collect();
    scenes.sort();
    Ok(scenes)
}

impl Sintel {
    /// Opens scene `scene` (e.g. `alley_1`) of the training set under `root`; left camera only.
    pub fn open(
        root: impl AsRef<Path>,
        scene: &str,
        pass: Pass,
        camera: Camera,
    ) -> Result<Self, DataError> {
        let root = root.as_ref();
        require_dir(root, "Sintel root")?;
        let training = training_dir(root);
        if camera == Camera::Right {
            return Err(DataError::unsupported(
                &training,
                "the Sintel depth training set has depth and camera files for the left camera only; use --camera left",
            ));
        }
        let image_dir = training.join(pass.name()).join(scene);
        let depth_dir = training.join("depth").join(scene);
        let cam_dir = training.join("camdata_left").join(scene);
        let flow_dir = training.join("flow").join(scene);
        require_dir(&image_dir, &format!("Sintel {} images", pass.name()))?;
        require_dir(&depth_dir, "Sintel depth")?;
        require_dir(&cam_dir, "Sintel camdata_left")?;
        let has_flow = flow_dir.is_dir();

        let mut names: Vec<String> = std::fs::read_dir(&image_dir)
            .map_err(|e| DataError::io(&image_dir, e))?
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter(|n| n.starts_with("frame_") && n.ends_with(".png"))
            .map(|n| n.trim_end_matches(".png").to_string())
            .collect();
        names.sort();
        if names.is_empty() {
            return Err(DataError::invalid(&image_dir, "no frame_NNNN.png images"));
        }
        require_consecutive(&image_dir, &names)?;
        let mut frames = Vec::with_capacity(names.len());
        let mut intrinsics: Option<Intrinsics> = None;
        let mut flow_missing = Vec::new();
        let last = names.len() - 1;
        for (i, name) in names.into_iter().enumerate() {
            let rgb = image_dir.join(format!("{name}.png"));
            require_file(&rgb, &format!("the image of frame {name}"))?;
            let depth = depth_dir.join(format!("{name}.dpt"));
            require_file(&depth, &format!("the depth of frame {name}"))?;
            let cam = cam_dir.join(format!("{name}.cam"));
            require_file(&cam, &format!("the camera of frame {name}"))?;
            let (k, pose) = read_cam(&cam)?;
            match intrinsics {
                None => intrinsics = Some(k),
                Some(first) => {
                    let differs = [
                        (first.fx, k.fx),
                        (first.fy, k.fy),
                        (first.cx, k.cx),
                        (first.cy, k.cy),
                    ]
                    .iter()
                    .any(|(a, b)| (a - b).abs() > INTRINSICS_TOLERANCE * a.abs().max(1.0));
                    if differs {
                        return Err(DataError::unsupported(
                            &cam,
                            format!("intrinsics {k:?} differ from the first frame's {first:?}; a tcod sequence has one camera"),
                        ));
                    }
                }
            }
            // Sintel has no flow out of the last frame; a file there would point past the end.
            let flow = (has_flow && i < last).then(|| flow_dir.join(format!("{name}.flo")));
            if let Some(path) = &flow {
                if !path.is_file() {
                    if std::fs::symlink_metadata(path).is_ok() {
                        return Err(missing_file(path, &format!("the flow of frame {name}")));
                    }
                    flow_missing.push(name.clone());
                }
            }
            frames.push(ReaderFrame {
                files: Files { rgb, depth, flow },
                name,
                pose,
            });
        }
        if !flow_missing.is_empty() {
            return Err(missing_file(
                &flow_dir.join(format!("{}.flo", flow_missing[0])),
                &format!(
                    "the flow of {} frame(s) ({})",
                    flow_missing.len(),
                    flow_missing.join(", ")
                ),
            ));
        }
        let size = image_dimensions(&frames[0].files.rgb)?;
        let mut warnings = Vec::new();
        if !has_flow {
            warnings.push(format!("no flow folder {}", flow_dir.display()));
        }
        let summary = DatasetSummary {
            description: format!(
                "MPI Sintel {scene} ({} pass, left camera) in {}",
                pass.name(),
                training.display()
            ),
            frames: frames.len(),
            width: size.0,
            height: size.1,
            has_gt: true,
            has_depth: false,
            has_flow,
            notes: vec!["poses: the .cam extrinsic N, world-to-camera in OpenCV axes".into()],
            warnings,
            dropped: Vec::new(),
        };
        Ok(Self {
            header: ReaderHeader {
                summary,
                size,
                intrinsics: intrinsics.expect("at least one frame"),
                frames,
            },
        })
    }
}

/// Fails naming the first absent image unless the frames `frame_NNNN` run without a gap:
/// Sintel publishes every frame of a scene, and a frame left out would silently pair the flow
/// of its predecessor (which points into it) with its successor.
fn require_consecutive(image_dir: &Path, names: &[String]) -> Result<(), DataError> {
    let number = |name: &str| {
        name.strip_prefix("frame_")
            .and_then(|n| n.parse::<u64>().ok())
    };
    for pair in names.windows(2) {
        let (Some(a), Some(b)) = (number(&pair[0]), number(&pair[1])) else {
            let odd = if number(&pair[0]).is_none() {
                &pair[0]
            } else {
                &pair[1]
            };
            return Err(DataError::invalid(
                image_dir.join(format!("{odd}.png")),
                "is not named frame_NNNN.png with a frame number",
            ));
        };
        if b != a + 1 {
            let width = pair[0].len() - "frame_".len();
            return Err(missing_file(
                &image_dir.join(format!("frame_{:0width$}.png", a + 1)),
                &format!(
                    "the image of frame {} (between {} and {})",
                    a + 1,
                    pair[0],
                    pair[1]
                ),
            ));
        }
    }
    Ok(())
}

impl DatasetReader for Sintel {
    type Files = Files;

    fn header(&self) -> &ReaderHeader<Files> {
        &self.header
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let frame = &self.header.frames[index];
        let flow = frame
            .files
            .flow
            .as_ref()
            .map(|p| check_size(p, read_flo(p)?, self.header.size))
            .transpose()?;
        Ok(DatasetFrame {
            rgb: check_size(
                &frame.files.rgb,
                read_rgb8(&frame.files.rgb)?,
                self.header.size,
            )?,
            gt: Some(check_size(
                &frame.files.depth,
                read_dpt(&frame.files.depth)?,
                self.header.size,
            )?),
            depth: None,
            flow,
        })
    }
}
