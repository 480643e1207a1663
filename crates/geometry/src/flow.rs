//! Rigid flow: where each pixel of frame a moves to in frame b when the scene is static,
//! from a's depth and both poses. `flow(x, y) = project_b(unproject_a(x, y, d)) − (x, y)`.

use crate::camera::{Intrinsics, Pose};
use crate::image::{is_valid_depth, DepthMap, Image};
use rayon::prelude::*;

/// The result of [`rigid_flow`], all on frame a's grid.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidFlow {
    /// Two channels `(Δu, Δv)` in pixels; 0 where invalid.
    pub flow: Image<f32>,
    /// 1 where the flow is defined: a's depth is valid and the point is in front of camera b.
    pub valid: Image<u8>,
    /// Camera-b z of each pixel's point (for occlusion tests against b's depth); 0 where invalid.
    pub depth_in_b: DepthMap,
}

/// Rigid flow from frame a to frame b. The target position may lie outside b's image; the
/// flow is still given there (validity only says that the projection exists).
pub fn rigid_flow(
    depth_a: &DepthMap,
    intrinsics_a: &Intrinsics,
    pose_a: &Pose,
    intrinsics_b: &Intrinsics,
    pose_b: &Pose,
) -> RigidFlow {
    assert_eq!(depth_a.channels(), 1, "a depth map has one channel");
    let (width, height) = depth_a.size();
    let a_to_b = pose_a.relative_to(pose_b);
    let rotation = a_to_b.fixed_view::<3, 3>(0, 0).into_owned();
    let translation = a_to_b.fixed_view::<3, 1>(0, 3).into_owned();
    let mut flow = Image::new(width, height, 2);
    let mut valid = Image::new(width, height, 1);
    let mut depth_in_b = Image::new(width, height, 1);
    flow.data_mut()
        .par_chunks_mut(2 * width.max(1))
        .zip(valid.data_mut().par_chunks_mut(width.max(1)))
        .zip(depth_in_b.data_mut().par_chunks_mut(width.max(1)))
        .enumerate()
        .for_each(|(y, ((flow_row, valid_row), z_row))| {
            for (x, &z) in depth_a.row(y).iter().enumerate() {
                if !is_valid_depth(z) {
                    continue;
                }
                let in_a = intrinsics_a.unproject(x as f64, y as f64, z as f64);
                let in_b = rotation * in_a + translation;
                if let Some((u, v, z_b)) = intrinsics_b.project(&in_b) {
                    flow_row[2 * x] = (u - x as f64) as f32;
                    flow_row[2 * x + 1] = (v - y as f64) as f32;
                    valid_row[x] = 1;
                    z_row[x] = z_b as f32;
                }
            }
        });
    RigidFlow {
        flow,
        valid,
        depth_in_b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::projection::{backproject, project_world};
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn flow_agrees_with_projecting_the_back_projected_points() {
        let k = Intrinsics::new(50.0, 48.0, 19.5, 14.5).unwrap();
        let pose_a = Pose::from_rotation_translation(
            Rotation3::from_euler_angles(0.02, 0.1, -0.05).into_inner(),
            Vector3::new(0.1, 0.0, 0.3),
        );
        let pose_b = Pose::from_rotation_translation(
            Rotation3::from_euler_angles(-0.03, 0.15, 0.02).into_inner(),
            Vector3::new(-0.2, 0.05, 0.1),
        );
        let depth = Image::from_fn(40, 30, 1, |x, y, _| {
            if (x, y) == (7, 9) {
                0.0
            } else {
                1.5 + 0.02 * x as f32 - 0.01 * y as f32
            }
        });
        let result = rigid_flow(&depth, &k, &pose_a, &k, &pose_b);
        let points = backproject(&depth, &k, &pose_a);
        assert_eq!(points.len(), 40 * 30 - 1);
        let mut moved = 0;
        for p in &points {
            let (u, v, z) = project_world(&p.world, &k, &pose_b).unwrap();
            assert_eq!(result.valid.get(p.x, p.y, 0), 1);
            let du = result.flow.get(p.x, p.y, 0) as f64;
            let dv = result.flow.get(p.x, p.y, 1) as f64;
            assert!((p.x as f64 + du - u).abs() < 1e-3, "u at {},{}", p.x, p.y);
            assert!((p.y as f64 + dv - v).abs() < 1e-3, "v at {},{}", p.x, p.y);
            assert!((result.depth_in_b.get(p.x, p.y, 0) as f64 - z).abs() < 1e-5);
            moved += (du.abs() > 0.5) as usize;
        }
        assert!(
            moved > 100,
            "the poses must move the pixels for the test to mean something"
        );
        assert_eq!(result.valid.get(7, 9, 0), 0);
        assert_eq!(result.flow.pixel(7, 9), &[0.0, 0.0]);
    }

    #[test]
    fn points_behind_camera_b_are_invalid_and_identity_gives_zero_flow() {
        let k = Intrinsics::new(20.0, 20.0, 7.5, 7.5).unwrap();
        let depth = Image::filled(16, 16, 1, 2.0f32);
        let still = rigid_flow(&depth, &k, &Pose::identity(), &k, &Pose::identity());
        assert!(still.flow.data().iter().all(|&f| f.abs() < 1e-5));
        assert!(still.valid.data().iter().all(|&v| v == 1));
        // Camera b 5 m ahead of a, looking the same way: the plane at z = 2 is behind it.
        let ahead = Pose::from_rotation_translation(
            nalgebra::Matrix3::identity(),
            Vector3::new(0.0, 0.0, -5.0),
        );
        let behind = rigid_flow(&depth, &k, &Pose::identity(), &k, &ahead);
        assert!(behind.valid.data().iter().all(|&v| v == 0));
        assert!(behind.flow.data().iter().all(|&f| f == 0.0));
    }
}
