//! A native synthetic sequence rewritten in the layouts of other tools, with its truth known:
//! the fixtures of the COLMAP dense-workspace, TUM RGB-D and sparse-alignment tests.
//!
//! - [`write_colmap_workspace`]: `images/`, `sparse/` (cameras, images, `points3D` with
//!   tracks) and `stereo/depth_maps/IMAGE.{geometric,photometric}.bin`, as `colmap
//!   image_undistorter` + `patch_match_stereo` leave a dense workspace; the geometric maps are
//!   the ground truth, the photometric ones 2 % farther (so a test sees which was read); and,
//!   which no real workspace has, `gt/NAME.npy` to score against.
//! - [`write_tum_layout`]: `rgb/`, `depth/` (16-bit PNG at 5000 per metre), `rgb.txt`,
//!   `depth.txt` and a camera-to-world `groundtruth.txt`, timestamps jittered, with comments,
//!   blank lines, a repeated line and one frame's pose left out.
//! - [`write_monocular_estimate`]: the sequence's estimate as a monocular network gives it:
//!   inverse depth under a random per-frame scale (0.5–2) and shift.

use super::rng::SynthRng;
use crate::datasets::colmap_points::{write_points_text, ColmapPoint};
use crate::datasets::tum::{write_trajectory, TUM_DEPTH_FACTOR};
use crate::error::DataError;
use crate::formats::colmap_array::write_colmap_array;
use crate::formats::npy::write_npy;
use crate::formats::png16::write_png16;
use crate::formats::rgb::write_rgb8;
use crate::sequence::Sequence;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use std::fmt::Write as _;
use std::path::Path;
use tcod_geometry::{is_valid_depth, DepthMap, Pose};

/// How the sparse model of a workspace is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SparseModelOptions {
    /// Number of points drawn.
    pub points: usize,
    /// Relative standard deviation of each point's distance along its ray.
    pub noise: f64,
    /// Fraction of points moved far off the surface (wrong matches).
    pub outliers: f64,
    /// The seed of the drawing.
    pub seed: u64,
}

impl Default for SparseModelOptions {
    fn default() -> Self {
        Self {
            points: 300,
            noise: 0.005,
            outliers: 0.05,
            seed: 0,
        }
    }
}

fn create_dir(dir: &Path) -> Result<(), DataError> {
    std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))
}

fn ground_truth(sequence: &Sequence, i: usize) -> Result<DepthMap, DataError> {
    sequence.read_gt(i)?.ok_or_else(|| {
        DataError::invalid(
            sequence.dir(),
            "the layouts are written from a sequence with gt/",
        )
    })
}

/// Points on the true surfaces, seen by every frame in which they are visible (their depth
/// there within 1 % of the ground truth at their pixel), with noise and outliers.
pub fn sparse_points(
    sequence: &Sequence,
    options: &SparseModelOptions,
) -> Result<Vec<ColmapPoint>, DataError> {
    let k = *sequence.intrinsics();
    let (w, h) = sequence.size();
    let truths = (0..sequence.frame_count())
        .map(|i| ground_truth(sequence, i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut rng = SynthRng::stream(options.seed, "sparse-points", 0);
    let mut points = Vec::with_capacity(options.points);
    let mut attempts = 0;
    while points.len() < options.points && attempts < 100 * options.points.max(1) {
        attempts += 1;
        let frame = rng.int(0, truths.len() - 1);
        let (x, y) = (rng.int(0, w - 1), rng.int(0, h - 1));
        let z = truths[frame].get(x, y, 0) as f64;
        if !is_valid_depth(z as f32) {
            continue;
        }
        let mut factor = 1.0 + options.noise * rng.normal();
        if rng.chance(options.outliers) {
            factor *= rng.uniform(0.6, 1.6);
        }
        let camera = k.unproject(x as f64, y as f64, z * factor);
        let world = sequence.pose(frame).camera_to_world_point(&camera);
        let exact = sequence
            .pose(frame)
            .camera_to_world_point(&k.unproject(x as f64, y as f64, z));
        let track: Vec<(u32, u32)> = (0..truths.len())
            .filter(|&j| visible(&truths[j], &k, sequence.pose(j), &exact))
            .map(|j| (j as u32 + 1, points.len() as u32))
            .collect();
        if track.is_empty() {
            continue;
        }
        points.push(ColmapPoint {
            id: points.len() as u64 + 1,
            position: [world.x, world.y, world.z],
            colour: [128, 128, 128],
            error: 0.5,
            track,
        });
    }
    Ok(points)
}

fn visible(truth: &DepthMap, k: &tcod_geometry::Intrinsics, pose: &Pose, p: &Vector3<f64>) -> bool {
    let Some((u, v, z)) = k.project(&pose.world_to_camera_point(p)) else {
        return false;
    };
    let (u, v) = (u.round(), v.round());
    if u < 0.0 || v < 0.0 || u >= truth.width() as f64 || v >= truth.height() as f64 {
        return false;
    }
    let g = truth.get(u as usize, v as usize, 0) as f64;
    (g - z).abs() <= 0.01 * z
}

/// Writes `sequence` as a COLMAP dense workspace in `workspace` (the `dense/` folder): image
/// ids are frame index + 1, images named `NAME.png`, the camera PINHOLE.
pub fn write_colmap_workspace(
    sequence: &Sequence,
    workspace: &Path,
    options: &SparseModelOptions,
) -> Result<(), DataError> {
    let (images, sparse, maps, gt) = (
        workspace.join("images"),
        workspace.join("sparse"),
        workspace.join("stereo/depth_maps"),
        workspace.join("gt"),
    );
    for dir in [&images, &sparse, &maps, &gt] {
        create_dir(dir)?;
    }
    let k = sequence.intrinsics();
    let (w, h) = sequence.size();
    let cameras = sparse.join("cameras.txt");
    // COLMAP puts the centre of the top-left pixel at (0.5, 0.5).
    std::fs::write(
        &cameras,
        format!(
            "# Camera list\n1 PINHOLE {w} {h} {:.17e} {:.17e} {:.17e} {:.17e}\n",
            k.fx,
            k.fy,
            k.cx + 0.5,
            k.cy + 0.5
        ),
    )
    .map_err(|e| DataError::io(&cameras, e))?;
    let mut list = String::from("# Image list with two lines of data per image\n");
    for i in 0..sequence.frame_count() {
        let name = format!("{}.png", sequence.frame_name(i));
        write_rgb8(images.join(&name), &sequence.read_rgb8(i)?)?;
        let truth = ground_truth(sequence, i)?;
        write_npy(gt.join(format!("{}.npy", sequence.frame_name(i))), &truth)?;
        write_colmap_array(maps.join(format!("{name}.geometric.bin")), &truth)?;
        write_colmap_array(
            maps.join(format!("{name}.photometric.bin")),
            &truth.map(|&z| z * 1.02),
        )?;
        let pose = sequence.pose(i);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            pose.rotation(),
        ));
        let t = pose.translation();
        let _ = writeln!(
            list,
            "{} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} 1 {name}\n",
            i + 1,
            q.w,
            q.i,
            q.j,
            q.k,
            t.x,
            t.y,
            t.z
        );
    }
    let images_txt = sparse.join("images.txt");
    std::fs::write(&images_txt, list).map_err(|e| DataError::io(&images_txt, e))?;
    write_points_text(
        &sparse.join("points3D.txt"),
        &sparse_points(sequence, options)?,
    )
}

/// The timestamp of frame `i` in a TUM copy: 30 frames a second from t = 1000 s.
pub fn tum_timestamp(i: usize) -> f64 {
    1000.0 + i as f64 / 30.0
}

/// Writes `sequence` in the TUM RGB-D layout in `dir`; the colour timestamps are
/// [`tum_timestamp`], depth and poses jittered by up to ±5 ms around them, and the pose of
/// frame `without_pose` (if any) left out of `groundtruth.txt`.
pub fn write_tum_layout(
    sequence: &Sequence,
    dir: &Path,
    without_pose: Option<usize>,
    seed: u64,
) -> Result<(), DataError> {
    create_dir(&dir.join("rgb"))?;
    create_dir(&dir.join("depth"))?;
    let mut rng = SynthRng::stream(seed, "tum-jitter", 0);
    let mut rgb = String::from("# color images\n# timestamp filename\n");
    let mut depth = String::from("# depth maps\n# timestamp filename\n\n");
    let mut poses = Vec::new();
    for i in 0..sequence.frame_count() {
        let time = tum_timestamp(i);
        let depth_time = time + rng.uniform(-0.005, 0.005);
        let name = format!("{time:.6}.png");
        write_rgb8(dir.join("rgb").join(&name), &sequence.read_rgb8(i)?)?;
        let truth = ground_truth(sequence, i)?;
        let units = truth.map(|&z| {
            if is_valid_depth(z) {
                (z as f64 * TUM_DEPTH_FACTOR).round().min(65535.0) as u16
            } else {
                0
            }
        });
        let depth_name = format!("{depth_time:.6}.png");
        write_png16(dir.join("depth").join(&depth_name), &units)?;
        let _ = writeln!(rgb, "{time:.6} rgb/{name}");
        let _ = writeln!(depth, "{depth_time:.6} depth/{depth_name}");
        if i == 1 {
            // A repeated line, as recorders sometimes write.
            let _ = writeln!(rgb, "{time:.6} rgb/{name}");
        }
        if Some(i) != without_pose {
            poses.push((time + rng.uniform(-0.005, 0.005), *sequence.pose(i)));
        }
    }
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|e| DataError::io(&path, e))
    };
    write("rgb.txt", &rgb)?;
    write("depth.txt", &depth)?;
    write_trajectory(&dir.join("groundtruth.txt"), &poses)
}

/// Writes the monocular version of the sequence's estimate (`depth/`) to `dir` as inverse
/// depth (`NAME.npy`): per frame `1/d' = s/d + b`, s log-uniform in [0.5, 2] and b uniform in
/// [−0.05, 0.3] times the frame's median inverse depth. Returns each frame's `(s, b)`.
pub fn write_monocular_estimate(
    sequence: &Sequence,
    dir: &Path,
    seed: u64,
) -> Result<Vec<(f64, f64)>, DataError> {
    create_dir(dir)?;
    let mut rng = SynthRng::stream(seed, "monocular", 0);
    let mut factors = Vec::new();
    for i in 0..sequence.frame_count() {
        let estimate = sequence.read_depth(i)?;
        let mut inverse: Vec<f64> = estimate
            .data()
            .iter()
            .filter(|&&d| is_valid_depth(d))
            .map(|&d| 1.0 / d as f64)
            .collect();
        inverse.sort_by(f64::total_cmp);
        let median = inverse.get(inverse.len() / 2).copied().unwrap_or(1.0);
        let scale = rng.log_uniform(0.5, 2.0);
        let shift = rng.uniform(-0.05, 0.3) * median;
        let map = estimate.map(|&d| {
            if is_valid_depth(d) {
                (scale / d as f64 + shift).max(1e-4) as f32
            } else {
                0.0
            }
        });
        write_npy(dir.join(format!("{}.npy", sequence.frame_name(i))), &map)?;
        factors.push((scale, shift));
    }
    Ok(factors)
}
