//! Back-projection of depth maps to world points and projection of world points into cameras.

use crate::camera::{Intrinsics, Pose};
use crate::image::{is_valid_depth, DepthMap};
use nalgebra::Vector3;
use rayon::prelude::*;

/// A world point that came from pixel `(x, y)` of a depth map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelPoint {
    pub x: usize,
    pub y: usize,
    pub world: Vector3<f64>,
}

/// World points of every valid pixel of `depth`, in row-major pixel order.
pub fn backproject(depth: &DepthMap, intrinsics: &Intrinsics, pose: &Pose) -> Vec<PixelPoint> {
    assert_eq!(depth.channels(), 1, "a depth map has one channel");
    let width = depth.width();
    (0..depth.height())
        .into_par_iter()
        .flat_map_iter(|y| {
            let row = depth.row(y);
            (0..width).filter_map(move |x| {
                let z = row[x];
                is_valid_depth(z).then(|| {
                    let cam = intrinsics.unproject(x as f64, y as f64, z as f64);
                    PixelPoint {
                        x,
                        y,
                        world: pose.camera_to_world_point(&cam),
                    }
                })
            })
        })
        .collect()
}

/// Camera-space point of every pixel (invalid pixels give `None`), row-major.
pub fn backproject_to_camera(
    depth: &DepthMap,
    intrinsics: &Intrinsics,
) -> Vec<Option<Vector3<f64>>> {
    assert_eq!(depth.channels(), 1, "a depth map has one channel");
    let width = depth.width();
    depth
        .data()
        .iter()
        .enumerate()
        .map(|(i, &z)| {
            is_valid_depth(z)
                .then(|| intrinsics.unproject((i % width) as f64, (i / width) as f64, z as f64))
        })
        .collect()
}

/// Pixel coordinates `(u, v)` and z-depth of a world point seen by a camera; `None` behind it.
#[inline]
pub fn project_world(
    point: &Vector3<f64>,
    intrinsics: &Intrinsics,
    pose: &Pose,
) -> Option<(f64, f64, f64)> {
    intrinsics.project(&pose.world_to_camera_point(point))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    #[test]
    fn backprojected_points_project_back_to_their_pixels() {
        let k = Intrinsics::new(60.0, 55.0, 15.5, 11.5).unwrap();
        let rotation = nalgebra::Rotation3::from_euler_angles(0.05, 0.2, -0.1).into_inner();
        let pose = Pose::from_rotation_translation(rotation, Vector3::new(0.3, 0.1, -0.2));
        let depth = Image::from_fn(32, 24, 1, |x, y, _| {
            if x == 3 && y == 4 {
                0.0
            } else {
                1.0 + 0.01 * (x + y) as f32
            }
        });
        let points = backproject(&depth, &k, &pose);
        assert_eq!(points.len(), 32 * 24 - 1);
        for p in &points {
            let (u, v, z) = project_world(&p.world, &k, &pose).unwrap();
            assert!((u - p.x as f64).abs() < 1e-9 && (v - p.y as f64).abs() < 1e-9);
            assert!((z - depth.get(p.x, p.y, 0) as f64).abs() < 1e-6);
        }
        let cam = backproject_to_camera(&depth, &k);
        assert!(cam[4 * 32 + 3].is_none());
        assert!((cam[5].unwrap().z - depth.get(5, 0, 0) as f64).abs() < 1e-12);
    }
}
