//! The reprojection check on analytic scenes (exact depth) and on the reference room sequence.

use nalgebra::{Matrix4, Point3, Vector3};
use std::path::{Path, PathBuf};
use tcod_data::check::{check_sequence, CheckOptions, CheckReport, Interpolation, PoseHypothesis};
use tcod_data::sequence::{FrameData, Sequence, SequenceMeta, SequenceWriter, SEQUENCE_FILE};
use tcod_data::DepthFormat;
use tcod_geometry::camera::opengl_to_opencv_axes;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

const W: usize = 64;
const H: usize = 48;

fn intrinsics() -> Intrinsics {
    Intrinsics::new(50.0, 50.0, 31.5, 23.5).unwrap()
}

/// Balls standing in the room: (centre, radius).
const BALLS: [([f64; 3], f64); 4] = [
    ([-0.8, 0.3, 2.0], 0.5),
    ([0.9, -0.4, 2.8], 0.7),
    ([0.1, 0.8, 3.6], 0.6),
    ([1.8, 0.9, 1.8], 0.3),
];

/// The inside of the box [-3, 3] × [-2, 2] × [-4, 5] with [`BALLS`] in it, seen from `pose`:
/// z-depth by ray casting.
fn render_room(pose: &Pose) -> DepthMap {
    let k = intrinsics();
    let (min, max) = (Vector3::new(-3.0, -2.0, -4.0), Vector3::new(3.0, 2.0, 5.0));
    let eye = pose.centre();
    let to_world = pose.rotation().transpose();
    Image::from_fn(W, H, 1, |x, y, _| {
        // A camera ray with unit z, so the ray parameter at a hit is the z-depth.
        let ray = to_world * k.unproject(x as f64, y as f64, 1.0);
        let wall = (0..3)
            .filter(|&a| ray[a].abs() > 1e-12)
            .map(|a| ((if ray[a] > 0.0 { max[a] } else { min[a] }) - eye[a]) / ray[a])
            .fold(f64::INFINITY, f64::min);
        let ball = BALLS
            .iter()
            .filter_map(|&(centre, radius)| {
                // |eye + t·ray − centre|² = r², nearest root in front.
                let offset = eye - Vector3::from(centre);
                let (a, b, c) = (
                    ray.dot(&ray),
                    2.0 * ray.dot(&offset),
                    offset.dot(&offset) - radius * radius,
                );
                let discriminant = b * b - 4.0 * a * c;
                let t = (-b - discriminant.max(0.0).sqrt()) / (2.0 * a);
                (discriminant >= 0.0 && t > 0.0).then_some(t)
            })
            .fold(f64::INFINITY, f64::min);
        wall.min(ball) as f32
    })
}

/// The world-to-camera matrix inverted exactly (the rotation transposed), as a bad file has it.
fn inverted(m: &Matrix4<f64>) -> Matrix4<f64> {
    let rotation = m.fixed_view::<3, 3>(0, 0).transpose();
    let translation = -(rotation * m.fixed_view::<3, 1>(0, 3));
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&translation);
    out
}

/// A camera drifting sideways and turning: `step` metres and `turn` radians per frame.
fn trajectory(frames: usize, step: f64, turn: f64) -> Vec<Pose> {
    (0..frames)
        .map(|i| {
            let eye = Point3::new(-0.5 + step * i as f64, 0.1 * step * i as f64, 0.0);
            let angle = turn * i as f64;
            let target = eye + Vector3::new(angle.sin(), 0.05, angle.cos());
            Pose::look_at(eye, target, Vector3::new(0.0, -1.0, 0.0))
        })
        .collect()
}

struct Scene {
    poses: Vec<Pose>,
    /// Marks `(x, y)` of frame `i` as moving; those pixels get wrong depth.
    moving: Option<fn(usize, usize, usize) -> bool>,
    write_mask: bool,
    /// The matrix stored for each pose (to plant convention mistakes).
    store: fn(&Pose) -> Matrix4<f64>,
    with_gt: bool,
    depth_scale: f32,
    /// Relative amplitude of per-pixel, per-frame noise on the input depth.
    noise: f32,
    flow: FlowKind,
}

/// What `flow/` holds.
#[derive(Clone, Copy, PartialEq)]
enum FlowKind {
    None,
    /// The forward flow t → t+1, as the format says.
    Forward,
    /// The backward flow t+1 → t (on frame t+1's grid), stored by mistake.
    Backward,
    /// The forward flow in half-pixels (twice too long).
    Doubled,
}

/// The flow of the static scene from a camera at `from` with depth `depth` to one at `to`,
/// projected point by point.
fn analytic_flow(depth: &DepthMap, from: &Pose, to: &Pose) -> Image<f32> {
    let k = intrinsics();
    let mut flow = Image::new(W, H, 2);
    for y in 0..H {
        for x in 0..W {
            let world = from.camera_to_world_point(&k.unproject(
                x as f64,
                y as f64,
                depth.get(x, y, 0) as f64,
            ));
            let (u, v, _) = k.project(&to.world_to_camera_point(&world)).unwrap();
            flow.set(x, y, 0, (u - x as f64) as f32);
            flow.set(x, y, 1, (v - y as f64) as f32);
        }
    }
    flow
}

impl Scene {
    fn new(poses: Vec<Pose>) -> Self {
        Self {
            poses,
            moving: None,
            write_mask: false,
            store: |p| *p.world_to_camera(),
            with_gt: true,
            depth_scale: 1.0,
            noise: 0.0,
            flow: FlowKind::None,
        }
    }

    fn write(&self, dir: &Path) -> Sequence {
        let mut writer = SequenceWriter::create(dir, W, H, intrinsics(), DepthFormat::Npy).unwrap();
        let rgb = Image::filled(W, H, 3, 0.5f32);
        for (i, pose) in self.poses.iter().enumerate() {
            let mut depth = render_room(pose);
            let mut dynamic = Image::<u8>::new(W, H, 1);
            if let Some(moving) = self.moving {
                for y in 0..H {
                    for x in 0..W {
                        if moving(i, x, y) {
                            // A near object moving towards and away from the camera.
                            depth.set(x, y, 0, 0.7 + 0.3 * (i % 3) as f32);
                            dynamic.set(x, y, 0, 255);
                        }
                    }
                }
            }
            let noise = self.noise;
            let input = Image::from_fn(W, H, 1, |x, y, _| {
                depth.get(x, y, 0) * self.depth_scale * (1.0 + noise * hash_unit(i, x, y))
            });
            let next = self.poses.get(i + 1);
            let flow = match (self.flow, next) {
                (FlowKind::None, _) | (_, None) => None,
                (FlowKind::Forward, Some(next)) => Some(analytic_flow(&depth, pose, next)),
                (FlowKind::Doubled, Some(next)) => {
                    Some(analytic_flow(&depth, pose, next).map(|f| 2.0 * f))
                }
                (FlowKind::Backward, Some(next)) => {
                    Some(analytic_flow(&render_room(next), next, pose))
                }
            };
            let stored = Pose::from_world_to_camera((self.store)(pose)).unwrap();
            let name = format!("{i:04}");
            writer
                .write_frame(FrameData {
                    name: &name,
                    pose: stored,
                    rgb: &rgb,
                    depth: &input,
                    gt: self.with_gt.then_some(&depth),
                    flow: flow.as_ref(),
                    dynamic: self.write_mask.then_some(&dynamic),
                })
                .unwrap();
        }
        writer.finish().unwrap()
    }

    fn check(&self) -> CheckReport {
        let dir = tempfile::tempdir().unwrap();
        let seq = self.write(&dir.path().join("seq"));
        check_sequence(&seq, &CheckOptions::default()).unwrap()
    }
}

/// A fixed pseudo-random number in [-1, 1] per frame and pixel.
fn hash_unit(i: usize, x: usize, y: usize) -> f32 {
    let mut h = (i as u64) << 40 ^ (y as u64) << 20 ^ x as u64;
    h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((h ^ (h >> 31)) >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

fn error(report: &CheckReport) -> f64 {
    report
        .median_reprojection_error
        .expect("something was compared")
}

#[test]
fn exact_depth_and_correct_poses_reproject_with_tiny_error() {
    let report = Scene::new(trajectory(10, 0.05, 0.03)).check();
    assert!(error(&report) < 1e-3, "{report:#?}");
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    assert_eq!((report.frames, report.width, report.height), (10, W, H));
    assert_eq!(report.depth_source, "gt");
    // Frames 0..=4 have at least half of the longest gap (9) after them.
    assert_eq!(report.pairs_used, 5);
    assert!(report.points_compared > 5 * W * H / 3);
    // The farthest gap is used where the view still overlaps.
    assert_eq!(report.pairs[0].target, 9);
    assert!(
        report.pairs.iter().all(|p| p.overlap >= 0.5),
        "{:?}",
        report.pairs
    );
}

/// A render whose estimated depth is made later (Blender's, issue 14) has gt/ but no depth/:
/// the check reprojects the ground truth and has no depth/gt ratio to report.
#[test]
fn a_sequence_without_depth_folder_is_checked_on_its_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s");
    Scene::new(trajectory(6, 0.05, 0.03)).write(&path);
    std::fs::remove_dir_all(path.join("depth")).unwrap();
    let report = check_sequence(&Sequence::open(&path).unwrap(), &CheckOptions::default()).unwrap();
    assert!(error(&report) < 1e-3, "{report:#?}");
    assert!(report.ground_truth_ratio.is_none(), "{report:#?}");
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
}

#[test]
fn nearest_sampling_is_close_but_coarser_than_bilinear() {
    let dir = tempfile::tempdir().unwrap();
    let seq = Scene::new(trajectory(10, 0.05, 0.03)).write(&dir.path().join("s"));
    let nearest = CheckOptions {
        interpolation: Interpolation::Nearest,
        ..CheckOptions::default()
    };
    let coarse = error(&check_sequence(&seq, &nearest).unwrap());
    let fine = error(&check_sequence(&seq, &CheckOptions::default()).unwrap());
    assert!(
        coarse < 0.02 && fine < coarse / 3.0,
        "nearest {coarse}, bilinear {fine}"
    );
}

#[test]
fn camera_to_world_poses_are_named_even_for_a_slow_camera() {
    for (frames, step, turn) in [(12, 0.05, 0.03), (30, 0.01, 0.005)] {
        let mut scene = Scene::new(trajectory(frames, step, turn));
        scene.store = |p| inverted(p.world_to_camera());
        let report = scene.check();
        assert!(error(&report) > 0.05, "step {step}: {report:#?}");
        assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
        assert!(
            report.warnings[0].contains("camera-to-world") && report.warnings[0].contains("invert")
        );
        let fixed = &report.hypotheses[1];
        assert_eq!(fixed.hypothesis, PoseHypothesis::CameraToWorld);
        assert!(fixed.median_reprojection_error.unwrap() < 1e-3);
    }
}

#[test]
fn a_wrong_convention_is_named_through_noisy_input_depth() {
    // No ground truth, ±4 % depth noise, a camera moving 5 mm and 0.14° per frame: the wrong
    // convention costs only about twice the noise level.
    let mut scene = Scene::new(trajectory(16, 0.005, 0.0025));
    scene.with_gt = false;
    scene.noise = 0.04;
    let clean = scene.check();
    assert!(
        error(&clean) > 0.005 && error(&clean) < 0.05,
        "noise shows but stays below the threshold: {clean:#?}"
    );
    assert!(clean.warnings.is_empty(), "{:?}", clean.warnings);
    scene.store = |p| inverted(p.world_to_camera());
    let report = scene.check();
    assert_eq!(report.warnings.len(), 1, "{report:#?}");
    assert!(
        report.warnings[0].contains("camera-to-world matrices stored as world-to-camera"),
        "{:?}",
        report.warnings
    );
}

#[test]
fn forward_flow_passes_and_backward_or_scaled_flow_is_named() {
    let mut scene = Scene::new(trajectory(6, 0.05, 0.03));
    scene.flow = FlowKind::Forward;
    let report = scene.check();
    let flow = report.flow.clone().expect("the sequence has flow");
    assert_eq!(flow.frames_compared, 5);
    assert!(flow.median_endpoint_error.unwrap() < 0.01, "{flow:?}");
    assert!(flow.median_rigid_motion.unwrap() > 1.0, "{flow:?}");
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);

    scene.flow = FlowKind::Backward;
    let report = scene.check();
    assert_eq!(report.warnings.len(), 1, "{report:#?}");
    assert!(
        report.warnings[0].contains("backward flow"),
        "{:?}",
        report.warnings
    );

    scene.flow = FlowKind::Doubled;
    let report = scene.check();
    assert_eq!(report.warnings.len(), 1, "{report:#?}");
    assert!(
        report.warnings[0].contains("flow does not match"),
        "{:?}",
        report.warnings
    );

    // Without flow there is no flow report.
    scene.flow = FlowKind::None;
    assert!(scene.check().flow.is_none());
}

#[test]
fn opengl_axes_are_named() {
    let mut scene = Scene::new(trajectory(10, 0.05, 0.03));
    scene.store = |p| opengl_to_opencv_axes() * p.world_to_camera();
    let report = scene.check();
    assert_eq!(report.warnings.len(), 1, "{report:#?}");
    assert!(
        report.warnings[0].contains("world-to-camera matrices in OpenGL"),
        "{:?}",
        report.warnings
    );

    scene.store = |p| inverted(p.world_to_camera()) * opengl_to_opencv_axes();
    let report = scene.check();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("camera-to-world matrices in OpenGL")),
        "{report:#?}"
    );
}

#[test]
fn wrong_intrinsics_give_the_generic_warning() {
    let dir = tempfile::tempdir().unwrap();
    let seq = Scene::new(trajectory(10, 0.05, 0.03)).write(&dir.path().join("s"));
    let json = seq.dir().join(SEQUENCE_FILE);
    let mut meta: SequenceMeta =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    meta.intrinsics.fx *= 1.6;
    meta.intrinsics.fy *= 1.6;
    std::fs::write(&json, serde_json::to_string(&meta).unwrap()).unwrap();
    let report = check_sequence(
        &Sequence::open(seq.dir()).unwrap(),
        &CheckOptions::default(),
    )
    .unwrap();
    assert!(
        error(&report) > 0.02,
        "above the ground-truth threshold: {report:#?}"
    );
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    assert!(
        report.warnings[0].contains("does not reproject"),
        "{:?}",
        report.warnings
    );
    // The input-depth threshold is laxer, and an explicit one overrides both.
    let lax = CheckOptions {
        max_error: Some(0.5),
        ..CheckOptions::default()
    };
    let lax_report = check_sequence(&Sequence::open(seq.dir()).unwrap(), &lax).unwrap();
    assert!(lax_report.warnings.is_empty(), "{:?}", lax_report.warnings);
}

/// An object that stays in view (the camera follows it) and covers 5/8 of every frame.
fn big_moving_region(_i: usize, x: usize, _y: usize) -> bool {
    (4..44).contains(&x)
}

#[test]
fn dynamic_pixels_are_left_out() {
    let mut scene = Scene::new(trajectory(8, 0.05, 0.03));
    scene.moving = Some(big_moving_region);
    scene.write_mask = true;
    let masked = scene.check();
    assert!(error(&masked) < 1e-3, "{masked:#?}");
    assert!(masked.warnings.is_empty(), "{:?}", masked.warnings);
    scene.write_mask = false;
    let unmasked = scene.check();
    assert!(
        error(&unmasked) > 0.05,
        "the moving object dominates without its mask: {unmasked:#?}"
    );
}

#[test]
fn input_depth_is_used_without_ground_truth() {
    let mut scene = Scene::new(trajectory(6, 0.05, 0.03));
    scene.with_gt = false;
    scene.depth_scale = 1.0;
    let report = scene.check();
    assert_eq!(report.depth_source, "depth");
    assert!(error(&report) < 1e-3);
    // With ground truth present, a bad input depth does not matter.
    scene.with_gt = true;
    scene.depth_scale = 0.0;
    let report = scene.check();
    assert_eq!(report.depth_source, "gt");
    assert!(
        error(&report) < 1e-3 && report.warnings.is_empty(),
        "{report:#?}"
    );
}

#[test]
fn sparse_depth_and_single_frames_are_warned_about() {
    let mut scene = Scene::new(trajectory(4, 0.05, 0.03));
    scene.with_gt = false;
    scene.depth_scale = 0.0;
    let report = scene.check();
    assert_eq!(report.median_reprojection_error, None);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("valid depth pixels")),
        "{:?}",
        report.warnings
    );
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("no frame has valid static depth")),
        "{:?}",
        report.warnings
    );

    let report = Scene::new(trajectory(1, 0.05, 0.03)).check();
    assert_eq!(report.median_reprojection_error, None);
    assert_eq!(report.warnings.len(), 1);
    assert!(report.warnings[0].contains("one frame"));
}

#[test]
fn frames_that_do_not_overlap_are_warned_about() {
    // Turning 60° per frame with a 65° field of view: hardly anything is seen twice.
    let report = Scene::new(trajectory(4, 0.05, 1.05)).check();
    assert!(
        report.warnings.iter().any(|w| w.contains("overlap")),
        "{report:#?}"
    );
}

fn reference_room() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/metrics/room");
    if !dir.is_dir() {
        eprintln!("note: {} is absent, skipping", dir.display());
        return None;
    }
    Some(dir)
}

#[test]
fn reference_room_reprojects_exactly_and_its_inverted_poses_are_caught() {
    let Some(room) = reference_room() else { return };
    let report = check_sequence(&Sequence::open(&room).unwrap(), &CheckOptions::default()).unwrap();
    assert!(error(&report) < 1e-3, "{report:#?}");
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    assert!(report.has_dynamic && report.has_flow && report.has_gt);
    let flow = report.flow.as_ref().unwrap();
    assert_eq!(flow.frames_compared, 7);
    assert!(
        flow.median_endpoint_error.unwrap() < 0.05,
        "the room's flow is exact: {flow:?}"
    );

    // The same frames with camera-to-world matrices in sequence.json.
    let dir = tempfile::tempdir().unwrap();
    for folder in ["rgb", "depth", "gt", "dynamic"] {
        std::fs::create_dir(dir.path().join(folder)).unwrap();
        for entry in std::fs::read_dir(room.join(folder)).unwrap() {
            let entry = entry.unwrap();
            std::fs::copy(
                entry.path(),
                dir.path().join(folder).join(entry.file_name()),
            )
            .unwrap();
        }
    }
    let mut meta: SequenceMeta =
        serde_json::from_str(&std::fs::read_to_string(room.join(SEQUENCE_FILE)).unwrap()).unwrap();
    for frame in &mut meta.frames {
        let pose = Pose::from_row_major(&frame.world_to_camera).unwrap();
        frame.world_to_camera = Pose::from_world_to_camera(inverted(pose.world_to_camera()))
            .unwrap()
            .to_row_major();
    }
    std::fs::write(
        dir.path().join(SEQUENCE_FILE),
        serde_json::to_string(&meta).unwrap(),
    )
    .unwrap();
    let report = check_sequence(
        &Sequence::open(dir.path()).unwrap(),
        &CheckOptions::default(),
    )
    .unwrap();
    assert!(error(&report) > 0.05, "{report:#?}");
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("camera-to-world")),
        "{:?}",
        report.warnings
    );
}
