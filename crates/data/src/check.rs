//! The reprojection check of a native sequence (`tcod check`): do the poses, intrinsics and
//! depth agree with each other on the static scene? It first runs [`Sequence::verify`], so a
//! missing file or an image of the wrong size is an error.
//!
//! **Method.** For a source frame `t`, back-project its depth (ground truth when the sequence has
//! `gt/`, else the input depth) to camera points with [`backproject`], leaving out pixels marked
//! in `dynamic/`, and move them into a later frame `t+g` with the poses,
//! `X_{t+g} = T_{t+g} · T_t⁻¹ · X_t`. Where a point lands inside frame `t+g` (in front of it, on a
//! static pixel), compare its z with the depth of `t+g` sampled there ([`sample_depth`],
//! bilinear by default): the relative error `|z − d| / d`. The reported error is the median over
//! all such points of all pairs, so occlusions and disocclusions (a minority of pixels) do not
//! move it.
//!
//! **Frame gaps.** A wrong convention only shows when the camera has moved, so each source frame
//! is paired with the *farthest* frame up to [`CheckOptions::max_gap`] (30) frames later whose view
//! still holds at least [`CheckOptions::min_overlap`] of the source points (judged with the
//! stored poses); when no gap reaches it, the best-overlapping gap is used and a warning says so.
//! Source frames too close to the end to reach half the longest gap are left out. At most
//! [`CheckOptions::max_pairs`] source frames are used, spread evenly over the sequence,
//! and at most [`CheckOptions::max_points_per_pair`] points per pair (every k-th valid pixel).
//!
//! A slowly moving camera is thus compared over a long gap, a fast one over a short gap.
//!
//! **Conventions.** The same pairs are also evaluated with the poses reinterpreted (inverted, in
//! OpenGL axes, or both; see [`PoseHypothesis`]). When one reinterpretation reprojects
//! [`CheckOptions::convention_ratio`] (1.5) times better than the stored poses, and the stored
//! error is above the noise floor [`CheckOptions::convention_floor`] (0.1 %), a warning names
//! that convention: a slow camera can make a wrong convention cost only a few percent, so the
//! comparison, not the size of the error alone, decides. Otherwise, a stored error above
//! [`CheckOptions::max_error`] gives a warning that the static scene does not reproject.
//!
//! **Flow.** When the sequence has `flow/` and the poses pass, the stored flow is compared with
//! the rigid flow of the static scene as well (see [`FlowReport`]): a backward flow or a flow
//! that does not match gets a warning.

mod flow;
pub mod units;

pub use flow::{FlowCheckOptions, FlowReport, UNKNOWN_FLOW_THRESHOLD};

use crate::error::DataError;
use crate::sequence::Sequence;
use indicatif::ProgressBar;
use nalgebra::{Matrix4, Vector3};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use tcod_geometry::camera::{
    pose_from_opengl_camera_to_world, pose_from_opengl_world_to_camera, CameraError,
};
use tcod_geometry::projection::backproject;
use tcod_geometry::sampling::sample_depth;
use tcod_geometry::{is_valid_depth, DepthMap, Image, Intrinsics, Pose};

/// How the depth of the later frame is read at a projected point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// The pixel nearest to the projected point.
    Nearest,
    /// Bilinear over the 2×2 neighbours (all four must hold valid depth).
    Bilinear,
}

/// Settings of [`check_sequence`]; `Default` gives the values `tcod check` uses.
#[derive(Clone, Debug)]
pub struct CheckOptions {
    /// Largest frame gap tried (default 30).
    pub max_gap: usize,
    /// Fraction of source points that must land in the later frame for a gap to count (0.5).
    pub min_overlap: f64,
    /// Most source frames used (64).
    pub max_pairs: usize,
    /// Most points compared per pair (20 000).
    pub max_points_per_pair: usize,
    /// How the later frame's depth is sampled (bilinear).
    pub interpolation: Interpolation,
    /// Median relative error above which the sequence gets a warning; `None`: 0.02 when the
    /// check runs on ground truth, 0.05 on the (noisier) input depth.
    pub max_error: Option<f64>,
    /// How many times better a reinterpretation of the poses must reproject to be named (1.5).
    pub convention_ratio: f64,
    /// Stored-pose error below which no convention is questioned (0.001).
    pub convention_floor: f64,
    /// Frames with fewer valid depth pixels than this fraction get a warning (0.1).
    pub min_valid_fraction: f64,
    /// Fewer compared points than this in total gets a warning (500).
    pub min_points: usize,
    /// The comparison of `flow/` with the rigid flow.
    pub flow: FlowCheckOptions,
}

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            max_gap: 30,
            min_overlap: 0.5,
            max_pairs: 64,
            max_points_per_pair: 20_000,
            interpolation: Interpolation::Bilinear,
            max_error: None,
            convention_ratio: 1.5,
            convention_floor: 0.001,
            min_valid_fraction: 0.1,
            min_points: 500,
            flow: FlowCheckOptions::default(),
        }
    }
}

/// Ways the stored 4×4 matrices may have been meant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseHypothesis {
    /// World-to-camera in OpenCV axes, as the format says.
    AsStored,
    /// Camera-to-world matrices stored as world-to-camera.
    CameraToWorld,
    /// World-to-camera in OpenGL/Blender camera axes (y up, z backward).
    OpenGlWorldToCamera,
    /// Camera-to-world in OpenGL/Blender camera axes (Blender's `matrix_world`).
    OpenGlCameraToWorld,
}

impl PoseHypothesis {
    /// Every hypothesis, the stored reading first.
    pub const ALL: [PoseHypothesis; 4] = [
        PoseHypothesis::AsStored,
        PoseHypothesis::CameraToWorld,
        PoseHypothesis::OpenGlWorldToCamera,
        PoseHypothesis::OpenGlCameraToWorld,
    ];

    /// The pose the stored matrix means under this hypothesis.
    pub fn reinterpret(self, stored: &Pose) -> Result<Pose, CameraError> {
        let matrix = *stored.world_to_camera();
        match self {
            Self::AsStored => Ok(*stored),
            Self::CameraToWorld => Pose::from_camera_to_world(matrix),
            Self::OpenGlWorldToCamera => pose_from_opengl_world_to_camera(matrix),
            Self::OpenGlCameraToWorld => pose_from_opengl_camera_to_world(matrix),
        }
    }

    /// What to do when this hypothesis explains the data.
    pub fn advice(self) -> &'static str {
        match self {
            Self::AsStored => "poses are world-to-camera in OpenCV axes, as expected",
            Self::CameraToWorld => {
                "poses look like camera-to-world matrices stored as world-to-camera; invert them"
            }
            Self::OpenGlWorldToCamera => {
                "poses look like world-to-camera matrices in OpenGL/Blender camera axes (y up, z backward); \
                 convert them to OpenCV axes (negate their second and third rows)"
            }
            Self::OpenGlCameraToWorld => {
                "poses look like camera-to-world matrices in OpenGL/Blender camera axes (e.g. Blender's matrix_world); \
                 invert them, then negate the second and third rows (OpenCV camera axes)"
            }
        }
    }
}

/// The median error of one reinterpretation of the poses.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HypothesisResult {
    /// The reading of the poses.
    pub hypothesis: PoseHypothesis,
    /// Median relative error `|z − d| / d` under it; `None` when nothing could be compared.
    pub median_reprojection_error: Option<f64>,
    /// How many points were compared under it.
    pub points_compared: usize,
}

/// One compared pair of frames.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairResult {
    /// Index of the source frame.
    pub source: usize,
    /// Index of the later frame its points are moved into.
    pub target: usize,
    /// Fraction of the source's static points that land in the target (stored poses).
    pub overlap: f64,
    /// Median relative error of this pair (stored poses); `None` when nothing was compared.
    pub median_reprojection_error: Option<f64>,
}

/// What `tcod check` reports.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CheckReport {
    /// Number of frames in the sequence.
    pub frames: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// `"gt"` or `"depth"`: which depth was reprojected.
    pub depth_source: &'static str,
    /// The format of `depth/` (`"exr"`, `"npy"` or `"png"`).
    pub depth_format: String,
    /// Whether the sequence has `gt/`.
    pub has_gt: bool,
    /// Whether the sequence has `flow/`.
    pub has_flow: bool,
    /// Whether the sequence has `dynamic/`.
    pub has_dynamic: bool,
    /// Median relative error `|z − d| / d` with the stored poses; `None` when nothing could be
    /// compared (one frame, no overlap, no valid depth).
    pub median_reprojection_error: Option<f64>,
    /// Number of frame pairs compared.
    pub pairs_used: usize,
    /// Number of points compared with the stored poses, over all pairs.
    pub points_compared: usize,
    /// Every compared pair.
    pub pairs: Vec<PairResult>,
    /// Every pose hypothesis, the stored one first.
    pub hypotheses: Vec<HypothesisResult>,
    /// The depth-unit and focal-length reinterpretations (stored poses).
    pub camera_hypotheses: Vec<units::CameraHypothesisResult>,
    /// Input depth against ground truth, per frame; `None` without gt/.
    pub ground_truth_ratio: Option<units::GroundTruthRatio>,
    /// The comparison of `flow/` with the rigid flow; `None` without flow.
    pub flow: Option<FlowReport>,
    /// Empty when all is well.
    pub warnings: Vec<String>,
}

/// Depth and dynamic mask of one frame.
struct FrameDepth {
    depth: DepthMap,
    dynamic: Option<Image<u8>>,
}

impl FrameDepth {
    fn is_static(&self, x: usize, y: usize) -> bool {
        self.dynamic
            .as_ref()
            .is_none_or(|mask| mask.get(x, y, 0) == 0)
    }

    fn valid_fraction(&self) -> f64 {
        let valid = self
            .depth
            .data()
            .iter()
            .filter(|&&d| is_valid_depth(d))
            .count();
        valid as f64 / self.depth.pixel_count().max(1) as f64
    }
}

/// Runs the reprojection check (see the module docs).
pub fn check_sequence(seq: &Sequence, options: &CheckOptions) -> Result<CheckReport, DataError> {
    check_sequence_with_progress(seq, options, &ProgressBar::hidden())
}

/// [`check_sequence`], advancing `progress` by one per verified frame and one per compared pair
/// (its length is set here).
pub fn check_sequence_with_progress(
    seq: &Sequence,
    options: &CheckOptions,
    progress: &ProgressBar,
) -> Result<CheckReport, DataError> {
    let frames = seq.frame_count();
    let sources = source_frames(frames, options.max_gap, options.max_pairs);
    progress.set_length((frames + sources.len()) as u64);
    seq.verify_with_progress(progress)?;
    let intrinsics = *seq.intrinsics();
    let (width, height) = seq.size();
    let mut warnings = Vec::new();

    // Each stored pose under every hypothesis (None where the reinterpretation is not rigid).
    let hypothesis_poses: Vec<Vec<Option<Pose>>> = PoseHypothesis::ALL
        .iter()
        .map(|h| seq.poses().iter().map(|p| h.reinterpret(p).ok()).collect())
        .collect();

    let mut loader = FrameLoader {
        seq,
        cache: BTreeMap::new(),
        thin_frames: Vec::new(),
        options,
    };
    let mut errors: Vec<Vec<f32>> = vec![Vec::new(); PoseHypothesis::ALL.len()];
    let mut camera_errors: Vec<Vec<f32>> = vec![Vec::new(); units::CameraHypothesis::ALL.len()];
    let mut pairs = Vec::new();
    let mut low_overlap_pairs = 0;
    let mut points_considered = 0;
    for source in sources {
        progress.inc(1);
        loader.evict_before(source);
        let points = {
            let frame = loader.get(source)?;
            static_camera_points(frame, &intrinsics, options.max_points_per_pair)
        };
        if points.is_empty() {
            continue;
        }
        points_considered += points.len();
        let stored = &hypothesis_poses[0];
        let (target, overlap) = choose_target(
            source,
            frames,
            &points,
            stored,
            &intrinsics,
            (width, height),
            options,
        );
        if overlap < options.min_overlap {
            low_overlap_pairs += 1;
        }
        let target_frame = loader.get(target)?;
        let mut pair_median = None;
        for (h, poses) in hypothesis_poses.iter().enumerate() {
            let (Some(from), Some(to)) = (poses[source], poses[target]) else {
                continue;
            };
            let motion = from.relative_to(&to);
            let mut pair_errors = relative_errors(
                &points,
                &motion,
                &intrinsics,
                target_frame,
                options.interpolation,
            );
            if h == 0 {
                pair_median = median(&mut pair_errors.clone());
            }
            errors[h].append(&mut pair_errors);
        }
        // Depth units and focal length, with the stored poses.
        if let (Some(from), Some(to)) = (hypothesis_poses[0][source], hypothesis_poses[0][target]) {
            let stored_motion = from.relative_to(&to);
            for (h, hypothesis) in units::CameraHypothesis::ALL.iter().enumerate() {
                let camera = hypothesis.intrinsics(&intrinsics);
                let moved = if camera == intrinsics {
                    None
                } else {
                    Some(static_camera_points(
                        loader.get(source)?,
                        &camera,
                        options.max_points_per_pair,
                    ))
                };
                let target_frame = loader.get(target)?;
                let mut found = relative_errors(
                    moved.as_deref().unwrap_or(&points),
                    &hypothesis.motion(&stored_motion),
                    &camera,
                    target_frame,
                    options.interpolation,
                );
                camera_errors[h].append(&mut found);
            }
        }
        pairs.push(PairResult {
            source,
            target,
            overlap,
            median_reprojection_error: pair_median,
        });
    }

    let hypotheses: Vec<HypothesisResult> = PoseHypothesis::ALL
        .iter()
        .zip(errors.iter_mut())
        .map(|(&hypothesis, e)| HypothesisResult {
            hypothesis,
            points_compared: e.len(),
            median_reprojection_error: median(e),
        })
        .collect();
    let camera_hypotheses: Vec<units::CameraHypothesisResult> = units::CameraHypothesis::ALL
        .iter()
        .zip(camera_errors.iter_mut())
        .map(|(&hypothesis, e)| units::CameraHypothesisResult {
            hypothesis,
            points_compared: e.len(),
            median_reprojection_error: median(e),
        })
        .collect();
    let stored = &hypotheses[0];
    let median_reprojection_error = stored.median_reprojection_error;
    // Enough points to trust a median: `min_points`, or a quarter of what was tried when the
    // frames are too small to give that many.
    let enough_points = options.min_points.min(points_considered / 4).max(1);

    if frames < 2 {
        warnings.push("the sequence has one frame: the reprojection check needs two".to_string());
    } else if pairs.is_empty() {
        warnings.push(format!(
            "no frame has valid static depth to reproject (depth source: {})",
            depth_source(seq)
        ));
    } else if stored.points_compared < enough_points {
        warnings.push(format!(
            "too little overlap: only {} points of {} frame pairs landed on valid depth in the later frame \
             (wrong poses or intrinsics, or frames too far apart)",
            stored.points_compared,
            pairs.len()
        ));
    }
    if low_overlap_pairs > 0 && !pairs.is_empty() {
        warnings.push(format!(
            "{low_overlap_pairs} of {} frame pairs overlap by less than {:.0}% at every gap tried",
            pairs.len(),
            options.min_overlap * 100.0
        ));
    }
    if !loader.thin_frames.is_empty() {
        let names: Vec<&str> = loader
            .thin_frames
            .iter()
            .take(5)
            .map(|&i| seq.frame_name(i))
            .collect();
        warnings.push(format!(
            "{} of the checked frames have fewer than {:.0}% valid depth pixels (e.g. {})",
            loader.thin_frames.len(),
            options.min_valid_fraction * 100.0,
            names.join(", ")
        ));
    }
    let default_max_error = if seq.has_gt() { 0.02 } else { 0.05 };
    let max_error = options.max_error.unwrap_or(default_max_error);
    let mut poses_pass = true;
    if let Some(named) = named_convention(&hypotheses, enough_points, options) {
        warnings.push(named);
        poses_pass = false;
    } else if let Some(named) = units::named_camera_hypothesis(
        median_reprojection_error,
        &camera_hypotheses,
        enough_points,
        // A reinterpretation is named only when it is good by the default standard: a laxer
        // --max-error accepts the stored values, it does not make a poor alternative plausible.
        max_error.min(default_max_error),
        options,
    ) {
        warnings.push(named);
        poses_pass = false;
    } else {
        let bad = match median_reprojection_error {
            Some(error) => error > max_error,
            None => frames >= 2 && !pairs.is_empty(),
        };
        if bad {
            let stored_text = median_reprojection_error
                .map_or("nothing comparable".to_string(), |e| {
                    format!("{:.1}%", e * 100.0)
                });
            let or_estimates = if seq.has_gt() {
                ""
            } else {
                ", or input depth that is inconsistent between frames (as per-frame monocular estimates are)"
            };
            warnings.push(format!(
                "the static scene does not reproject between frames: median relative depth error {stored_text} \
                 (above {:.0}%) and no other pose convention fits better; suspect wrong poses, wrong \
                 intrinsics or depth in the wrong units{or_estimates}",
                max_error * 100.0
            ));
            poses_pass = false;
        }
    }

    // Pairs far worse than the others name their frames (a one-frame error in a long sequence
    // barely moves the median).
    warnings.extend(outlying_pairs(seq, &pairs, max_error));
    let ground_truth_ratio = units::ground_truth_ratio(seq)?;
    if let Some(ratio) = &ground_truth_ratio {
        warnings.extend(units::ratio_warnings(ratio));
    }

    // Flow is judged against the poses, so only when they pass.
    let flow = flow::compare_flow(seq, &options.flow)?;
    if let (true, Some(warning)) = (
        poses_pass,
        flow.as_ref().and_then(|f| f.warning(&options.flow)),
    ) {
        warnings.push(warning);
    }

    Ok(CheckReport {
        frames,
        width,
        height,
        depth_source: depth_source(seq),
        depth_format: seq.depth_format().to_string(),
        has_gt: seq.has_gt(),
        has_flow: seq.has_flow(),
        has_dynamic: seq.has_dynamic(),
        median_reprojection_error,
        pairs_used: pairs.len(),
        points_compared: stored.points_compared,
        pairs,
        hypotheses,
        camera_hypotheses,
        ground_truth_ratio,
        flow,
        warnings,
    })
}

/// A warning naming the frame pairs whose error is above `max_error` and over 5× the median of
/// all pairs, or `None`.
fn outlying_pairs(seq: &Sequence, pairs: &[PairResult], max_error: f64) -> Option<String> {
    let mut medians: Vec<f32> = pairs
        .iter()
        .filter_map(|p| p.median_reprojection_error.map(|e| e as f32))
        .collect();
    let typical = median(&mut medians)?;
    let outliers: Vec<String> = pairs
        .iter()
        .filter(|p| {
            p.median_reprojection_error
                .is_some_and(|e| e > max_error && e > 5.0 * typical)
        })
        .map(|p| {
            format!(
                "{}→{} ({:.1}%)",
                seq.frame_name(p.source),
                seq.frame_name(p.target),
                100.0 * p.median_reprojection_error.unwrap_or(0.0)
            )
        })
        .collect();
    (!outliers.is_empty()).then(|| {
        format!(
            "{} frame pair(s) reproject far worse than the rest (median {:.2}%); check the depth \
             and poses of these frames: {}",
            outliers.len(),
            100.0 * typical,
            outliers.join(", ")
        )
    })
}

fn depth_source(seq: &Sequence) -> &'static str {
    if seq.has_gt() {
        "gt"
    } else {
        "depth"
    }
}

/// The warning naming a pose convention that explains the data much better than the stored one.
fn named_convention(
    hypotheses: &[HypothesisResult],
    enough_points: usize,
    options: &CheckOptions,
) -> Option<String> {
    let stored = hypotheses[0].median_reprojection_error;
    if stored.is_some_and(|e| e <= options.convention_floor) {
        return None;
    }
    let (best, error) = hypotheses[1..]
        .iter()
        .filter(|h| h.points_compared >= enough_points)
        .filter_map(|h| h.median_reprojection_error.map(|e| (h, e)))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    if stored.is_some_and(|s| error * options.convention_ratio > s) {
        return None;
    }
    let stored_text = stored.map_or("nothing comparable".to_string(), |e| {
        format!("{:.2}%", e * 100.0)
    });
    Some(format!(
        "{} (median reprojection error {:.2}% that way, {stored_text} as stored)",
        best.hypothesis.advice(),
        error * 100.0
    ))
}

/// Loads frames on demand and keeps those still needed (source frames only increase).
struct FrameLoader<'a> {
    seq: &'a Sequence,
    cache: BTreeMap<usize, FrameDepth>,
    thin_frames: Vec<usize>,
    options: &'a CheckOptions,
}

impl FrameLoader<'_> {
    fn get(&mut self, i: usize) -> Result<&FrameDepth, DataError> {
        if !self.cache.contains_key(&i) {
            let frame = load_frame_depth(self.seq, i)?;
            if frame.valid_fraction() < self.options.min_valid_fraction {
                self.thin_frames.push(i);
            }
            self.cache.insert(i, frame);
        }
        Ok(&self.cache[&i])
    }

    fn evict_before(&mut self, first_needed: usize) {
        self.cache = self.cache.split_off(&first_needed);
    }
}

/// The depth the check uses for frame `i` (ground truth when present) and its dynamic mask.
fn load_frame_depth(seq: &Sequence, i: usize) -> Result<FrameDepth, DataError> {
    let depth = match seq.read_gt(i)? {
        Some(gt) => gt,
        None => seq.read_depth(i)?,
    };
    Ok(FrameDepth {
        depth,
        dynamic: seq.read_dynamic(i)?,
    })
}

/// Up to `max_pairs` source frames, spread evenly over those that have at least half the
/// longest possible gap (`min(max_gap, frames − 1)`) of frames after them: the last frames could
/// only be compared over short gaps, where a wrong convention hides in the depth noise.
fn source_frames(frames: usize, max_gap: usize, max_pairs: usize) -> Vec<usize> {
    if frames < 2 || max_pairs == 0 {
        return Vec::new();
    }
    let longest = max_gap.clamp(1, frames - 1);
    let last = frames - 1 - longest.div_ceil(2);
    if last < max_pairs {
        return (0..=last).collect();
    }
    let mut sources: Vec<usize> = (0..max_pairs)
        .map(|k| ((k as f64 * last as f64) / (max_pairs - 1).max(1) as f64).round() as usize)
        .collect();
    sources.dedup();
    sources
}

/// Camera-space points of the valid static pixels, every k-th so at most `max_points`.
fn static_camera_points(
    frame: &FrameDepth,
    intrinsics: &Intrinsics,
    max_points: usize,
) -> Vec<Vector3<f64>> {
    let points: Vec<Vector3<f64>> = backproject(&frame.depth, intrinsics, &Pose::identity())
        .into_iter()
        .filter(|p| frame.is_static(p.x, p.y))
        .map(|p| p.world)
        .collect();
    let step = points.len().div_ceil(max_points.max(1)).max(1);
    points.into_iter().step_by(step).collect()
}

fn transform(m: &Matrix4<f64>, p: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(0, 0)] * p.x + m[(0, 1)] * p.y + m[(0, 2)] * p.z + m[(0, 3)],
        m[(1, 0)] * p.x + m[(1, 1)] * p.y + m[(1, 2)] * p.z + m[(1, 3)],
        m[(2, 0)] * p.x + m[(2, 1)] * p.y + m[(2, 2)] * p.z + m[(2, 3)],
    )
}

/// Pixel coordinates and z of a camera point of the source in the target image, if inside.
fn land(
    p: &Vector3<f64>,
    motion: &Matrix4<f64>,
    intrinsics: &Intrinsics,
    (width, height): (usize, usize),
) -> Option<(f64, f64, f64)> {
    let (u, v, z) = intrinsics.project(&transform(motion, p))?;
    let inside = u >= -0.5 && v >= -0.5 && u < width as f64 - 0.5 && v < height as f64 - 0.5;
    inside.then_some((u, v, z))
}

/// The farthest target within `max_gap` that keeps `min_overlap`, else the best-overlapping one.
fn choose_target(
    source: usize,
    frames: usize,
    points: &[Vector3<f64>],
    poses: &[Option<Pose>],
    intrinsics: &Intrinsics,
    size: (usize, usize),
    options: &CheckOptions,
) -> (usize, f64) {
    let farthest = (source + options.max_gap.max(1)).min(frames - 1);
    let mut best = (source + 1, -1.0);
    for target in (source + 1..=farthest).rev() {
        let overlap = match (poses[source], poses[target]) {
            (Some(from), Some(to)) => {
                let motion = from.relative_to(&to);
                let landed = points
                    .par_iter()
                    .filter(|p| land(p, &motion, intrinsics, size).is_some())
                    .count();
                landed as f64 / points.len() as f64
            }
            _ => 0.0,
        };
        if overlap >= options.min_overlap {
            return (target, overlap);
        }
        if overlap > best.1 {
            best = (target, overlap);
        }
    }
    (best.0, best.1.max(0.0))
}

/// `|z − d| / d` for every source point that lands on valid static depth of the target.
fn relative_errors(
    points: &[Vector3<f64>],
    motion: &Matrix4<f64>,
    intrinsics: &Intrinsics,
    target: &FrameDepth,
    interpolation: Interpolation,
) -> Vec<f32> {
    let size = target.depth.size();
    points
        .par_iter()
        .filter_map(|p| {
            let (u, v, z) = land(p, motion, intrinsics, size)?;
            let (x, y) = (u.round() as usize, v.round() as usize);
            if !target.is_static(x, y) {
                return None;
            }
            let d = match interpolation {
                Interpolation::Nearest => {
                    Some(target.depth.get(x, y, 0)).filter(|&d| is_valid_depth(d))
                }
                Interpolation::Bilinear => sample_depth(&target.depth, u, v),
            }? as f64;
            Some(((z - d).abs() / d) as f32)
        })
        .collect()
}

/// The median (mean of the two middle values for even counts); `None` when empty.
pub(crate) fn median(values: &mut [f32]) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let (_, &mut upper, _) = values.select_nth_unstable_by(n / 2, f32::total_cmp);
    if n % 2 == 1 {
        return Some(upper as f64);
    }
    let lower = values[..n / 2]
        .iter()
        .copied()
        .fold(f32::NEG_INFINITY, f32::max);
    Some((lower as f64 + upper as f64) / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn source_frames_are_spread_evenly() {
        assert_eq!(source_frames(1, 30, 10), Vec::<usize>::new());
        assert_eq!(source_frames(2, 30, 10), vec![0]);
        // Frames 0..=5 have at least 6 of the 11 possible frames after them.
        assert_eq!(source_frames(12, 30, 64), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(source_frames(4, 1, 10), vec![0, 1, 2]);
        assert_eq!(source_frames(101, 4, 3), vec![0, 49, 98]);
    }

    #[test]
    fn hypotheses_undo_their_own_mistakes() {
        let rotation = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.1).into_inner();
        let truth = Pose::from_rotation_translation(rotation, Vector3::new(0.5, 0.1, -1.0));
        let as_c2w = Pose::from_world_to_camera(*truth.camera_to_world()).unwrap();
        let back = PoseHypothesis::CameraToWorld.reinterpret(&as_c2w).unwrap();
        assert!(
            (back.world_to_camera() - truth.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
        let gl = tcod_geometry::camera::opengl_to_opencv_axes() * truth.world_to_camera();
        let back = PoseHypothesis::OpenGlWorldToCamera
            .reinterpret(&Pose::from_world_to_camera(gl).unwrap())
            .unwrap();
        assert!(
            (back.world_to_camera() - truth.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
        let gl_c2w = tcod_geometry::camera::pose_to_opengl_camera_to_world(&truth);
        let back = PoseHypothesis::OpenGlCameraToWorld
            .reinterpret(&Pose::from_world_to_camera(gl_c2w).unwrap())
            .unwrap();
        assert!(
            (back.world_to_camera() - truth.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
    }
}
