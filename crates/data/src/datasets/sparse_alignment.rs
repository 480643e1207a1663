//! Monocular depth of unknown scale made metric by sparse points (`--align sparse`), with no
//! ground truth read anywhere on the way.
//!
//! For each frame the points it observes (a COLMAP model's tracks, or every point of a
//! world-coordinate point file that projects into the image in front of the camera) are
//! projected with the frame's pose; the estimate's inverse depth at each point's nearest pixel
//! (x) against the point's inverse depth (y) gives a robust least-squares scale and shift
//! ([`tcod_geometry::robust_fit`]: outliers rejected). Frames with fewer usable points than the
//! minimum are named and, as the user chooses, left unscaled or dropped. The per-frame fits can
//! be smoothed over time (a centred moving median of scale and shift over the fitted frames).
//! [`SparselyAligned`] is the data set with its estimate replaced by the aligned one, and its
//! [`SparseAlignmentReport`] holds every frame's fit and residuals (written beside the
//! converted sequence as `sparse_alignment.json`).

use super::estimated::EstimatedDepth;
use super::{DatasetFrame, DatasetSequence, DatasetSummary};
use crate::error::DataError;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tcod_geometry::alignment::ScaleShift;
use tcod_geometry::robust_fit::{fit_robust_scale_shift, RobustFitOptions};
use tcod_geometry::{is_valid_depth, DepthMap, Intrinsics, Pose};

/// The file name of the report beside a converted sequence.
pub const REPORT_FILE: &str = "sparse_alignment.json";

/// What happens to a frame with too few points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BelowMinimum {
    /// Kept with its estimate as it is (named in the summary).
    #[default]
    Keep,
    /// Left out of the sequence (named in the summary).
    Drop,
}

/// How the estimate is aligned to the points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SparseAlignOptions {
    /// Outlier rejection and the minimum number of points (and inliers) per frame.
    pub fit: RobustFitOptions,
    /// What happens to a frame with too few points.
    pub below_minimum: BelowMinimum,
    /// Half-width, in fitted frames, of the moving median over time; 0 = per frame only.
    pub smoothing: usize,
}

impl Default for SparseAlignOptions {
    fn default() -> Self {
        Self {
            fit: RobustFitOptions::default(),
            below_minimum: BelowMinimum::Keep,
            smoothing: 0,
        }
    }
}

/// The sparse points, in the data set's world coordinates and unit.
#[derive(Clone, Debug)]
pub enum SparsePoints {
    /// Per frame, the points its image observes (a COLMAP model's tracks).
    Observed(Vec<Vec<[f64; 3]>>),
    /// One cloud; a frame uses the points that project into it in front of the camera.
    World(Vec<[f64; 3]>),
}

impl SparsePoints {
    /// Reads a point file in world coordinates: COLMAP `points3D.{txt,bin}` (tracks ignored),
    /// a PLY of points, or text with `X Y Z` first on each line (`#` comments).
    pub fn read_world(path: &Path) -> Result<Self, DataError> {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or_default()
            .to_ascii_lowercase();
        let points: Vec<[f64; 3]> = if name.starts_with("points3D") {
            super::colmap_points::read_points(path)?
                .into_iter()
                .map(|p| p.position)
                .collect()
        } else if ext == "ply" {
            crate::formats::ply::read_ply(path)?
                .into_iter()
                .map(|p| p.position.map(f64::from))
                .collect()
        } else {
            let text = super::text::read_text(path)?;
            let mut points = Vec::new();
            for (i, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') {
                    continue;
                }
                let tokens: Vec<&str> = line.split_whitespace().collect();
                if tokens.len() < 3 {
                    return Err(DataError::invalid(
                        path,
                        format!("line {}: expected X Y Z", i + 1),
                    ));
                }
                let mut p = [0.0; 3];
                for (v, t) in p.iter_mut().zip(&tokens) {
                    *v = super::text::number(path, i + 1, t)?;
                }
                points.push(p);
            }
            points
        };
        if points.is_empty() {
            return Err(DataError::invalid(path, "the point file holds no points"));
        }
        Ok(Self::World(points))
    }
}

/// What became of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameStatus {
    /// Scaled and shifted by its fit.
    Aligned,
    /// Too few points: the estimate kept as it is.
    Unscaled,
    /// Too few points: left out.
    Dropped,
}

/// One frame's fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameFit {
    /// The frame's name.
    pub name: String,
    /// What became of the frame.
    pub status: FrameStatus,
    /// Points in the image, in front of the camera, on a valid estimate.
    pub points: usize,
    /// Of [`FrameFit::points`], those the robust fit kept.
    pub inliers: usize,
    /// `1/d' = scale/d + shift` as fitted for this frame (before smoothing).
    pub fitted: Option<ScaleShift>,
    /// What was applied (after smoothing).
    pub applied: Option<ScaleShift>,
    /// RMS of the inliers' inverse-depth residuals, 1/unit.
    pub rms_inverse_residual: Option<f64>,
    /// Median over the inliers of |aligned depth − point depth| / point depth.
    pub median_relative_residual: Option<f64>,
}

/// Every frame's fit, for the summary and `sparse_alignment.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SparseAlignmentReport {
    /// The alignment method, `"sparse"`.
    pub method: String,
    /// The options the alignment ran with.
    pub options: SparseAlignOptions,
    /// Every frame of the data set, in order.
    pub frames: Vec<FrameFit>,
}

impl SparseAlignmentReport {
    /// Writes the report as JSON.
    pub fn write(&self, path: &Path) -> Result<(), DataError> {
        let text = serde_json::to_string_pretty(self).map_err(|error| DataError::Json {
            path: path.to_path_buf(),
            error,
        })?;
        std::fs::write(path, text).map_err(|e| DataError::io(path, e))
    }
}

/// The `(x, y)` samples of one frame: the estimate's inverse depth at each point's nearest
/// pixel, and the point's inverse depth.
pub fn point_samples(
    estimate: &DepthMap,
    intrinsics: &Intrinsics,
    pose: &Pose,
    points: &[[f64; 3]],
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (w, h) = estimate.size();
    let (mut x, mut y, mut z) = (Vec::new(), Vec::new(), Vec::new());
    for p in points {
        let camera = pose.world_to_camera_point(&Vector3::new(p[0], p[1], p[2]));
        let Some((u, v, depth)) = intrinsics.project(&camera) else {
            continue;
        };
        let (u, v) = (u.round(), v.round());
        if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
            continue;
        }
        let d = estimate.get(u as usize, v as usize, 0);
        if is_valid_depth(d) {
            x.push(1.0 / d as f64);
            y.push(1.0 / depth);
            z.push(depth);
        }
    }
    (x, y, z)
}

/// Applies `1/d' = scale/d + shift`; invalid inputs and non-positive results give 0.
pub fn apply_fit(estimate: &DepthMap, fit: &ScaleShift) -> DepthMap {
    estimate.map(|&d| {
        if !is_valid_depth(d) {
            return 0.0;
        }
        let inverse = fit.apply(1.0 / d as f64);
        let depth = (1.0 / inverse) as f32;
        if inverse > 0.0 && is_valid_depth(depth) {
            depth
        } else {
            0.0
        }
    })
}

/// The median of a few values.
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// A data set whose estimate is replaced by the sparsely aligned one.
pub struct SparselyAligned {
    inner: Box<dyn DatasetSequence>,
    estimated: EstimatedDepth,
    source: PathBuf,
    /// Indices into `inner` of the frames kept, with what is applied to each.
    kept: Vec<(usize, Option<ScaleShift>)>,
    report: SparseAlignmentReport,
    summary: DatasetSummary,
}

impl SparselyAligned {
    /// Fits every frame of `inner` (its estimate from `estimated`) to `points`.
    pub fn new(
        inner: Box<dyn DatasetSequence>,
        estimated: EstimatedDepth,
        points: &SparsePoints,
        options: SparseAlignOptions,
    ) -> Result<Self, DataError> {
        let n = inner.frame_count();
        if let SparsePoints::Observed(per_frame) = points {
            assert_eq!(per_frame.len(), n, "one list of observed points per frame");
        }
        let source = PathBuf::from(&inner.summary().description);
        let size = inner.size();
        let intrinsics = inner.intrinsics();
        let mut frames = Vec::with_capacity(n);
        for index in 0..n {
            let name = inner.frame_name(index).to_string();
            let frame = inner.read_frame(index)?;
            let estimate = estimated.depth_for(&source, &name, index, &frame, size)?;
            let pose = inner.pose(index);
            let (x, y, z) = match points {
                SparsePoints::Observed(per_frame) => {
                    point_samples(&estimate, &intrinsics, &pose, &per_frame[index])
                }
                SparsePoints::World(all) => point_samples(&estimate, &intrinsics, &pose, all),
            };
            let fit = fit_robust_scale_shift(&x, &y, &options.fit);
            let median_relative_residual = fit.map(|fit| {
                let relative: Vec<f64> = x
                    .iter()
                    .zip(&z)
                    .map(|(&x, &z)| (1.0 / fit.fit.apply(x) - z).abs() / z)
                    .collect();
                // The inliers are (nearly exactly) the samples with the smallest residuals.
                let mut relative = relative;
                relative.sort_by(f64::total_cmp);
                median(relative[..fit.inliers.max(1)].to_vec())
            });
            frames.push(FrameFit {
                name,
                status: match (fit, options.below_minimum) {
                    (Some(_), _) => FrameStatus::Aligned,
                    (None, BelowMinimum::Keep) => FrameStatus::Unscaled,
                    (None, BelowMinimum::Drop) => FrameStatus::Dropped,
                },
                points: x.len(),
                inliers: fit.map_or(0, |f| f.inliers),
                fitted: fit.map(|f| f.fit),
                applied: fit.map(|f| f.fit),
                rms_inverse_residual: fit.map(|f| f.rms_residual),
                median_relative_residual,
            });
        }
        if options.smoothing > 0 {
            let fitted: Vec<(usize, ScaleShift)> = frames
                .iter()
                .enumerate()
                .filter_map(|(i, f)| f.fitted.map(|fit| (i, fit)))
                .collect();
            for (k, &(i, _)) in fitted.iter().enumerate() {
                let window = &fitted[k.saturating_sub(options.smoothing)
                    ..(k + options.smoothing + 1).min(fitted.len())];
                frames[i].applied = Some(ScaleShift {
                    scale: median(window.iter().map(|(_, f)| f.scale).collect()),
                    shift: median(window.iter().map(|(_, f)| f.shift).collect()),
                });
            }
        }
        let kept: Vec<(usize, Option<ScaleShift>)> = frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.status != FrameStatus::Dropped)
            .map(|(i, f)| (i, f.applied))
            .collect();
        let below: Vec<&str> = frames
            .iter()
            .filter(|f| f.status != FrameStatus::Aligned)
            .map(|f| f.name.as_str())
            .collect();
        if kept.is_empty() {
            return Err(DataError::invalid(
                &source,
                format!(
                    "sparse alignment: no frame has {} usable points; every frame would be dropped",
                    options.fit.min_samples
                ),
            ));
        }
        let mut summary = inner.summary().clone();
        summary.frames = kept.len();
        summary.has_depth = true;
        let aligned: Vec<&FrameFit> = frames
            .iter()
            .filter(|f| f.status == FrameStatus::Aligned)
            .collect();
        let residuals: Vec<f64> = aligned
            .iter()
            .filter_map(|f| f.median_relative_residual)
            .collect();
        summary.notes.push(format!(
            "sparse alignment: {} of {} frames fitted to their points (scale and shift of inverse depth, outliers beyond {} robust σ rejected{}); median relative depth residual per frame {}",
            aligned.len(),
            n,
            options.fit.threshold,
            if options.smoothing > 0 {
                format!(", moving median over ±{} frames", options.smoothing)
            } else {
                String::new()
            },
            if residuals.is_empty() {
                "n/a".into()
            } else {
                format!(
                    "{:.2}% (median), {:.2}% (worst)",
                    100.0 * median(residuals.clone()),
                    100.0 * residuals.iter().copied().fold(0.0, f64::max)
                )
            }
        ));
        if !below.is_empty() {
            summary.warnings.push(format!(
                "sparse alignment: {} frames have fewer than {} usable points and were {}: {}",
                below.len(),
                options.fit.min_samples,
                match options.below_minimum {
                    BelowMinimum::Keep => "left unscaled",
                    BelowMinimum::Drop => "dropped",
                },
                below.join(", ")
            ));
        }
        Ok(Self {
            inner,
            estimated,
            source,
            kept,
            report: SparseAlignmentReport {
                method: "sparse".into(),
                options,
                frames,
            },
            summary,
        })
    }

    /// Every frame's fit and residuals.
    pub fn report(&self) -> &SparseAlignmentReport {
        &self.report
    }
}

impl DatasetSequence for SparselyAligned {
    fn summary(&self) -> &DatasetSummary {
        &self.summary
    }

    fn frame_count(&self) -> usize {
        self.kept.len()
    }

    fn size(&self) -> (usize, usize) {
        self.inner.size()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.inner.intrinsics()
    }

    fn frame_name(&self, index: usize) -> &str {
        self.inner.frame_name(self.kept[index].0)
    }

    fn pose(&self, index: usize) -> Pose {
        self.inner.pose(self.kept[index].0)
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let (inner_index, fit) = self.kept[index];
        let mut frame = self.inner.read_frame(inner_index)?;
        let name = self.inner.frame_name(inner_index).to_string();
        let estimate =
            self.estimated
                .depth_for(&self.source, &name, inner_index, &frame, self.size())?;
        frame.depth = Some(match fit {
            Some(fit) => apply_fit(&estimate, &fit),
            None => estimate,
        });
        Ok(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_geometry::Image;

    #[test]
    fn samples_come_from_the_nearest_pixel_of_points_in_view() {
        let k = Intrinsics::new(10.0, 10.0, 4.5, 3.5).unwrap();
        let estimate = Image::from_fn(10, 8, 1, |x, _, _| 1.0 + x as f32);
        let points = [
            [0.0, 0.0, 2.0],  // pixel (4.5, 3.5) → rounds to (5, 4) (half away from zero)
            [-0.9, 0.0, 2.0], // pixel (0, 3.5)
            [5.0, 0.0, 2.0],  // outside the image
            [0.0, 0.0, -1.0], // behind the camera
        ];
        let (x, y, z) = point_samples(&estimate, &k, &Pose::identity(), &points);
        assert_eq!(x, vec![1.0 / 6.0, 1.0]);
        assert_eq!(y, vec![0.5, 0.5]);
        assert_eq!(z, vec![2.0, 2.0]);
        let aligned = apply_fit(
            &estimate,
            &ScaleShift {
                scale: 2.0,
                shift: -0.5,
            },
        );
        // 1/d' = 2/1 − 0.5 = 1.5 at x = 0; 2/10 − 0.5 < 0 at x = 9: invalid.
        assert!((aligned.get(0, 0, 0) - 1.0 / 1.5).abs() < 1e-6);
        assert_eq!(aligned.get(9, 0, 0), 0.0);
    }
}
