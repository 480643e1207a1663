//! The splat renderer (docs/method.md §1 step 1): points with colour and confidence → depth, colour and
//! confidence images. It is the project's only renderer of point clouds; the prior of the
//! online fusion and the ground-truth reprojection of the training data both come from here.
//!
//! The stages, in order:
//! 1. **Culling**: points whose camera z lies outside `[z_near, z_far]` (so everything behind
//!    the camera) or whose confidence is below `min_confidence` (or NaN) are dropped.
//! 2. **Z-buffer at supersampling `s`**: each point goes to the nearest pixel centre of the
//!    `s·W × s·H` grid; per fine pixel the front-most point wins (smaller z, then higher
//!    confidence, then lower point index: one total order, so the result is deterministic
//!    whatever the thread count).
//! 3. **Reduction**: each `s×s` block becomes one output pixel holding the front-most of its
//!    samples under the same order.
//! 4. **Hole filling and background removal** after Rosenthal & Linsen (2008), repeated
//!    `hole_filling_iterations` times. Around a pixel take the eight one-sided 3×3 masks: left
//!    column, right column, top row, bottom row, and the four corner "L"s (e.g. top-left = the
//!    top-left, top-middle and middle-left cells). Neighbours outside the image count as empty.
//!    - A *hole* is an empty pixel where every mask holds an occupied neighbour (it is enclosed
//!      on all sides); pixels at a silhouette (some side empty) stay empty.
//!    - A *background point* is an occupied pixel where every mask holds a neighbour that is
//!      clearly nearer: `z_neighbour < z_pixel · (1 / (1 + background_ratio))`. It is a point of a
//!      farther surface seen through a gap in a nearer one.
//!    - Both are replaced by their **nearest occupied 3×3 neighbour** (depth, colour and
//!      confidence of that one point, ties by the order of stage 2). The release max-pools; we
//!      take the front-most neighbour instead of a per-channel maximum so that depth, colour and
//!      confidence stay those of one real sample (a per-channel max would pair the depth of one
//!      point with the colour of another, and max-pooling depth would pick the *farthest*
//!      neighbour, i.e. pull background into holes of a foreground surface). Taking the
//!      nearest is what max-pooling *inverse* depth gives, the quantity the networks see.
//!
//!    Each iteration decides every pixel from the state at its start (so it is deterministic
//!    and parallel); iterations stop early when one changes nothing.
//!
//! Cost (`tcod bench splat`, 1,000,000 uniformly random points into 512×512, s = 1, both
//! threads of the project's 2-core machine): 5–6 ms per call when the machine is quiet.
//! About 2 ms projecting and binning (vectorised, see `raster/chunk.rs`), 1 ms Z-buffering,
//! 1.6 ms of hole filling (random depths make about half the pixels background points) and
//! 1.3 ms gathering colours and confidences of random points (cache misses). The host's
//! other tenants can slow every figure by up to ~1.8×, the memory-bound stages most.
//! Scratch memory is pooled between calls.

use crate::association::NO_POINT;
use crate::camera::{Intrinsics, Pose};
use crate::hole_filling;
use crate::image::{DepthMap, Image};
use crate::raster::{self, ConfidenceRule, Projector, EMPTY};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Points to render, structure of arrays; world coordinates (f32), colours RGB in 0–1.
#[derive(Clone, Copy, Debug)]
pub struct SplatPoints<'a> {
    pub positions: &'a [[f32; 3]],
    pub colours: &'a [[f32; 3]],
    pub confidences: &'a [f32],
}

/// Errors of splat inputs that come from users or files.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SplatError {
    #[error("point arrays differ in length: {positions} positions, {colours} colours, {confidences} confidences")]
    LengthMismatch {
        positions: usize,
        colours: usize,
        confidences: usize,
    },
    #[error("{0} points is more than the renderer can index (at most u32::MAX - 1)")]
    TooManyPoints(usize),
    #[error("supersampling factor must be 1 to {MAX_SUPERSAMPLING}, got {0}")]
    BadSupersampling(usize),
    #[error(
        "z range must satisfy 0 < z_near < z_far (both finite), got z_near={z_near} z_far={z_far}"
    )]
    BadDepthRange { z_near: f32, z_far: f32 },
    #[error("background_ratio must be finite and non-negative, got {0}")]
    BadBackgroundRatio(f32),
}

impl<'a> SplatPoints<'a> {
    /// Checks that the three arrays have one entry per point.
    pub fn new(
        positions: &'a [[f32; 3]],
        colours: &'a [[f32; 3]],
        confidences: &'a [f32],
    ) -> Result<Self, SplatError> {
        let points = Self {
            positions,
            colours,
            confidences,
        };
        points.validate()?;
        Ok(points)
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    pub fn validate(&self) -> Result<(), SplatError> {
        let (p, c, w) = (
            self.positions.len(),
            self.colours.len(),
            self.confidences.len(),
        );
        if p != c || p != w {
            return Err(SplatError::LengthMismatch {
                positions: p,
                colours: c,
                confidences: w,
            });
        }
        if p >= NO_POINT as usize {
            return Err(SplatError::TooManyPoints(p));
        }
        Ok(())
    }
}

/// The largest supersampling factor: the fine grid holds 8 bytes per sample, so `s = 8`
/// already renders a 1920×1080 frame into 1 GiB (the release uses 1 and 2).
pub const MAX_SUPERSAMPLING: usize = 8;

/// Parameters of [`splat`]; the defaults are the release's prior render.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplatConfig {
    /// Supersampling factor `s`: render at `s·W × s·H`, keep the front-most sample per `s×s`
    /// block. The release renders the prior at 1.
    pub supersampling: usize,
    /// Points nearer than this (camera z, metres) are culled.
    pub z_near: f32,
    /// Points farther than this are culled.
    pub z_far: f32,
    /// Points with a confidence below this are culled; 0 keeps every point.
    pub min_confidence: f32,
    /// Passes of hole filling and background removal (0 turns both off).
    pub hole_filling_iterations: usize,
    /// A neighbour is "clearly nearer" than a pixel when `z_n < z · (1 / (1 + background_ratio))`.
    /// The default 0.1 (10 % of the depth) sits well above the depth change between adjacent
    /// pixels of any surface not seen at a grazing angle, and well below the jump to a
    /// background seen through a gap.
    pub background_ratio: f32,
}

impl Default for SplatConfig {
    fn default() -> Self {
        Self {
            supersampling: 1,
            z_near: 0.1,
            z_far: 1000.0,
            min_confidence: 0.0,
            hole_filling_iterations: 2,
            background_ratio: 0.1,
        }
    }
}

impl SplatConfig {
    pub fn validate(&self) -> Result<(), SplatError> {
        if !(1..=MAX_SUPERSAMPLING).contains(&self.supersampling) {
            return Err(SplatError::BadSupersampling(self.supersampling));
        }
        let (z_near, z_far) = (self.z_near, self.z_far);
        if !(z_near.is_finite() && z_far.is_finite() && z_near > 0.0 && z_near < z_far) {
            return Err(SplatError::BadDepthRange { z_near, z_far });
        }
        if !(self.background_ratio.is_finite() && self.background_ratio >= 0.0) {
            return Err(SplatError::BadBackgroundRatio(self.background_ratio));
        }
        Ok(())
    }
}

/// The rendered images, all `W × H`.
#[derive(Clone, Debug, PartialEq)]
pub struct SplatOutput {
    /// Camera z in metres, 0 where empty.
    pub depth: DepthMap,
    /// RGB, 0 where empty.
    pub colour: Image<f32>,
    /// Point confidence, 0 where empty.
    pub confidence: Image<f32>,
}

/// Renders `points` into a `width × height` camera. See the module documentation for the
/// exact rule.
///
/// # Panics
/// When `points` or `config` fail their `validate()` (a caller bug: validate user input first),
/// or when the supersampled grid `s·W × s·H` has 2^32 - 1 pixels or more or a side over 2^24.
pub fn splat(
    points: &SplatPoints,
    intrinsics: &Intrinsics,
    pose: &Pose,
    width: usize,
    height: usize,
    config: &SplatConfig,
) -> SplatOutput {
    if let Err(error) = points.validate().and_then(|()| config.validate()) {
        panic!("splat: {error}");
    }
    let projector = Projector::new(
        intrinsics,
        pose,
        width,
        height,
        config.supersampling,
        config.z_near,
        config.z_far,
    );
    let rule = ConfidenceRule {
        confidences: points.confidences,
        minimum: config.min_confidence,
    };
    let mut scratch = raster::Scratch::take();
    raster::rasterise(&projector, points.positions, Some(rule), None, &mut scratch);
    let raster::Scratch { slots, keys, .. } = &mut scratch;
    raster::reduce_blocks(&projector, slots, Some(points.confidences), keys);
    hole_filling::fill_holes(
        &mut scratch,
        width,
        height,
        config.hole_filling_iterations,
        config.background_ratio,
        points.confidences,
    );
    let keys = &scratch.keys;
    let output = gather(keys, width, height, points);
    scratch.give_back();
    output
}

/// Turns final keys into the output images, in one parallel pass (the zeroed buffers come
/// from `calloc`, so untouched zero pages cost nothing until this pass writes them).
fn gather(keys: &[u64], width: usize, height: usize, points: &SplatPoints) -> SplatOutput {
    let mut depth = Image::new(width, height, 1);
    let mut colour = Image::new(width, height, 3);
    let mut confidence = Image::new(width, height, 1);
    depth
        .data_mut()
        .par_iter_mut()
        .zip(colour.data_mut().par_chunks_mut(3))
        .zip(confidence.data_mut().par_iter_mut())
        .zip(keys.par_iter())
        .with_min_len(4096)
        .for_each(|(((z, rgb), w), &k)| {
            if k != EMPTY {
                let index = raster::key_index(k) as usize;
                *z = raster::key_depth(k);
                rgb.copy_from_slice(&points.colours[index]);
                *w = points.confidences[index];
            }
        });
    SplatOutput {
        depth,
        colour,
        confidence,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::projection::backproject;
    use nalgebra::{Point3, Rotation3, Vector3};

    /// Owned point arrays for tests.
    struct Cloud {
        positions: Vec<[f32; 3]>,
        colours: Vec<[f32; 3]>,
        confidences: Vec<f32>,
    }

    impl Cloud {
        fn new() -> Self {
            Self {
                positions: Vec::new(),
                colours: Vec::new(),
                confidences: Vec::new(),
            }
        }

        fn push(&mut self, position: Vector3<f64>, colour: [f32; 3], confidence: f32) {
            self.positions
                .push([position.x as f32, position.y as f32, position.z as f32]);
            self.colours.push(colour);
            self.confidences.push(confidence);
        }

        fn points(&self) -> SplatPoints<'_> {
            SplatPoints::new(&self.positions, &self.colours, &self.confidences).unwrap()
        }

        /// The back-projection of `depth`; each point's colour encodes its source pixel.
        fn from_depth(depth: &DepthMap, k: &Intrinsics, pose: &Pose) -> Self {
            let mut cloud = Self::new();
            for p in backproject(depth, k, pose) {
                cloud.push(
                    p.world,
                    [p.x as f32, p.y as f32, 0.5],
                    1.0 + 0.01 * p.x as f32,
                );
            }
            cloud
        }
    }

    /// A camera at `(x, y, z)` looking at the origin region, with an odd principal point.
    fn camera(width: usize, height: usize) -> Intrinsics {
        Intrinsics::new(
            0.9 * width as f64,
            0.9 * width as f64,
            width as f64 / 2.0 - 0.3,
            height as f64 / 2.0 + 0.2,
        )
        .unwrap()
    }

    enum Surface {
        /// `normal · X = offset`.
        Plane {
            normal: Vector3<f64>,
            offset: f64,
        },
        Sphere {
            centre: Vector3<f64>,
            radius: f64,
        },
    }

    /// Analytic z-depth of the surface at continuous pixel coordinates `(u, v)` (ray cast).
    fn ray_depth(k: &Intrinsics, pose: &Pose, u: f64, v: f64, surface: &Surface) -> Option<f64> {
        // The camera-space ray with z = 1, so the ray parameter is the z-depth.
        let ray = k.unproject(u, v, 1.0);
        let direction = pose.rotation().transpose() * ray;
        let origin = pose.centre();
        let t = match surface {
            Surface::Plane { normal, offset } => {
                let t = (offset - normal.dot(&origin)) / normal.dot(&direction);
                (t > 0.0).then_some(t)?
            }
            Surface::Sphere { centre, radius } => {
                let oc = origin - centre;
                let (a, b, c) = (
                    direction.dot(&direction),
                    2.0 * oc.dot(&direction),
                    oc.dot(&oc) - radius * radius,
                );
                let disc = b * b - 4.0 * a * c;
                if disc < 0.0 {
                    return None;
                }
                let t = (-b - disc.sqrt()) / (2.0 * a);
                (t > 0.0).then_some(t)?
            }
        };
        Some(t)
    }

    fn analytic_depth(
        k: &Intrinsics,
        pose: &Pose,
        width: usize,
        height: usize,
        surface: &Surface,
    ) -> DepthMap {
        Image::from_fn(width, height, 1, |x, y, _| {
            ray_depth(k, pose, x as f64, y as f64, surface).unwrap_or(0.0) as f32
        })
    }

    fn no_fill() -> SplatConfig {
        SplatConfig {
            hole_filling_iterations: 0,
            ..SplatConfig::default()
        }
    }

    #[test]
    fn same_camera_reproduces_the_depth_map() {
        let (width, height) = (64, 48);
        let k = camera(width, height);
        let pose = Pose::look_at(
            Point3::new(0.4, -0.3, -3.0),
            Point3::new(0.0, 0.1, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let depth = Image::from_fn(width, height, 1, |x, y, _| {
            2.0 + 0.01 * x as f32 + 0.3 * (0.2 * y as f32).sin() + 0.1 * (0.3 * x as f32).cos()
        });
        let cloud = Cloud::from_depth(&depth, &k, &pose);
        for supersampling in [1, 2] {
            let config = SplatConfig {
                supersampling,
                ..SplatConfig::default()
            };
            let out = splat(&cloud.points(), &k, &pose, width, height, &config);
            for y in 1..height - 1 {
                for x in 1..width - 1 {
                    // The pixel shows its own point (exact colour identity) at its own depth.
                    assert_eq!(
                        out.colour.pixel(x, y),
                        &[x as f32, y as f32, 0.5],
                        "s={supersampling} ({x},{y})"
                    );
                    let (got, want) = (out.depth.get(x, y, 0), depth.get(x, y, 0));
                    assert!(
                        ((got - want) / want).abs() < 1e-5,
                        "s={supersampling} ({x},{y}): {got} vs {want}"
                    );
                    assert_eq!(out.confidence.get(x, y, 0), 1.0 + 0.01 * x as f32);
                }
            }
        }
    }

    /// Splats the back-projection of an analytic view from `pose_a` into `pose_b` and compares
    /// with the analytic view from `pose_b`:
    /// - every covered pixel shows the surface, at a depth within 1 % of the analytic depth at
    ///   its centre, except where the surface is so oblique that the analytic depth itself
    ///   changes by more than 1 % across the pixel (a point anywhere in the pixel rounds to
    ///   it): there the depth must lie within the analytic range over the pixel (over its 3×3
    ///   neighbourhood for pixels that hole filling gave a neighbour's sample);
    /// - pixels whose surface point camera a did not see, or saw only at a grazing angle (a
    ///   crescent at the limb of a sphere), may show another point a saw, behind that surface:
    ///   there the depth must not be in front of the surface;
    /// - nearly every pixel whose surface point camera a saw is covered.
    fn check_moved_camera(surface: &Surface, pose_a: &Pose, pose_b: &Pose, supersampling: usize) {
        let (width, height) = (128, 96);
        // A narrower field of view than [`camera`]: finer pixels on the surface, so that
        // fewer pixels are oblique at the 1 % level.
        let k = Intrinsics::new(192.0, 192.0, 63.7, 47.6).unwrap();
        let depth_a = analytic_depth(&k, pose_a, width, height, surface);
        let cloud = Cloud::from_depth(&depth_a, &k, pose_a);
        let config = SplatConfig {
            supersampling,
            ..SplatConfig::default()
        };
        let out = splat(&cloud.points(), &k, pose_b, width, height, &config);
        let unfilled = splat(
            &cloud.points(),
            &k,
            pose_b,
            width,
            height,
            &SplatConfig {
                hole_filling_iterations: 0,
                ..config
            },
        );
        let (mut covered, mut oblique, mut seen_by_a, mut seen_and_covered) = (0, 0, 0, 0);
        for y in 0..height {
            for x in 0..width {
                let got = out.depth.get(x, y, 0) as f64;
                let want = ray_depth(&k, pose_b, x as f64, y as f64, surface);
                // Did camera a see this pixel's surface point (inside its image, unoccluded)?
                let seen = want.is_some_and(|z| {
                    let world = pose_b.camera_to_world_point(&k.unproject(x as f64, y as f64, z));
                    crate::projection::project_world(&world, &k, pose_a).is_some_and(
                        |(u, v, za)| {
                            let inside = u >= 0.0
                                && v >= 0.0
                                && u <= (width - 1) as f64
                                && v <= (height - 1) as f64;
                            let visible = ray_depth(&k, pose_a, u, v, surface)
                                .is_some_and(|d| (d - za).abs() < 1e-6 * za);
                            // ...and sampled it densely: not at a grazing angle, where a's points
                            // lie far apart on the surface and farther points show between them.
                            let around = [(u - 0.5, v), (u + 0.5, v), (u, v - 0.5), (u, v + 0.5)]
                                .map(|(su, sv)| {
                                    ray_depth(&k, pose_a, su, sv, surface).unwrap_or(f64::INFINITY)
                                });
                            let dense = around.iter().all(|&d| (d - za).abs() < 0.02 * za);
                            inside && visible && dense
                        },
                    )
                });
                seen_by_a += seen as usize;
                seen_and_covered += (seen && got > 0.0) as usize;
                if got <= 0.0 {
                    continue;
                }
                covered += 1;
                let filled = got != unfilled.depth.get(x, y, 0) as f64;
                let reach = if filled { 6 } else { 2 };
                let footprint: Vec<f64> = (-reach..=reach)
                    .flat_map(|i| {
                        (-reach..=reach)
                            .map(move |j| (x as f64 + i as f64 / 4.0, y as f64 + j as f64 / 4.0))
                    })
                    .filter_map(|(u, v)| ray_depth(&k, pose_b, u, v, surface))
                    .collect();
                assert!(
                    !footprint.is_empty(),
                    "({x},{y}) covered at {got} where the surface is absent"
                );
                let lo = footprint.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = footprint.iter().copied().fold(0.0, f64::max);
                assert!(
                    got >= 0.99 * lo,
                    "s={supersampling} ({x},{y}): {got} in front of the surface [{lo}, {hi}]"
                );
                if !seen {
                    oblique += 1;
                    continue;
                }
                assert!(
                    got <= 1.01 * hi,
                    "s={supersampling} ({x},{y}): {got} behind the surface [{lo}, {hi}]"
                );
                match want {
                    Some(want)
                        if footprint.len() == (2 * reach as usize + 1).pow(2)
                            && hi <= 1.01 * lo =>
                    {
                        let error = (got - want).abs() / want;
                        assert!(
                            error < 0.01,
                            "s={supersampling} ({x},{y}): {got} vs analytic {want}"
                        );
                    }
                    _ => oblique += 1,
                }
            }
        }
        assert!(
            covered > 1000,
            "s={supersampling}: only {covered} pixels covered"
        );
        assert!(
            oblique * 2 < covered,
            "s={supersampling}: {oblique} of {covered} covered pixels are oblique"
        );
        assert!(
            seen_and_covered as f64 >= 0.97 * seen_by_a as f64,
            "s={supersampling}: {seen_and_covered} of the {seen_by_a} pixels camera a saw are covered"
        );
    }

    fn moved_poses() -> (Pose, Pose) {
        let up = Vector3::new(0.0, -1.0, 0.0);
        let a = Pose::look_at(Point3::new(0.0, 0.0, -4.0), Point3::new(0.0, 0.0, 0.0), up);
        // A known rigid motion: rotate about the scene by ~6° and translate a little.
        let motion = Rotation3::from_euler_angles(0.05, 0.1, 0.03).into_inner();
        let b = Pose::from_rotation_translation(
            motion * a.rotation(),
            motion * a.translation() + Vector3::new(0.15, -0.1, 0.2),
        );
        (a, b)
    }

    #[test]
    fn moved_camera_matches_an_analytic_plane() {
        let (a, b) = moved_poses();
        let plane = Surface::Plane {
            normal: Vector3::new(0.2, -0.1, -1.0).normalize(),
            offset: -1.0,
        };
        for s in [1, 2] {
            check_moved_camera(&plane, &a, &b, s);
        }
    }

    #[test]
    fn moved_camera_matches_an_analytic_sphere() {
        let (a, b) = moved_poses();
        let sphere = Surface::Sphere {
            centre: Vector3::new(0.1, 0.0, 0.5),
            radius: 0.8,
        };
        for s in [1, 2] {
            check_moved_camera(&sphere, &a, &b, s);
        }
    }

    /// One point per pixel centre of `k` at identity pose and depth `z`, for `pixels`.
    fn pixel_points(
        cloud: &mut Cloud,
        k: &Intrinsics,
        pixels: impl Iterator<Item = (usize, usize)>,
        z: f64,
        colour: [f32; 3],
    ) {
        for (x, y) in pixels {
            cloud.push(k.unproject(x as f64, y as f64, z), colour, 1.0);
        }
    }

    #[test]
    fn hole_filling_closes_cracks_without_growing_silhouettes() {
        let (width, height) = (48, 40);
        let k = camera(width, height);
        // A square 8..40 × 6..34 with a vertical and a horizontal one-pixel crack inside, and a
        // disc elsewhere in the image.
        let in_square = |x: usize, y: usize| (8..40).contains(&x) && (6..34).contains(&y);
        let crack = |x: usize, y: usize| {
            (x == 20 && (10..30).contains(&y)) || (y == 18 && (12..36).contains(&x))
        };
        let in_disc =
            |x: usize, y: usize| (x as f64 - 44.0).powi(2) + (y as f64 - 37.0).powi(2) <= 6.25;
        let mut cloud = Cloud::new();
        let all = (0..height).flat_map(|y| (0..width).map(move |x| (x, y)));
        pixel_points(
            &mut cloud,
            &k,
            all.clone()
                .filter(|&(x, y)| in_square(x, y) && !crack(x, y)),
            2.0,
            [1.0, 0.0, 0.0],
        );
        pixel_points(
            &mut cloud,
            &k,
            all.clone().filter(|&(x, y)| in_disc(x, y)),
            3.0,
            [0.0, 1.0, 0.0],
        );
        let unfilled = splat(
            &cloud.points(),
            &k,
            &Pose::identity(),
            width,
            height,
            &no_fill(),
        );
        assert_eq!(
            unfilled.depth.get(20, 15, 0),
            0.0,
            "the crack must be there before filling"
        );
        let out = splat(
            &cloud.points(),
            &k,
            &Pose::identity(),
            width,
            height,
            &SplatConfig::default(),
        );
        for (x, y) in all {
            let expected = if in_square(x, y) {
                2.0
            } else if in_disc(x, y) {
                3.0
            } else {
                0.0
            };
            let got = out.depth.get(x, y, 0);
            assert!(
                (got - expected).abs() < 1e-5,
                "({x},{y}): {got}, expected {expected}"
            );
            if crack(x, y) {
                assert_eq!(out.colour.pixel(x, y), &[1.0, 0.0, 0.0]);
                assert_eq!(out.confidence.get(x, y, 0), 1.0);
            }
        }
    }

    #[test]
    fn background_seen_through_a_gap_is_removed() {
        let (width, height) = (32, 32);
        let k = camera(width, height);
        let all = || (0..height).flat_map(|y| (0..width).map(move |x| (x, y)));
        let mut cloud = Cloud::new();
        // A far wall everywhere, a near square 4..20 with a one-pixel gap at (10, 10).
        pixel_points(&mut cloud, &k, all(), 5.0, [0.0, 0.0, 1.0]);
        let near =
            |x: usize, y: usize| (4..20).contains(&x) && (4..20).contains(&y) && (x, y) != (10, 10);
        pixel_points(
            &mut cloud,
            &k,
            all().filter(|&(x, y)| near(x, y)),
            1.0,
            [1.0, 1.0, 0.0],
        );
        let seen = splat(
            &cloud.points(),
            &k,
            &Pose::identity(),
            width,
            height,
            &no_fill(),
        );
        assert!(
            (seen.depth.get(10, 10, 0) - 5.0).abs() < 1e-5,
            "the gap must show the wall first"
        );
        let out = splat(
            &cloud.points(),
            &k,
            &Pose::identity(),
            width,
            height,
            &SplatConfig::default(),
        );
        assert!((out.depth.get(10, 10, 0) - 1.0).abs() < 1e-5);
        assert_eq!(out.colour.pixel(10, 10), &[1.0, 1.0, 0.0]);
        // The wall next to the square's silhouette is real background, not a gap: it stays.
        for (x, y) in all() {
            let expected = if near(x, y) || (x, y) == (10, 10) {
                1.0
            } else {
                5.0
            };
            assert!(
                (out.depth.get(x, y, 0) - expected).abs() < 1e-5,
                "({x},{y})"
            );
        }
        // With a threshold above the depth ratio the gap stays.
        let lenient = SplatConfig {
            background_ratio: 5.0,
            ..SplatConfig::default()
        };
        let kept = splat(
            &cloud.points(),
            &k,
            &Pose::identity(),
            width,
            height,
            &lenient,
        );
        assert!((kept.depth.get(10, 10, 0) - 5.0).abs() < 1e-5);
    }

    #[test]
    fn ties_and_culling_follow_the_documented_order() {
        let k = camera(16, 16);
        let mut cloud = Cloud::new();
        let p = k.unproject(5.0, 5.0, 2.0);
        cloud.push(p, [0.0; 3], 1.0); // 0: same depth as 1 and 2, lower confidence
        cloud.push(p, [1.0; 3], 3.0); // 1: wins the tie on confidence
        cloud.push(p, [2.0; 3], 3.0); // 2: same confidence as 1, higher index
        cloud.push(k.unproject(9.0, 9.0, 0.05), [3.0; 3], 1.0); // nearer than z_near
        cloud.push(k.unproject(9.0, 9.0, 2000.0), [4.0; 3], 1.0); // farther than z_far
        cloud.push(k.unproject(3.0, 3.0, 1.0), [5.0; 3], 0.2); // below min_confidence
        cloud.push(k.unproject(12.0, 3.0, 1.0), [6.0; 3], f32::NAN); // NaN confidence
        cloud.push(k.unproject(5.0, 5.0, -2.0), [7.0; 3], 9.0); // behind the camera
        let config = SplatConfig {
            min_confidence: 0.5,
            hole_filling_iterations: 0,
            ..SplatConfig::default()
        };
        let out = splat(&cloud.points(), &k, &Pose::identity(), 16, 16, &config);
        assert_eq!(out.colour.pixel(5, 5), &[1.0; 3]);
        assert_eq!(out.confidence.get(5, 5, 0), 3.0);
        assert_eq!(out.depth.data().iter().filter(|&&z| z > 0.0).count(), 1);
        // Without culling by confidence the low-confidence point shows.
        let keep_all = SplatConfig {
            hole_filling_iterations: 0,
            ..SplatConfig::default()
        };
        let out = splat(&cloud.points(), &k, &Pose::identity(), 16, 16, &keep_all);
        assert_eq!(out.colour.pixel(3, 3), &[5.0; 3]);
        assert_eq!(
            out.depth.get(12, 3, 0),
            0.0,
            "NaN confidence is always culled"
        );
    }

    #[test]
    fn supersampled_blocks_keep_their_front_most_sample() {
        let k = camera(8, 8);
        let mut cloud = Cloud::new();
        // Two points in the same output pixel (4, 4), a quarter pixel either side of its centre.
        cloud.push(k.unproject(3.75, 4.0, 3.0), [0.0; 3], 1.0);
        cloud.push(k.unproject(4.25, 4.0, 2.0), [1.0; 3], 1.0);
        for supersampling in [1, 2, 3] {
            let config = SplatConfig {
                supersampling,
                hole_filling_iterations: 0,
                ..SplatConfig::default()
            };
            let out = splat(&cloud.points(), &k, &Pose::identity(), 8, 8, &config);
            assert!(
                (out.depth.get(4, 4, 0) - 2.0).abs() < 1e-6,
                "s={supersampling}"
            );
            assert_eq!(out.depth.data().iter().filter(|&&z| z > 0.0).count(), 1);
        }
    }

    #[test]
    fn output_does_not_depend_on_the_thread_count() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let k = camera(40, 30);
        let mut cloud = Cloud::new();
        for _ in 0..60_000 {
            // Coarse depths make many exact ties; a few confidence values make ties there too.
            let z = 1.0 + rng.gen_range(0..8) as f64 * 0.25;
            let p = k.unproject(rng.gen_range(-2.0..42.0), rng.gen_range(-2.0..32.0), z);
            let confidence = rng.gen_range(0..3) as f32;
            cloud.push(p, [rng.gen(), rng.gen(), rng.gen()], confidence);
        }
        let pose = Pose::from_rotation_translation(
            Rotation3::from_euler_angles(0.01, 0.02, 0.0).into_inner(),
            Vector3::new(0.0, 0.0, 0.1),
        );
        let render = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let config = SplatConfig {
                    supersampling: 2,
                    ..SplatConfig::default()
                };
                let out = splat(&cloud.points(), &k, &pose, 40, 30, &config);
                let association = crate::association::associate(
                    &cloud.positions,
                    &k,
                    &pose,
                    40,
                    30,
                    2,
                    0.1,
                    1000.0,
                );
                (out, association)
            })
        };
        let (one, two, four) = (render(1), render(2), render(4));
        assert_eq!(one.0, two.0);
        assert_eq!(one.0, four.0);
        assert_eq!(one.1, two.1);
        assert_eq!(one.1, four.1);
    }

    #[test]
    fn reused_scratch_memory_does_not_leak_between_renders() {
        let k = camera(24, 16);
        let mut big = Cloud::new();
        pixel_points(
            &mut big,
            &k,
            (0..16).flat_map(|y| (0..24).map(move |x| (x, y))),
            2.0,
            [1.0; 3],
        );
        let mut small = Cloud::new();
        pixel_points(&mut small, &k, [(3, 4)].into_iter(), 1.5, [0.5; 3]);
        let empty = Cloud::new();
        let config = SplatConfig::default();
        // Run the renders on one thread so that they share the pooled scratch memory.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let (first, after_big, after_empty) = pool.install(|| {
            let first = splat(&small.points(), &k, &Pose::identity(), 24, 16, &config);
            splat(&big.points(), &k, &Pose::identity(), 24, 16, &config);
            let after_big = splat(&small.points(), &k, &Pose::identity(), 24, 16, &config);
            let after_empty = splat(&empty.points(), &k, &Pose::identity(), 24, 16, &config);
            (first, after_big, after_empty)
        });
        assert_eq!(first, after_big);
        assert_eq!(first.depth.data().iter().filter(|&&z| z > 0.0).count(), 1);
        assert!(after_empty.depth.data().iter().all(|&z| z == 0.0));
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let positions = [[0.0f32; 3]; 2];
        let colours = [[0.0f32; 3]; 1];
        assert_eq!(
            SplatPoints::new(&positions, &colours, &[1.0, 1.0]).unwrap_err(),
            SplatError::LengthMismatch {
                positions: 2,
                colours: 1,
                confidences: 2
            }
        );
        let bad = SplatConfig {
            z_near: 2.0,
            z_far: 1.0,
            ..SplatConfig::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(SplatError::BadDepthRange { .. })
        ));
        let zero = SplatConfig {
            supersampling: 0,
            ..SplatConfig::default()
        };
        assert_eq!(zero.validate(), Err(SplatError::BadSupersampling(0)));
        let huge = SplatConfig {
            supersampling: MAX_SUPERSAMPLING + 1,
            ..SplatConfig::default()
        };
        assert_eq!(huge.validate(), Err(SplatError::BadSupersampling(9)));
        let parsed: SplatConfig = serde_json::from_str(r#"{"supersampling": 2}"#).unwrap();
        assert_eq!(parsed.supersampling, 2);
        assert_eq!(parsed.hole_filling_iterations, 2);
    }
}
