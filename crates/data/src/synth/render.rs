//! Ray casting of one frame: anti-aliased RGB, ground-truth z-depth, the dynamic-object mask and
//! exact forward optical flow t→t+1 with occlusion / out-of-view flags.
//!
//! Ground truth (depth, flow, mask, object ids) comes from the ray through the pixel centre;
//! the colour averages `samples_per_axis²` stratified, jittered rays over the pixel's square,
//! like a camera integrating light over its pixel, so textures are band-limited.

use super::rng::mix64;
use super::scene::{Scene, SceneState};
use nalgebra::{Matrix4, Vector3};
use rayon::prelude::*;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

/// A pinhole camera of a given image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraModel {
    /// Pinhole intrinsics in pixels.
    pub intrinsics: Intrinsics,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

impl CameraModel {
    /// A camera with horizontal focal length `focal_factor · width` and the principal point at
    /// the image centre (square pixels).
    pub fn centred(width: usize, height: usize, focal_factor: f64) -> Self {
        let f = focal_factor * width as f64;
        let intrinsics = Intrinsics {
            fx: f,
            fy: f,
            cx: (width as f64 - 1.0) / 2.0,
            cy: (height as f64 - 1.0) / 2.0,
        };
        Self {
            intrinsics,
            width,
            height,
        }
    }

    /// Half the field of view as tangents `(x, y)`: the image edge is at `x/z = ±tan.0`.
    pub fn half_field_of_view(&self) -> (f64, f64) {
        (
            (self.width as f64 / 2.0) / self.intrinsics.fx,
            (self.height as f64 / 2.0) / self.intrinsics.fy,
        )
    }
}

/// How frames are rendered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    /// The colour of a pixel averages `samples_per_axis²` rays (stratified and jittered).
    pub samples_per_axis: usize,
    /// A flow target counts as visible when the first hit of camera t+1's ray through it lies
    /// within this fraction of its depth.
    pub occlusion_tolerance: f64,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            samples_per_axis: 3,
            occlusion_tolerance: 1e-5,
        }
    }
}

/// Per-pixel state of the forward flow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum FlowStatus {
    /// The moved point is seen in frame t+1: the flow is exact.
    Visible = 0,
    /// The moved point is hidden behind another surface in frame t+1.
    Occluded = 1,
    /// The moved point projects outside frame t+1 (or behind its camera).
    OutOfView = 2,
}

/// Forward flow t→t+1 in pixels (two channels, x then y) and its per-pixel status.
#[derive(Clone, Debug, PartialEq)]
pub struct Flow {
    /// Flow `(dx, dy)` in pixels, two channels.
    pub vectors: Image<f32>,
    /// [`FlowStatus`] as `u8`.
    pub status: Image<u8>,
}

/// Everything rendered for one frame of one camera.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderedFrame {
    /// The camera's world-to-camera pose at this frame.
    pub pose: Pose,
    /// 8-bit RGB, three channels.
    pub rgb: Image<u8>,
    /// Ground-truth z-depth, metres.
    pub depth: DepthMap,
    /// 255 where the pixel's 3-D point moves in the world between t and t+1, else 0.
    pub dynamic: Image<u8>,
    /// Index of the scene object seen at each pixel centre (0 = the room).
    pub object: Image<u16>,
    /// `None` when no next frame was asked for.
    pub flow: Option<Flow>,
}

/// The pose of a camera of the rig at time `t`: the left (reference) camera follows the
/// scene's camera path, the right one sits `baseline` metres along the left camera's +x axis.
pub fn rig_pose(scene: &Scene, t: f64, baseline: f64) -> Pose {
    let left = scene.camera.pose(t);
    if baseline == 0.0 {
        return left;
    }
    let mut shift = Matrix4::identity();
    shift[(0, 3)] = -baseline;
    Pose::from_world_to_camera(shift * left.world_to_camera())
        .expect("a translated rigid pose is rigid")
}

/// World-space direction of the ray through continuous pixel `(u, v)`, scaled so that its
/// camera-space z is 1 (the ray parameter is then the z-depth).
#[inline]
fn ray_direction(camera: &CameraModel, pose: &Pose, u: f64, v: f64) -> Vector3<f64> {
    pose.rotation()
        .tr_mul(&camera.intrinsics.unproject(u, v, 1.0))
}

/// A reproducible jitter in `[0, 1)²` for sample `s` of pixel `(x, y)`.
#[inline]
fn jitter(x: usize, y: usize, s: usize) -> (f64, f64) {
    let h = mix64(((y as u64) << 40) ^ ((x as u64) << 16) ^ s as u64);
    let unit = |bits: u64| (bits & 0xFF_FFFF) as f64 / (1u64 << 24) as f64;
    (unit(h), unit(h >> 32))
}

struct PixelResult {
    rgb: [u8; 3],
    depth: f32,
    dynamic: bool,
    object: u16,
    flow: [f32; 2],
    status: FlowStatus,
}

/// Renders frame `frame` (time = frame index) of the camera at `baseline`; with `with_flow`
/// the flow to frame `frame + 1` is computed too. The dynamic mask always compares times
/// `frame` and `frame + 1` (trajectories are defined beyond the last frame).
pub fn render_frame(
    scene: &Scene,
    camera: &CameraModel,
    settings: &RenderSettings,
    frame: usize,
    baseline: f64,
    with_flow: bool,
) -> RenderedFrame {
    let t = frame as f64;
    let now = scene.at(t);
    let next = scene.at(t + 1.0);
    let pose = rig_pose(scene, t, baseline);
    let next_pose = rig_pose(scene, t + 1.0, baseline);
    let (width, height) = (camera.width, camera.height);
    let rows: Vec<Vec<PixelResult>> = (0..height)
        .into_par_iter()
        .map(|y| {
            (0..width)
                .map(|x| {
                    render_pixel(
                        scene, camera, settings, &now, &next, &pose, &next_pose, x, y, with_flow,
                    )
                })
                .collect()
        })
        .collect();

    let mut rgb = Image::new(width, height, 3);
    let mut depth = Image::new(width, height, 1);
    let mut dynamic = Image::new(width, height, 1);
    let mut object = Image::new(width, height, 1);
    let mut vectors = Image::new(width, height, 2);
    let mut status = Image::new(width, height, 1);
    for (y, row) in rows.iter().enumerate() {
        for (x, p) in row.iter().enumerate() {
            rgb.pixel_mut(x, y).copy_from_slice(&p.rgb);
            depth.set(x, y, 0, p.depth);
            dynamic.set(x, y, 0, if p.dynamic { 255 } else { 0 });
            object.set(x, y, 0, p.object);
            vectors.pixel_mut(x, y).copy_from_slice(&p.flow);
            status.set(x, y, 0, p.status as u8);
        }
    }
    RenderedFrame {
        pose,
        rgb,
        depth,
        dynamic,
        object,
        flow: with_flow.then_some(Flow { vectors, status }),
    }
}

#[allow(clippy::too_many_arguments)]
fn render_pixel(
    scene: &Scene,
    camera: &CameraModel,
    settings: &RenderSettings,
    now: &SceneState,
    next: &SceneState,
    pose: &Pose,
    next_pose: &Pose,
    x: usize,
    y: usize,
    with_flow: bool,
) -> PixelResult {
    let origin = pose.centre();
    let n = settings.samples_per_axis.max(1);
    let mut colour = [0.0f64; 3];
    for s in 0..n * n {
        let (jx, jy) = jitter(x, y, s);
        let u = x as f64 - 0.5 + ((s % n) as f64 + jx) / n as f64;
        let v = y as f64 - 0.5 + ((s / n) as f64 + jy) / n as f64;
        let direction = ray_direction(camera, pose, u, v);
        if let Some(hit) = now.cast(&origin, &direction) {
            let shade = scene.shade(&hit, now.placement(hit.object), &direction);
            (0..3).for_each(|c| colour[c] += shade[c]);
        }
    }
    let rgb = colour.map(|c| (c / (n * n) as f64 * 255.0).round().clamp(0.0, 255.0) as u8);

    let direction = ray_direction(camera, pose, x as f64, y as f64);
    let Some(hit) = now.cast(&origin, &direction) else {
        // Only possible if the camera left the room; report no depth and no flow.
        return PixelResult {
            rgb,
            depth: 0.0,
            dynamic: false,
            object: u16::MAX,
            flow: [0.0; 2],
            status: FlowStatus::OutOfView,
        };
    };
    let moved = next.world_point(hit.object, &hit.local);
    let dynamic = moved != now.world_point(hit.object, &hit.local);
    let (mut flow, mut status) = ([0.0f32; 2], FlowStatus::OutOfView);
    if with_flow {
        if let Some((u, v, z)) = camera
            .intrinsics
            .project(&next_pose.world_to_camera_point(&moved))
        {
            flow = [(u - x as f64) as f32, (v - y as f64) as f32];
            let inside = u >= -0.5
                && v >= -0.5
                && u < camera.width as f64 - 0.5
                && v < camera.height as f64 - 0.5;
            if inside {
                let next_direction = ray_direction(camera, next_pose, u, v);
                let first = next.cast(&next_pose.centre(), &next_direction);
                let visible =
                    first.is_some_and(|f| (f.hit.t - z).abs() <= settings.occlusion_tolerance * z);
                status = if visible {
                    FlowStatus::Visible
                } else {
                    FlowStatus::Occluded
                };
            }
        }
    }
    PixelResult {
        rgb,
        depth: hit.hit.t as f32,
        dynamic,
        object: hit.object as u16,
        flow,
        status,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::scene::SceneConfig;
    use tcod_geometry::projection::{backproject, project_world};
    use tcod_geometry::sampling::backward_warp;

    fn small_scene(seed: u64) -> (Scene, CameraModel) {
        let camera = CameraModel::centred(96, 72, 0.8);
        (
            Scene::random(seed, &SceneConfig::default(), camera.half_field_of_view()),
            camera,
        )
    }

    #[test]
    fn warping_the_next_frame_along_the_flow_reproduces_static_colour() {
        let settings = RenderSettings::default();
        for seed in [1, 2, 3] {
            let (scene, camera) = small_scene(seed);
            let frame = render_frame(&scene, &camera, &settings, 2, 0.0, true);
            let next = render_frame(&scene, &camera, &settings, 3, 0.0, false);
            let flow = frame.flow.as_ref().unwrap();
            let source = next.rgb.map(|&c| c as f32 / 255.0);
            let (warped, valid) = backward_warp(&source, &flow.vectors);
            let (mut error, mut count) = (0.0f64, 0usize);
            for y in 0..camera.height {
                for x in 0..camera.width {
                    let usable = valid.get(x, y, 0) == 1
                        && flow.status.get(x, y, 0) == FlowStatus::Visible as u8
                        && frame.dynamic.get(x, y, 0) == 0;
                    if usable {
                        for c in 0..3 {
                            error += (warped.get(x, y, c) - frame.rgb.get(x, y, c) as f32 / 255.0)
                                .abs() as f64;
                        }
                        count += 1;
                    }
                }
            }
            let mean = error / (3 * count) as f64;
            assert!(
                count > camera.width * camera.height / 2,
                "seed {seed}: only {count} usable pixels"
            );
            assert!(
                mean < 3.0 / 255.0,
                "seed {seed}: mean warp error {:.2}/255",
                mean * 255.0
            );
        }
    }

    #[test]
    fn static_flow_is_the_reprojection_of_depth_by_the_poses() {
        let (scene, camera) = small_scene(4);
        let frame = render_frame(&scene, &camera, &RenderSettings::default(), 0, 0.0, true);
        let next_pose = rig_pose(&scene, 1.0, 0.0);
        let flow = frame.flow.unwrap();
        let mut checked = 0;
        for point in backproject(&frame.depth, &camera.intrinsics, &frame.pose) {
            if frame.dynamic.get(point.x, point.y, 0) != 0 {
                continue;
            }
            let (u, v, _) = project_world(&point.world, &camera.intrinsics, &next_pose).unwrap();
            let fx = flow.vectors.get(point.x, point.y, 0) as f64;
            let fy = flow.vectors.get(point.x, point.y, 1) as f64;
            assert!(
                (point.x as f64 + fx - u).abs() < 1e-2 && (point.y as f64 + fy - v).abs() < 1e-2
            );
            checked += 1;
        }
        assert!(checked > 96 * 72 / 2);
        // The camera moves, so the static flow is not zero.
        assert!(flow.vectors.data().iter().any(|f| f.abs() > 0.2));
    }

    #[test]
    fn the_dynamic_mask_is_exactly_the_pixels_whose_point_moves() {
        for seed in [5, 6] {
            let (scene, camera) = small_scene(seed);
            let frame = render_frame(&scene, &camera, &RenderSettings::default(), 1, 0.0, false);
            let (now, next) = (scene.at(1.0), scene.at(2.0));
            let (mut moving, mut ambiguous) = (0, 0);
            // Independent of the renderer's bookkeeping: back-project the depth map, find which
            // object's surface each point lies on, and move it with that object's trajectory.
            for point in backproject(&frame.depth, &camera.intrinsics, &frame.pose) {
                let tolerance = 1e-5 * (1.0 + point.world.norm());
                let owners: Vec<usize> = (0..scene.objects.len())
                    .filter(|&i| {
                        let local = now
                            .placement(i)
                            .local_to_world
                            .inverse_transform_point(&point.world.into());
                        scene.objects[i].shape.signed_distance(&local.coords).abs() < tolerance
                    })
                    .collect();
                let displacements: Vec<f64> = owners
                    .iter()
                    .map(|&i| {
                        let local = now
                            .placement(i)
                            .local_to_world
                            .inverse_transform_point(&point.world.into());
                        (next.world_point(i, &local.coords) - point.world).norm()
                    })
                    .collect();
                let moves = displacements.iter().map(|&d| d > 1e-6).collect::<Vec<_>>();
                if owners.is_empty() || moves.iter().any(|&m| m != moves[0]) {
                    ambiguous += 1;
                    continue;
                }
                let marked = frame.dynamic.get(point.x, point.y, 0) == 255;
                assert_eq!(
                    marked, moves[0],
                    "seed {seed}, pixel ({}, {})",
                    point.x, point.y
                );
                moving += moves[0] as usize;
            }
            assert!(
                ambiguous < 20,
                "seed {seed}: {ambiguous} pixels on no single surface"
            );
            assert!(moving > 20, "seed {seed}: only {moving} moving pixels");
        }
    }

    #[test]
    fn the_right_camera_sits_one_baseline_to_the_right() {
        let (scene, _) = small_scene(7);
        let left = rig_pose(&scene, 3.0, 0.0);
        let right = rig_pose(&scene, 3.0, 0.1);
        let right_centre_in_left = left.world_to_camera_point(&right.centre());
        assert!((right_centre_in_left - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
        assert!((left.rotation() - right.rotation()).abs().max() < 1e-15);
    }
}
