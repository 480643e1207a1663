//! The TUM RGB-D layout and the TUM trajectory format, which SLAM systems (ORB-SLAM, VINS,
//! ARKit/ARCore exporters) write.
//!
//! ```text
//! DIR/rgb.txt          `timestamp filename` per line (`#` comments), e.g. `1305031102.175304 rgb/1305031102.175304.png`
//! DIR/depth.txt        the same for 16-bit depth PNGs, depth = value / factor metres (5000)
//! DIR/groundtruth.txt  or any trajectory: `timestamp tx ty tz qx qy qz qw`, camera-to-world
//! ```
//! Without `rgb.txt`/`depth.txt`, `DIR/rgb/` and `DIR/depth/` are listed instead, each file's
//! stem its timestamp (an image + depth folder beside a trajectory).
//!
//! Poses are camera-to-world in OpenCV axes (the TUM convention) and are turned, once, into
//! tcod's world-to-camera; quaternions are normalised. Each colour frame takes the depth map
//! and the pose with the nearest timestamp; one farther than the tolerance (default 0.02 s,
//! TUM's own `associate.py`) leaves the frame out, named in the summary. Repeated timestamps
//! keep their first line (counted in the summary). Frames are named by the colour file's stem.
//! The depth is the sensor's: the ground truth, and unless told otherwise the estimate.

use super::{
    check_size, missing_file, require_dir, DatasetFrame, DatasetReader, DatasetSummary,
    ReaderFrame, ReaderHeader,
};
use crate::error::DataError;
use crate::formats::png16::read_png16;
use crate::formats::rgb::{image_dimensions, read_rgb8};
use crate::sequence::check_frame_name;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use std::path::{Path, PathBuf};
use tcod_geometry::{DepthMap, Intrinsics, Pose};

/// TUM RGB-D's depth PNG scale: 5000 units per metre.
pub const TUM_DEPTH_FACTOR: f64 = 5000.0;
/// The largest timestamp difference an association accepts, seconds (TUM's `associate.py`).
pub const DEFAULT_TOLERANCE: f64 = 0.02;

/// A list or trajectory sorted by time, with the repeated timestamps that were skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct Timed<T> {
    /// `(timestamp in seconds, entry)`, by increasing time.
    pub entries: Vec<(f64, T)>,
    /// How many lines with a repeated timestamp were skipped.
    pub duplicates: usize,
}

impl<T> Timed<T> {
    /// Sorts by time and keeps the first entry of each repeated timestamp.
    fn from_unsorted(mut entries: Vec<(f64, T)>) -> Self {
        // A stable sort keeps the file's order among equal timestamps.
        entries.sort_by(|a, b| a.0.total_cmp(&b.0));
        let before = entries.len();
        entries.dedup_by(|later, earlier| later.0 == earlier.0);
        Self {
            duplicates: before - entries.len(),
            entries,
        }
    }

    /// The entry nearest to `time`, if within `tolerance`.
    pub fn nearest(&self, time: f64, tolerance: f64) -> Option<&(f64, T)> {
        let after = self.entries.partition_point(|(t, _)| *t < time);
        let candidates = [after.checked_sub(1), Some(after)];
        candidates
            .into_iter()
            .flatten()
            .filter_map(|i| self.entries.get(i))
            .filter(|(t, _)| (t - time).abs() <= tolerance)
            .min_by(|a, b| (a.0 - time).abs().total_cmp(&(b.0 - time).abs()))
    }
}

/// The data lines of a TUM text file: `(line number, tokens)`, comments and blank lines out.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(i, line)| {
        let line = line.trim();
        (!line.is_empty() && !line.starts_with('#'))
            .then(|| (i + 1, line.split_whitespace().collect()))
    })
}

/// `rgb.txt` or `depth.txt`: `timestamp filename`, the file names relative to `dir`.
pub fn read_file_list(path: &Path, dir: &Path) -> Result<Timed<PathBuf>, DataError> {
    let text = super::text::read_text(path)?;
    let mut entries = Vec::new();
    for (line, tokens) in data_lines(&text) {
        if tokens.len() < 2 {
            return Err(DataError::invalid(
                path,
                format!("line {line}: expected `timestamp filename`"),
            ));
        }
        let time = super::text::number(path, line, tokens[0])?;
        entries.push((time, dir.join(tokens[1..].join(" "))));
    }
    if entries.is_empty() {
        return Err(DataError::invalid(path, "the list names no files"));
    }
    Ok(Timed::from_unsorted(entries))
}

/// The images of a folder, each file's stem its timestamp.
pub fn list_timestamped_folder(dir: &Path) -> Result<Timed<PathBuf>, DataError> {
    require_dir(dir, "timestamped images")?;
    let mut entries = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))? {
        let path = entry.map_err(|e| DataError::io(dir, e))?.path();
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !matches!(ext.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg") {
            continue;
        }
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let time: f64 = stem.parse().map_err(|_| {
            DataError::invalid(&path, "the file's stem is not a timestamp (seconds)")
        })?;
        entries.push((time, path));
    }
    if entries.is_empty() {
        return Err(DataError::invalid(dir, "no .png or .jpg images"));
    }
    Ok(Timed::from_unsorted(entries))
}

/// A TUM trajectory: `timestamp tx ty tz qx qy qz qw` per line, camera-to-world, OpenCV axes;
/// returned as tcod's world-to-camera poses.
pub fn read_trajectory(path: &Path) -> Result<Timed<Pose>, DataError> {
    let text = super::text::read_text(path)?;
    let mut entries = Vec::new();
    for (line, tokens) in data_lines(&text) {
        if tokens.len() != 8 {
            return Err(DataError::invalid(
                path,
                format!(
                    "line {line}: expected `timestamp tx ty tz qx qy qz qw` (8 numbers), found {}",
                    tokens.len()
                ),
            ));
        }
        let v = tokens
            .iter()
            .map(|t| super::text::number(path, line, t))
            .collect::<Result<Vec<f64>, _>>()?;
        let bad = |what: &str| DataError::invalid(path, format!("line {line}: {what}"));
        if !v.iter().all(|x| x.is_finite()) {
            return Err(bad("non-finite value"));
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if !(0.5..=2.0).contains(&q.norm()) {
            return Err(bad(&format!(
                "quaternion (qx qy qz qw) = ({} {} {} {}) is far from unit length",
                v[4], v[5], v[6], v[7]
            )));
        }
        let camera_to_world = Translation3::new(v[1], v[2], v[3]).to_homogeneous()
            * UnitQuaternion::from_quaternion(q).to_homogeneous();
        let pose = Pose::from_camera_to_world(camera_to_world)
            .map_err(|e| bad(&format!("bad pose: {e}")))?;
        entries.push((v[0], pose));
    }
    if entries.is_empty() {
        return Err(DataError::invalid(path, "the trajectory holds no poses"));
    }
    Ok(Timed::from_unsorted(entries))
}

/// Writes poses as a TUM trajectory (camera-to-world), for fixtures and exports.
pub fn write_trajectory(path: &Path, poses: &[(f64, Pose)]) -> Result<(), DataError> {
    use std::fmt::Write;
    let mut text = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for (time, pose) in poses {
        let m = pose.camera_to_world();
        let rotation =
            nalgebra::Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
        let q = UnitQuaternion::from_rotation_matrix(&rotation);
        let _ = writeln!(
            text,
            "{time:.6} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
            m[(0, 3)],
            m[(1, 3)],
            m[(2, 3)],
            q.i,
            q.j,
            q.k,
            q.w
        );
    }
    std::fs::write(path, text).map_err(|e| DataError::io(path, e))
}

/// How a TUM folder is read.
#[derive(Clone, Debug)]
pub struct TumOptions {
    /// The colour camera in pixels (the TUM layout does not store it).
    pub intrinsics: Intrinsics,
    /// The trajectory; default `DIR/groundtruth.txt`.
    pub poses: Option<PathBuf>,
    /// Depth PNG units per metre.
    pub depth_factor: f64,
    /// The largest timestamp difference of an association, seconds.
    pub tolerance: f64,
}

impl TumOptions {
    /// The TUM defaults (factor 5000, tolerance 0.02 s, `groundtruth.txt`) with `intrinsics`.
    pub fn new(intrinsics: Intrinsics) -> Self {
        Self {
            intrinsics,
            poses: None,
            depth_factor: TUM_DEPTH_FACTOR,
            tolerance: DEFAULT_TOLERANCE,
        }
    }
}

/// Where one associated frame's data lies.
#[derive(Clone, Debug)]
pub struct Files {
    rgb: PathBuf,
    depth: PathBuf,
}

/// An opened TUM RGB-D folder (or image + depth folders with a trajectory).
#[derive(Clone, Debug)]
pub struct Tum {
    header: ReaderHeader<Files>,
    depth_factor: f64,
}

impl Tum {
    /// Opens the TUM RGB-D folder `dir` and associates its colour, depth and poses by timestamp.
    pub fn open(dir: impl AsRef<Path>, options: TumOptions) -> Result<Self, DataError> {
        let dir = dir.as_ref();
        require_dir(dir, "TUM RGB-D")?;
        if !(options.depth_factor.is_finite() && options.depth_factor > 0.0) {
            return Err(DataError::invalid(
                dir,
                format!(
                    "the depth factor must be positive, got {}",
                    options.depth_factor
                ),
            ));
        }
        if !(options.tolerance.is_finite() && options.tolerance >= 0.0) {
            return Err(DataError::invalid(
                dir,
                format!(
                    "the timestamp tolerance must be ≥ 0, got {}",
                    options.tolerance
                ),
            ));
        }
        let (rgb, depth, listed) = if dir.join("rgb.txt").is_file() {
            (
                read_file_list(&dir.join("rgb.txt"), dir)?,
                read_file_list(&dir.join("depth.txt"), dir)?,
                "rgb.txt and depth.txt",
            )
        } else {
            (
                list_timestamped_folder(&dir.join("rgb"))?,
                list_timestamped_folder(&dir.join("depth"))?,
                "rgb/ and depth/ (timestamps from the file names)",
            )
        };
        let trajectory_path = options
            .poses
            .clone()
            .unwrap_or_else(|| dir.join("groundtruth.txt"));
        if !trajectory_path.is_file() {
            return Err(missing_file(
                &trajectory_path,
                "the trajectory (groundtruth.txt, or name one with --poses)",
            ));
        }
        let trajectory = read_trajectory(&trajectory_path)?;
        let (mut no_depth, mut no_pose) = (Vec::new(), Vec::new());
        let mut frames = Vec::new();
        for (time, rgb_path) in &rgb.entries {
            let name = rgb_path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            check_frame_name(&name).map_err(|reason| {
                DataError::invalid(
                    rgb_path,
                    format!("its stem {name:?} {reason} (it names the frame)"),
                )
            })?;
            let Some((_, depth_path)) = depth.nearest(*time, options.tolerance) else {
                no_depth.push(name);
                continue;
            };
            let Some((_, pose)) = trajectory.nearest(*time, options.tolerance) else {
                no_pose.push(name);
                continue;
            };
            frames.push(ReaderFrame {
                name,
                pose: *pose,
                files: Files {
                    rgb: rgb_path.clone(),
                    depth: depth_path.clone(),
                },
            });
        }
        if frames.is_empty() {
            return Err(DataError::invalid(
                dir,
                format!(
                    "no colour frame has both a depth map and a pose within {} s ({} without depth, {} without a pose in {})",
                    options.tolerance,
                    no_depth.len(),
                    no_pose.len(),
                    trajectory_path.display()
                ),
            ));
        }
        for frame in &frames {
            for path in [&frame.files.rgb, &frame.files.depth] {
                if !path.is_file() {
                    return Err(missing_file(
                        path,
                        &format!("a file of frame {}", frame.name),
                    ));
                }
            }
        }
        let size = image_dimensions(&frames[0].files.rgb)?;
        let depth_size = image_dimensions(&frames[0].files.depth)?;
        if depth_size != size {
            return Err(DataError::size_mismatch(
                &frames[0].files.depth,
                size,
                depth_size,
            ));
        }
        options
            .intrinsics
            .validate_for_image(size.0, size.1)
            .map_err(|e| {
                DataError::invalid(&frames[0].files.rgb, format!("the intrinsics: {e}"))
            })?;
        let mut summary = DatasetSummary {
            description: format!("TUM RGB-D {}", dir.display()),
            frames: frames.len(),
            width: size.0,
            height: size.1,
            has_gt: true,
            has_depth: true,
            has_flow: false,
            notes: vec![
                format!(
                    "frames from {listed}; poses from {} (camera-to-world, inverted to world-to-camera); nearest timestamps within {} s",
                    trajectory_path.display(),
                    options.tolerance
                ),
                format!("depth = PNG value / {} m; it is the ground truth and, by default, the estimate", options.depth_factor),
            ],
            warnings: Vec::new(),
            dropped: Vec::new(),
        };
        // TUM's colour, depth and pose streams run on their own clocks, so unmatched frames
        // are a known gap: each is named in `dropped`, with why.
        let tolerance = options.tolerance;
        summary.dropped.extend(
            no_depth
                .iter()
                .map(|name| format!("{name} (no depth map within {tolerance} s)")),
        );
        summary.dropped.extend(no_pose.iter().map(|name| {
            format!(
                "{name} (no pose within {tolerance} s in {})",
                trajectory_path.display()
            )
        }));
        for (what, count) in [
            ("colour list", rgb.duplicates),
            ("depth list", depth.duplicates),
            ("trajectory", trajectory.duplicates),
        ] {
            if count > 0 {
                summary.warnings.push(format!(
                    "{count} repeated timestamps in the {what}: the first line of each is used"
                ));
            }
        }
        Ok(Self {
            header: ReaderHeader {
                summary,
                size,
                intrinsics: options.intrinsics,
                frames,
            },
            depth_factor: options.depth_factor,
        })
    }

    fn read_depth(&self, path: &Path) -> Result<DepthMap, DataError> {
        let raw = check_size(path, read_png16(path)?, self.header.size)?;
        Ok(raw.map(|&v| (v as f64 / self.depth_factor) as f32))
    }
}

impl DatasetReader for Tum {
    type Files = Files;

    fn header(&self) -> &ReaderHeader<Files> {
        &self.header
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let frame = &self.header.frames[index];
        let depth = self.read_depth(&frame.files.depth)?;
        Ok(DatasetFrame {
            rgb: check_size(
                &frame.files.rgb,
                read_rgb8(&frame.files.rgb)?,
                self.header.size,
            )?,
            gt: Some(depth.clone()),
            depth: Some(depth),
            flow: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    fn write(path: &Path, text: &str) {
        std::fs::write(path, text).unwrap();
    }

    #[test]
    fn lists_skip_comments_blank_lines_and_repeated_timestamps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rgb.txt");
        write(
            &path,
            "# color images\n# timestamp filename\n\n2.0 rgb/2.png\n1.0 rgb/1.png\n  \n2.0 rgb/again.png\n",
        );
        let list = read_file_list(&path, dir.path()).unwrap();
        assert_eq!(list.duplicates, 1);
        let names: Vec<PathBuf> = list.entries.iter().map(|(_, p)| p.clone()).collect();
        assert_eq!(
            names,
            [dir.path().join("rgb/1.png"), dir.path().join("rgb/2.png")]
        );
        write(&path, "1.0\n");
        let error = read_file_list(&path, dir.path()).unwrap_err().to_string();
        assert!(
            error.contains("rgb.txt") && error.contains("line 1"),
            "{error}"
        );
    }

    #[test]
    fn nearest_respects_the_tolerance() {
        let timed = Timed::from_unsorted(vec![(1.0, 'a'), (1.1, 'b'), (3.0, 'c')]);
        assert_eq!(timed.nearest(1.06, 0.02), None);
        assert_eq!(timed.nearest(1.09, 0.02).map(|e| e.1), Some('b'));
        assert_eq!(timed.nearest(0.99, 0.02).map(|e| e.1), Some('a'));
        assert_eq!(timed.nearest(3.015, 0.02).map(|e| e.1), Some('c'));
        assert_eq!(timed.nearest(5.0, 0.02), None);
    }

    #[test]
    fn trajectories_are_camera_to_world_and_read_back_once_inverted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("groundtruth.txt");
        // A camera at (1, 2, 3) looking at the origin: its world-to-camera pose maps its own
        // centre to 0 and the origin onto +z.
        let pose = Pose::look_at(
            Point3::new(1.0, 2.0, 3.0),
            Point3::origin(),
            Vector3::new(0.0, -1.0, 0.0),
        );
        write_trajectory(&path, &[(0.5, pose)]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let fields: Vec<f64> = text
            .lines()
            .nth(1)
            .unwrap()
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect();
        // The file holds the camera centre as its translation (camera-to-world).
        assert!(
            (fields[1] - 1.0).abs() < 1e-12 && (fields[3] - 3.0).abs() < 1e-12,
            "{text}"
        );
        let read = read_trajectory(&path).unwrap();
        let (time, back) = read.entries[0];
        assert_eq!(time, 0.5);
        assert!(
            (back.world_to_camera() - pose.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
        let centre = back.world_to_camera_point(&Vector3::new(1.0, 2.0, 3.0));
        assert!(centre.norm() < 1e-12);
        // Identity rotation, translation (1, 0, 0): the camera sits at x = 1, so the world
        // origin is at x = −1 in the camera.
        write(&path, "# comment\n\n7 1 0 0 0 0 0 1\n");
        let read = read_trajectory(&path).unwrap();
        let origin = read.entries[0].1.world_to_camera_point(&Vector3::zeros());
        assert!((origin - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-12);
        write(&path, "7 1 0 0 0 0 0\n");
        assert!(read_trajectory(&path)
            .unwrap_err()
            .to_string()
            .contains("8 numbers"));
        write(&path, "7 1 0 0 0 0 0 0\n");
        assert!(read_trajectory(&path)
            .unwrap_err()
            .to_string()
            .contains("unit length"));
    }
}
