//! COLMAP sparse models (`cameras.txt` + `images.txt`, or `cameras.bin` + `images.bin`) with
//! depth maps from a folder matched by image name.
//!
//! ```text
//! SCENE/images/NAME.jpg|png         the registered images
//! SCENE/sparse/0/ or SCENE/sparse/ or SCENE/   cameras.{txt,bin}, images.{txt,bin}
//! SCENE/depth/STEM.EXT              the estimated depth of each image (see `estimated`)
//! SCENE/gt/STEM.EXT                 optional ground truth
//! ```
//! Camera models: `SIMPLE_PINHOLE` (f, cx, cy), `PINHOLE` (fx, fy, cx, cy) and `OPENCV`
//! (fx, fy, cx, cy, k1, k2, p1, p2). Distortion is **rejected**, not undistorted: an `OPENCV`
//! camera (or `SIMPLE_RADIAL`/`RADIAL`) is accepted only when its coefficients are all 0;
//! otherwise run `colmap image_undistorter`, which writes PINHOLE cameras and undistorted
//! images (and compute the depth maps on those). COLMAP puts the centre of the top-left pixel at
//! (0.5, 0.5), tcod at (0, 0): the principal point is shifted by −0.5. Poses (quaternion
//! `QW QX QY QZ` and `TX TY TZ`) are world-to-camera in OpenCV axes already. All images must
//! share one camera (one intrinsics and size). Frames are sorted by image name and named by the
//! image's file stem.
//!
//! **Dense workspaces** (`colmap image_undistorter` + `patch_match_stereo`): a folder with
//! `stereo/depth_maps/` is read as one, `WS/dense/{images,sparse,stereo}`, its depth maps
//! `stereo/depth_maps/IMAGE.geometric.bin` (or `.photometric.bin`, [`DenseMaps`]) with IMAGE
//! the image's whole file name, in the dense-array format of
//! [`crate::formats::colmap_array`] and in the model's unit. `ColmapOptions::depth` replaces
//! them. The model's `points3D.{txt,bin}` are read too when present (their tracks checked
//! against the images), for [`Colmap::sparse_points`].
//!
//! **Scale.** A COLMAP model has an arbitrary scale. With [`ColmapOptions::align_scale`] (the
//! default) the factor that makes the depth maps of the first frames most consistent under
//! reprojection (ground truth when given, else the estimated depth) is estimated, with its
//! confidence from the spread of each frame pair's own estimate; the summary says both and what
//! the factor would change. The translations are multiplied by it only when it lowers the error
//! and lies beyond its own noise ([`super::consistency::ScaleEstimate::improves`]); a model already in the depth
//! maps' unit keeps its values.

use super::colmap_binary::{read_file, Binary};
use super::colmap_points::{check_tracks, find_points_file, read_points, ColmapPoint};
use super::consistency::{estimate_translation_scale, leading_pairs, scale_translations};
use super::estimated::{DepthEncoding, EstimatedFolder};
use super::{
    check_size, require_dir, DatasetFrame, DatasetReader, DatasetSummary, ReaderFrame, ReaderHeader,
};
use crate::error::DataError;
use crate::formats::colmap_array::read_colmap_array;
use crate::formats::rgb::{image_dimensions, read_rgb8};
use crate::sequence::check_frame_name;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use tcod_geometry::{is_valid_depth, DepthMap, Intrinsics, Pose};

/// Frames whose depth decides the scale.
const SCALE_FRAMES: usize = 6;
/// |coefficient| below which a distortion counts as none.
const NO_DISTORTION: f64 = 1e-12;

/// A camera of `cameras.txt`/`.bin`.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapCamera {
    /// `CAMERA_ID`.
    pub id: u32,
    /// `MODEL`, e.g. `PINHOLE`.
    pub model: String,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// `PARAMS[]`, in the model's order (COLMAP's pixel convention).
    pub params: Vec<f64>,
}

/// An image of `images.txt`/`.bin`.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapImage {
    /// `IMAGE_ID`.
    pub id: u32,
    /// `QW QX QY QZ`.
    pub quaternion: [f64; 4],
    /// `TX TY TZ`, world-to-camera, the model's unit.
    pub translation: [f64; 3],
    /// `CAMERA_ID` of the image's camera.
    pub camera_id: u32,
    /// `NAME`, the image's file name relative to the images folder.
    pub name: String,
}

/// A parsed sparse model.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapModel {
    /// The cameras, by id.
    pub cameras: BTreeMap<u32, ColmapCamera>,
    /// The images, in the file's order.
    pub images: Vec<ColmapImage>,
}

/// The number of parameters of each model COLMAP writes, by model id.
const MODELS: [(&str, usize); 11] = [
    ("SIMPLE_PINHOLE", 3),
    ("PINHOLE", 4),
    ("SIMPLE_RADIAL", 4),
    ("RADIAL", 5),
    ("OPENCV", 8),
    ("OPENCV_FISHEYE", 8),
    ("FULL_OPENCV", 12),
    ("FOV", 5),
    ("SIMPLE_RADIAL_FISHEYE", 4),
    ("RADIAL_FISHEYE", 5),
    ("THIN_PRISM_FISHEYE", 12),
];

fn param_count(path: &Path, model: &str) -> Result<usize, DataError> {
    MODELS
        .iter()
        .find(|(name, _)| *name == model)
        .map(|(_, n)| *n)
        .ok_or_else(|| DataError::unsupported(path, format!("unknown camera model {model:?}")))
}

impl ColmapCamera {
    /// Pinhole intrinsics in tcod's pixel convention, or an error naming the model.
    pub fn intrinsics(&self, path: &Path) -> Result<Intrinsics, DataError> {
        let p = &self.params;
        let (fx, fy, cx, cy, distortion): (f64, f64, f64, f64, &[f64]) = match self.model.as_str() {
            "SIMPLE_PINHOLE" => (p[0], p[0], p[1], p[2], &[]),
            "PINHOLE" => (p[0], p[1], p[2], p[3], &[]),
            "SIMPLE_RADIAL" | "RADIAL" => (p[0], p[0], p[1], p[2], &p[3..]),
            "OPENCV" => (p[0], p[1], p[2], p[3], &p[4..]),
            other => {
                return Err(DataError::unsupported(
                    path,
                    format!("camera {}: model {other} is not supported (PINHOLE, SIMPLE_PINHOLE, OPENCV without distortion); run `colmap image_undistorter` first", self.id),
                ))
            }
        };
        if distortion.iter().any(|k| k.abs() > NO_DISTORTION) {
            return Err(DataError::unsupported(
                path,
                format!(
                    "camera {} ({}) has lens distortion {distortion:?}; tcod rejects distorted cameras rather than undistorting: run `colmap image_undistorter` (it writes PINHOLE cameras and undistorted images) and compute the depth on its images",
                    self.id, self.model
                ),
            ));
        }
        Intrinsics::new(fx, fy, cx - 0.5, cy - 0.5)
            .map_err(|e| DataError::invalid(path, format!("camera {}: {e}", self.id)))
    }
}

impl ColmapImage {
    /// World-to-camera pose of the image.
    pub fn pose(&self, path: &Path) -> Result<Pose, DataError> {
        let [w, x, y, z] = self.quaternion;
        let [tx, ty, tz] = self.translation;
        if ![w, x, y, z, tx, ty, tz].iter().all(|v| v.is_finite())
            || (w * w + x * x + y * y + z * z) < 1e-12
        {
            return Err(DataError::invalid(
                path,
                format!("image {} ({}): bad pose", self.id, self.name),
            ));
        }
        let rotation =
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)).to_rotation_matrix();
        Ok(Pose::from_rotation_translation(
            rotation.into_inner(),
            Vector3::new(tx, ty, tz),
        ))
    }
}

/// Where the model files are: `sparse/0`, `sparse` or the folder itself.
pub fn find_model_dir(scene: &Path) -> Result<PathBuf, DataError> {
    for dir in [
        scene.join("sparse/0"),
        scene.join("sparse"),
        scene.to_path_buf(),
    ] {
        let has = |stem: &str| {
            dir.join(format!("{stem}.txt")).is_file() || dir.join(format!("{stem}.bin")).is_file()
        };
        if has("cameras") && has("images") {
            return Ok(dir);
        }
    }
    Err(DataError::invalid(
        scene,
        "no COLMAP model: cameras.txt/images.txt or cameras.bin/images.bin in sparse/0/, sparse/ or the folder itself",
    ))
}

/// Reads the model in `dir`: the text pair when present, else the binary pair.
pub fn read_model(dir: &Path) -> Result<ColmapModel, DataError> {
    if dir.join("cameras.txt").is_file() && dir.join("images.txt").is_file() {
        Ok(ColmapModel {
            cameras: read_cameras_text(&dir.join("cameras.txt"))?,
            images: read_images_text(&dir.join("images.txt"))?,
        })
    } else {
        Ok(ColmapModel {
            cameras: read_cameras_binary(&dir.join("cameras.bin"))?,
            images: read_images_binary(&dir.join("images.bin"))?,
        })
    }
}

/// `CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]` per line; `#` starts a comment.
pub fn read_cameras_text(path: &Path) -> Result<BTreeMap<u32, ColmapCamera>, DataError> {
    let text = super::text::read_text(path)?;
    let mut cameras = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line_number = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let bad = |what: &str| DataError::invalid(path, format!("line {line_number}: {what}"));
        if tokens.len() < 4 {
            return Err(bad("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]"));
        }
        let id: u32 = tokens[0]
            .parse()
            .map_err(|_| bad("CAMERA_ID is not an integer"))?;
        let model = tokens[1].to_string();
        let width: usize = tokens[2]
            .parse()
            .map_err(|_| bad("WIDTH is not an integer"))?;
        let height: usize = tokens[3]
            .parse()
            .map_err(|_| bad("HEIGHT is not an integer"))?;
        let params = tokens[4..]
            .iter()
            .map(|t| super::text::number(path, line_number, t))
            .collect::<Result<Vec<f64>, _>>()?;
        let needed = param_count(path, &model)?;
        if params.len() != needed {
            return Err(bad(&format!(
                "{model} needs {needed} parameters, found {}",
                params.len()
            )));
        }
        let camera = ColmapCamera {
            id,
            model,
            width,
            height,
            params,
        };
        if cameras.insert(id, camera).is_some() {
            return Err(bad(&format!("CAMERA_ID {id} appears twice")));
        }
    }
    if let Some(stated) = super::text::stated_count(&text, "cameras") {
        if stated != cameras.len() {
            return Err(DataError::invalid(
                path,
                format!(
                    "its header says {stated} cameras, but {} camera lines were read",
                    cameras.len()
                ),
            ));
        }
    }
    Ok(cameras)
}

/// `images.txt` as COLMAP and other tools write it. COLMAP writes two lines per image, `IMAGE_ID
/// QW QX QY QZ TX TY TZ CAMERA_ID NAME` and then its 2-D points `X Y POINT3D_ID …` (an empty line
/// for an image without points); other writers leave the empty points lines out, and people add
/// comments and blank lines. So each line is read for what it is rather than for where it
/// stands: the line after an image is its points line when it is blank or holds only
/// `X Y POINT3D_ID` triples of numbers; anything else is the next image. When COLMAP's header
/// comment states `Number of images: N`, exactly N must be read, so no image goes missing
/// unnoticed.
pub fn read_images_text(path: &Path) -> Result<Vec<ColmapImage>, DataError> {
    let text = super::text::read_text(path)?;
    let mut images: Vec<ColmapImage> = Vec::new();
    // Whether the previous content line was an image whose points line has not come yet.
    let mut awaiting_points = false;
    for (i, line) in text.lines().enumerate() {
        let line_number = i + 1;
        let trimmed = line.trim();
        if trimmed.starts_with('#') {
            continue;
        }
        if trimmed.is_empty() {
            // The empty points line of the image before, or a blank line: nothing either way.
            awaiting_points = false;
            continue;
        }
        let tokens: Vec<&str> = trimmed.split_whitespace().collect();
        if is_points_line(&tokens) {
            if !awaiting_points {
                return Err(DataError::invalid(
                    path,
                    format!(
                        "line {line_number}: a POINTS2D line (X Y POINT3D_ID triples) without an image line before it"
                    ),
                ));
            }
            awaiting_points = false;
            continue;
        }
        images.push(image_line(path, line_number, &tokens)?);
        awaiting_points = true;
    }
    if let Some(stated) = super::text::stated_count(&text, "images") {
        if stated != images.len() {
            return Err(DataError::invalid(
                path,
                format!(
                    "its header says {stated} images, but {} image lines were read",
                    images.len()
                ),
            ));
        }
    }
    let mut ids = HashSet::new();
    if let Some(twice) = images.iter().find(|image| !ids.insert(image.id)) {
        return Err(DataError::invalid(
            path,
            format!("IMAGE_ID {} appears twice", twice.id),
        ));
    }
    Ok(images)
}

/// Whether `tokens` are a POINTS2D line: `X Y POINT3D_ID` triples, coordinates numbers and the
/// id an integer (-1 for none). An image line never is one: it has 9 numbers before its name,
/// and its name is no number.
fn is_points_line(tokens: &[&str]) -> bool {
    tokens.len().is_multiple_of(3)
        && tokens.chunks(3).all(|triple| {
            triple[0].parse::<f64>().is_ok()
                && triple[1].parse::<f64>().is_ok()
                && triple[2].parse::<i64>().is_ok()
        })
}

/// One `IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME` line.
fn image_line(path: &Path, line_number: usize, tokens: &[&str]) -> Result<ColmapImage, DataError> {
    let bad = |what: &str| DataError::invalid(path, format!("line {line_number}: {what}"));
    if tokens.len() < 10 {
        return Err(bad("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME"));
    }
    let id: u32 = tokens[0]
        .parse()
        .map_err(|_| bad("IMAGE_ID is not an integer"))?;
    let v = tokens[1..8]
        .iter()
        .map(|t| super::text::number(path, line_number, t))
        .collect::<Result<Vec<f64>, _>>()?;
    let camera_id: u32 = tokens[8]
        .parse()
        .map_err(|_| bad("CAMERA_ID is not an integer"))?;
    Ok(ColmapImage {
        id,
        quaternion: [v[0], v[1], v[2], v[3]],
        translation: [v[4], v[5], v[6]],
        camera_id,
        // Names may hold spaces: the rest of the line.
        name: tokens[9..].join(" "),
    })
}

/// `cameras.bin`: u64 count; per camera i32 id, i32 model id, u64 width, u64 height, f64 params.
pub fn read_cameras_binary(path: &Path) -> Result<BTreeMap<u32, ColmapCamera>, DataError> {
    let bytes = read_file(path)?;
    let mut r = Binary {
        path,
        bytes: &bytes,
        at: 0,
    };
    let n = r.count(24)?;
    let mut cameras = BTreeMap::new();
    for _ in 0..n {
        let id = r.u32()?;
        let model_id = r.u32()? as usize;
        let (model, params) = MODELS.get(model_id).ok_or_else(|| {
            DataError::unsupported(path, format!("camera {id}: unknown model id {model_id}"))
        })?;
        let width = r.u64()? as usize;
        let height = r.u64()? as usize;
        let params = (0..*params)
            .map(|_| r.f64())
            .collect::<Result<Vec<f64>, _>>()?;
        cameras.insert(
            id,
            ColmapCamera {
                id,
                model: model.to_string(),
                width,
                height,
                params,
            },
        );
    }
    if r.at != bytes.len() {
        return Err(DataError::invalid(
            path,
            format!("{} bytes after the last camera", bytes.len() - r.at),
        ));
    }
    Ok(cameras)
}

/// `images.bin`: u64 count; per image u32 id, 4 f64 quaternion, 3 f64 translation, u32 camera
/// id, the name NUL-terminated, u64 point count and 24 bytes per point (x, y, point id).
pub fn read_images_binary(path: &Path) -> Result<Vec<ColmapImage>, DataError> {
    let bytes = read_file(path)?;
    let mut r = Binary {
        path,
        bytes: &bytes,
        at: 0,
    };
    let n = r.count(64)?;
    let mut images = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.u32()?;
        let q = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
        let t = [r.f64()?, r.f64()?, r.f64()?];
        let camera_id = r.u32()?;
        let rest = &bytes[r.at..];
        let end = rest.iter().position(|&b| b == 0).ok_or_else(|| {
            DataError::invalid(path, format!("image {id}: name without its NUL terminator"))
        })?;
        let name = String::from_utf8(rest[..end].to_vec())
            .map_err(|_| DataError::invalid(path, format!("image {id}: name is not UTF-8")))?;
        r.at += end + 1;
        let points = r.count(24)?;
        r.take(points * 24)?;
        images.push(ColmapImage {
            id,
            quaternion: q,
            translation: t,
            camera_id,
            name,
        });
    }
    if r.at != bytes.len() {
        return Err(DataError::invalid(
            path,
            format!("{} bytes after the last image", bytes.len() - r.at),
        ));
    }
    Ok(images)
}

/// Which of a dense workspace's depth maps are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DenseMaps {
    /// Filtered by the geometric consistency of the neighbouring views (COLMAP's default
    /// input to fusion).
    #[default]
    Geometric,
    /// The raw photometric estimate.
    Photometric,
}

impl DenseMaps {
    /// The file-name infix: `geometric` or `photometric`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Geometric => "geometric",
            Self::Photometric => "photometric",
        }
    }
}

/// The folder of a dense workspace's depth maps, below the workspace.
pub const DENSE_DEPTH_DIR: &str = "stereo/depth_maps";

/// Where a COLMAP scene's depth comes from.
#[derive(Clone, Debug)]
enum ColmapDepth {
    /// Maps named by the frame (the image's stem).
    Folder(EstimatedFolder),
    /// A dense workspace's `stereo/depth_maps/IMAGE.KIND.bin`.
    Dense { dir: PathBuf, kind: DenseMaps },
}

impl ColmapDepth {
    fn path(&self, frame: &ReaderFrame<Files>) -> Result<PathBuf, DataError> {
        match self {
            Self::Folder(folder) => folder.path(&frame.name),
            Self::Dense { dir, kind } => {
                let path = dir.join(format!("{}.{}.bin", frame.files.image_name, kind.name()));
                if path.is_file() {
                    Ok(path)
                } else {
                    Err(super::missing_file(
                        &path,
                        &format!(
                            "the {} depth map of {}",
                            kind.name(),
                            frame.files.image_name
                        ),
                    ))
                }
            }
        }
    }

    fn dir(&self) -> &Path {
        match self {
            Self::Folder(folder) => &folder.dir,
            Self::Dense { dir, .. } => dir,
        }
    }

    fn read(
        &self,
        frame: &ReaderFrame<Files>,
        size: (usize, usize),
    ) -> Result<DepthMap, DataError> {
        match self {
            Self::Folder(folder) => folder.read(&frame.name, size),
            Self::Dense { .. } => {
                let path = self.path(frame)?;
                let map = check_size(&path, read_colmap_array(&path)?, size)?;
                if map.channels() != 1 {
                    return Err(DataError::unsupported(
                        &path,
                        format!("a depth map has one channel, got {}", map.channels()),
                    ));
                }
                Ok(map.map(|&z| if is_valid_depth(z) { z } else { 0.0 }))
            }
        }
    }
}

/// How a COLMAP scene is read.
#[derive(Clone, Debug)]
pub struct ColmapOptions {
    /// The images; default `SCENE/images`.
    pub images: Option<PathBuf>,
    /// The estimated depth maps; default a dense workspace's `stereo/depth_maps/` (of
    /// `dense_maps`), else `SCENE/depth` as plain depth.
    pub depth: Option<EstimatedFolder>,
    /// Which dense depth maps a dense workspace gives.
    pub dense_maps: DenseMaps,
    /// Ground-truth maps; default `SCENE/gt` when it exists.
    pub gt: Option<PathBuf>,
    /// Rescale the translations to the depth maps (see the module docs).
    pub align_scale: bool,
}

impl Default for ColmapOptions {
    fn default() -> Self {
        Self {
            images: None,
            depth: None,
            dense_maps: DenseMaps::default(),
            gt: None,
            align_scale: true,
        }
    }
}

/// Where one registered image's data lies, and its ids in the model.
#[derive(Clone, Debug)]
pub struct Files {
    /// The image's file name in the model (names a dense workspace's maps).
    image_name: String,
    /// The image's id in the model (names it in the points' tracks).
    image_id: u32,
    image: PathBuf,
}

/// An opened COLMAP scene.
#[derive(Clone, Debug)]
pub struct Colmap {
    header: ReaderHeader<Files>,
    depth: ColmapDepth,
    gt: Option<EstimatedFolder>,
    scale: f64,
    /// The model's sparse points, when it has a points file.
    points: Option<Vec<ColmapPoint>>,
}

impl Colmap {
    /// Opens a COLMAP scene or dense workspace folder, laid out as the module docs say.
    pub fn open(scene: impl AsRef<Path>, options: ColmapOptions) -> Result<Self, DataError> {
        let scene = scene.as_ref();
        require_dir(scene, "COLMAP scene")?;
        let model_dir = find_model_dir(scene)?;
        let model = read_model(&model_dir)?;
        let images_file = model_dir.join(if model_dir.join("images.txt").is_file() {
            "images.txt"
        } else {
            "images.bin"
        });
        let cameras_file = model_dir.join(if model_dir.join("cameras.txt").is_file() {
            "cameras.txt"
        } else {
            "cameras.bin"
        });
        if model.images.is_empty() {
            return Err(DataError::invalid(
                &images_file,
                "the model has no registered images",
            ));
        }
        let image_dir = options
            .images
            .clone()
            .unwrap_or_else(|| scene.join("images"));
        require_dir(&image_dir, "COLMAP images")?;
        let dense_dir = scene.join(DENSE_DEPTH_DIR);
        let depth = match options.depth.clone() {
            Some(folder) => ColmapDepth::Folder(folder),
            None if dense_dir.is_dir() => ColmapDepth::Dense {
                dir: dense_dir,
                kind: options.dense_maps,
            },
            None => ColmapDepth::Folder(EstimatedFolder::new(
                scene.join("depth"),
                DepthEncoding::Depth,
            )?),
        };
        let points = match find_points_file(&model_dir) {
            Some(path) => {
                let points = read_points(&path)?;
                check_tracks(&path, &points, model.images.iter().map(|image| image.id))?;
                Some(points)
            }
            None => None,
        };
        let gt_dir = options
            .gt
            .clone()
            .or_else(|| Some(scene.join("gt")).filter(|p| p.is_dir()));
        let gt = gt_dir
            .map(|d| EstimatedFolder::new(d, DepthEncoding::Depth))
            .transpose()?;

        let mut camera: Option<(Intrinsics, usize, usize, u32)> = None;
        let mut images = model.images.clone();
        images.sort_by(|a, b| a.name.cmp(&b.name));
        let mut frames = Vec::with_capacity(images.len());
        let mut names = HashSet::new();
        for image in &images {
            let cam = model.cameras.get(&image.camera_id).ok_or_else(|| {
                DataError::invalid(
                    &images_file,
                    format!(
                        "image {} ({}) names camera {}, which {} lacks",
                        image.id,
                        image.name,
                        image.camera_id,
                        cameras_file.display()
                    ),
                )
            })?;
            let k = cam.intrinsics(&cameras_file)?;
            match camera {
                None => camera = Some((k, cam.width, cam.height, cam.id)),
                Some((first, w, h, id)) if first != k || (w, h) != (cam.width, cam.height) => {
                    return Err(DataError::unsupported(
                        &cameras_file,
                        format!("images use different cameras ({id} and {}); a tcod sequence has one camera", cam.id),
                    ));
                }
                _ => {}
            }
            let stem = Path::new(&image.name)
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            check_frame_name(&stem).map_err(|reason| {
                DataError::invalid(
                    &images_file,
                    format!(
                        "image {:?}: its stem {stem:?} {reason} (it names the frame)",
                        image.name
                    ),
                )
            })?;
            if !names.insert(stem.clone()) {
                return Err(DataError::invalid(
                    &images_file,
                    format!("two images share the stem {stem:?}"),
                ));
            }
            let path = image_dir.join(&image.name);
            if !path.is_file() {
                return Err(super::missing_file(&path, &format!("image {}", image.name)));
            }
            frames.push(ReaderFrame {
                name: stem,
                pose: image.pose(&images_file)?,
                files: Files {
                    image_name: image.name.clone(),
                    image_id: image.id,
                    image: path,
                },
            });
        }
        let (intrinsics, width, height, _) = camera.expect("at least one image");
        let size = (width, height);
        let found = image_dimensions(&frames[0].files.image)?;
        if found != size {
            return Err(DataError::size_mismatch(
                &frames[0].files.image,
                size,
                found,
            ));
        }
        let frame_names: Vec<&str> = frames.iter().map(|f| f.name.as_str()).collect();
        let missing: Vec<String> = frames
            .iter()
            .filter(|f| depth.path(f).is_err())
            .map(|f| f.name.clone())
            .collect();
        if !missing.is_empty() {
            return Err(DataError::invalid(
                depth.dir(),
                format!(
                    "{} of {} frames have no depth map: {}",
                    missing.len(),
                    frames.len(),
                    missing.join(", ")
                ),
            ));
        }
        let mut summary = DatasetSummary {
            description: format!(
                "COLMAP model {} with images {}",
                model_dir.display(),
                image_dir.display()
            ),
            frames: frames.len(),
            width,
            height,
            has_gt: gt.is_some(),
            has_depth: true,
            has_flow: false,
            notes: vec![match &depth {
                ColmapDepth::Folder(folder) => format!("depth maps from {}", folder.dir.display()),
                ColmapDepth::Dense { dir, kind } => format!(
                    "dense workspace: the {} depth maps of {}",
                    kind.name(),
                    dir.display()
                ),
            }],
            warnings: Vec::new(),
            dropped: Vec::new(),
        };
        if let Some(gt) = &gt {
            let missing = gt.missing(&frame_names);
            if !missing.is_empty() {
                return Err(DataError::invalid(
                    &gt.dir,
                    format!(
                        "{} frames have no ground truth: {}",
                        missing.len(),
                        missing.join(", ")
                    ),
                ));
            }
        }
        let mut reader = Self {
            header: ReaderHeader {
                summary: DatasetSummary::default(),
                size,
                intrinsics,
                frames,
            },
            depth,
            gt,
            scale: 1.0,
            points,
        };
        if let Some(points) = &reader.points {
            summary
                .notes
                .push(format!("{} sparse points with tracks", points.len()));
        }
        if options.align_scale && reader.header.frames.len() >= 2 {
            let used = reader.header.frames.len().min(SCALE_FRAMES);
            let maps = (0..used)
                .map(|i| {
                    let frame = &reader.header.frames[i];
                    match &reader.gt {
                        Some(gt) => gt.read(&frame.name, size),
                        None => reader.depth.read(frame, size),
                    }
                })
                .collect::<Result<Vec<_>, _>>()?;
            let poses: Vec<Pose> = reader.header.frames[..used]
                .iter()
                .map(|f| f.pose)
                .collect();
            let pairs = leading_pairs(used);
            let source = if reader.gt.is_some() {
                "ground truth"
            } else {
                "depth"
            };
            let percent = |e: f64| format!("{:.3}%", e * 100.0);
            match estimate_translation_scale(&maps, &poses, &intrinsics, &pairs) {
                Some(estimate) => {
                    let confidence = match estimate.log_noise {
                        Some(noise) => format!(
                            "±{:.2}% (spread of {} pairs' own estimates)",
                            (10f64.powf(noise) - 1.0) * 100.0,
                            estimate.pairs
                        ),
                        None => "unknown (fewer than two pairs estimate it)".into(),
                    };
                    let change = format!(
                        "scale estimate ×{:.6} {confidence}: the median reprojection error of the first {used} frames' {source} would go from {} at the model's scale to {}",
                        estimate.scale,
                        estimate.error_before.map_or("n/a".into(), percent),
                        percent(estimate.error_after)
                    );
                    if estimate.improves() {
                        reader.scale = estimate.scale;
                        summary.notes.push(format!("{change}; applied to the translations"));
                    } else {
                        summary.notes.push(format!(
                            "{change}; not beyond the estimate's own noise, so the model's scale is kept"
                        ));
                    }
                }
                None => summary.warnings.push("scale alignment found no overlap between the first frames; the model's scale is kept".into()),
            }
        } else if !options.align_scale {
            summary
                .notes
                .push("scale alignment off: translations in the model's own unit".into());
        }
        let scaled = scale_translations(
            &reader
                .header
                .frames
                .iter()
                .map(|f| f.pose)
                .collect::<Vec<_>>(),
            reader.scale,
        );
        for (frame, pose) in reader.header.frames.iter_mut().zip(scaled) {
            frame.pose = pose;
        }
        reader.header.summary = summary;
        Ok(reader)
    }

    /// The factor applied to the model's translations.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Per frame, the world positions (in the sequence's unit, the model's scaled like the
    /// translations) of the sparse points whose tracks include that frame's image; `None`
    /// without a points file.
    pub fn sparse_points(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        let points = self.points.as_ref()?;
        let by_image: HashMap<u32, usize> = self
            .header
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| (f.files.image_id, i))
            .collect();
        let mut observed = vec![Vec::new(); self.header.frames.len()];
        for point in points {
            let position = point.position.map(|v| v * self.scale);
            // A track may hold the same image twice (two features); count the point once.
            let mut seen = HashSet::new();
            for (image, _) in &point.track {
                if let Some(&frame) = by_image.get(image) {
                    if seen.insert(frame) {
                        observed[frame].push(position);
                    }
                }
            }
        }
        Some(observed)
    }
}

impl DatasetReader for Colmap {
    type Files = Files;

    fn header(&self) -> &ReaderHeader<Files> {
        &self.header
    }

    fn observed_points(&self) -> Option<Vec<Vec<[f64; 3]>>> {
        self.sparse_points()
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let frame = &self.header.frames[index];
        Ok(DatasetFrame {
            rgb: check_size(
                &frame.files.image,
                read_rgb8(&frame.files.image)?,
                self.header.size,
            )?,
            depth: Some(self.depth.read(frame, self.header.size)?),
            gt: self
                .gt
                .as_ref()
                .map(|g| g.read(&frame.name, self.header.size))
                .transpose()?,
            flow: None,
        })
    }
}
