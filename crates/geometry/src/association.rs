//! The association pass of the point-cloud update (docs/method.md §1 step 4): which point is the
//! front-most one at each fine pixel, and where every point lands in the frame.
//!
//! It runs the same projection and Z-buffer core as the splat renderer
//! ([`crate::splat::splat`]), without confidences: ties in depth go to the lower point index.
//! The release matches at supersampling 2, so two points a fine pixel apart can both be
//! matched to the same output pixel.

use crate::camera::{Intrinsics, Pose};
use crate::raster::{self, PointRecords, Projector};
use rayon::prelude::*;

/// Marks "no point" in index arrays.
pub const NO_POINT: u32 = u32::MAX;

/// The release's supersampling factor for matching.
pub const DEFAULT_ASSOCIATION_SUPERSAMPLING: usize = 2;

/// Result of [`associate`].
#[derive(Clone, Debug, PartialEq)]
pub struct Association {
    pub width: usize,
    pub height: usize,
    pub supersampling: usize,
    /// Per fine pixel (s·W × s·H, row-major): index of the front-most point there, or NO_POINT.
    pub fine_pixel_point: Vec<u32>,
    /// Per point: continuous pixel coordinates (u, v) in the W×H image and camera z;
    /// NaN when the point is behind the camera or outside z-near/z-far.
    pub point_uv: Vec<[f32; 2]>,
    pub point_z: Vec<f32>,
    /// Per point: the fine pixel it was rounded to, NO_POINT when culled or outside the image.
    /// Kept so that [`Association::is_matched`] never re-rounds coordinates.
    pub point_fine_pixel: Vec<u32>,
}

impl Association {
    /// True when point i won its fine pixel (visible and unoccluded among the points).
    pub fn is_matched(&self, i: usize) -> bool {
        let pixel = self.point_fine_pixel[i];
        pixel != NO_POINT && self.fine_pixel_point[pixel as usize] == i as u32
    }

    /// For each W×H pixel: does any of its s×s fine pixels hold a point?
    pub fn covered_pixels(&self) -> Vec<bool> {
        let s = self.supersampling;
        let fine_width = self.width * s;
        (0..self.width * self.height)
            .into_par_iter()
            .with_min_len(1024)
            .map(|pixel| {
                let (x, y) = (pixel % self.width, pixel / self.width);
                (y * s..(y + 1) * s).any(|fy| {
                    let base = fy * fine_width + x * s;
                    self.fine_pixel_point[base..base + s]
                        .iter()
                        .any(|&p| p != NO_POINT)
                })
            })
            .collect()
    }

    /// The matched point of every fine pixel of W×H pixel `(x, y)`, front-most first.
    pub fn points_at(&self, x: usize, y: usize) -> Vec<u32> {
        let s = self.supersampling;
        let fine_width = self.width * s;
        let mut points: Vec<u32> = (y * s..(y + 1) * s)
            .flat_map(|fy| (x * s..(x + 1) * s).map(move |fx| fy * fine_width + fx))
            .map(|fine| self.fine_pixel_point[fine])
            .filter(|&p| p != NO_POINT)
            .collect();
        points.sort_by(|&a, &b| {
            let (za, zb) = (self.point_z[a as usize], self.point_z[b as usize]);
            za.total_cmp(&zb).then(a.cmp(&b))
        });
        points
    }
}

/// Projects every point into a `width × height` camera at supersampling `supersampling`, and
/// keeps per fine pixel the front-most point (ties to the lower index).
///
/// # Panics
/// When `supersampling` is 0, `z_near ≥ z_far`, there are `u32::MAX` points or more, or the
/// supersampled grid has 2^32 - 1 pixels or more or a side over 2^24.
#[allow(clippy::too_many_arguments)] // the agreed API (notes/splat_api.md)
pub fn associate(
    positions: &[[f32; 3]],
    intrinsics: &Intrinsics,
    pose: &Pose,
    width: usize,
    height: usize,
    supersampling: usize,
    z_near: f32,
    z_far: f32,
) -> Association {
    assert!(
        supersampling >= 1,
        "associate: supersampling factor must be at least 1"
    );
    assert!(
        z_near < z_far,
        "associate: z_near {z_near} must be below z_far {z_far}"
    );
    let projector = Projector::new(
        intrinsics,
        pose,
        width,
        height,
        supersampling,
        z_near,
        z_far,
    );
    let count = positions.len();
    let mut point_uv = vec![[0.0f32; 2]; count];
    let mut point_z = vec![0.0f32; count];
    let mut point_fine_pixel = vec![NO_POINT; count];
    let records = PointRecords {
        uv: &mut point_uv,
        z: &mut point_z,
        fine_pixel: &mut point_fine_pixel,
    };
    let mut scratch = raster::Scratch::take();
    raster::rasterise(&projector, positions, None, Some(records), &mut scratch);
    let fine_pixel_point = scratch
        .slots
        .par_iter()
        .with_min_len(4096)
        .map(|&slot| raster::key_index(slot))
        .collect();
    scratch.give_back();
    // Fine-grid coordinates → W×H coordinates: pixel edges -0.5 and s·W-0.5 map to -0.5, W-0.5.
    let scale = 1.0 / supersampling as f32;
    point_uv.par_iter_mut().with_min_len(4096).for_each(|uv| {
        uv[0] = (uv[0] + 0.5) * scale - 0.5;
        uv[1] = (uv[1] + 0.5) * scale - 0.5;
    });
    Association {
        width,
        height,
        supersampling,
        fine_pixel_point,
        point_uv,
        point_z,
        point_fine_pixel,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn camera() -> (Intrinsics, Pose) {
        (
            Intrinsics::new(40.0, 40.0, 15.5, 11.5).unwrap(),
            Pose::identity(),
        )
    }

    /// World point that projects to W×H coordinates `(u, v)` at depth `z` for [`camera`].
    fn at(u: f64, v: f64, z: f64) -> [f32; 3] {
        let (k, _) = camera();
        let p = k.unproject(u, v, z);
        [p.x as f32, p.y as f32, p.z as f32]
    }

    #[test]
    fn front_most_point_wins_each_fine_pixel() {
        let (k, pose) = camera();
        // Points 0 and 1 share a fine pixel (1 is nearer); 2 sits in the other half of the
        // same W×H pixel; 3 is behind the camera; 4 is off the image; 5 ties with 1 in depth
        // and loses on index.
        let positions = vec![
            at(10.2, 5.2, 3.0),
            at(10.2, 5.2, 2.0),
            at(9.8, 5.2, 4.0),
            [0.0, 0.0, -1.0],
            at(40.0, 5.0, 2.0),
            at(10.21, 5.21, 2.0),
        ];
        let association = associate(&positions, &k, &pose, 32, 24, 2, 0.1, 100.0);
        assert_eq!(association.fine_pixel_point.len(), 64 * 48);
        assert!(association.is_matched(1));
        assert!(!association.is_matched(0));
        assert!(association.is_matched(2));
        assert!(!association.is_matched(3));
        assert!(!association.is_matched(4));
        assert!(!association.is_matched(5));
        // Fine pixel of (10.2, 5.2): ((10.2 + 0.5)·2 − 0.5) = 20.9 → 21, 20.9 → row 11.
        assert_eq!(association.fine_pixel_point[11 * 64 + 21], 1);
        assert_eq!(association.fine_pixel_point[11 * 64 + 20], 2);
        assert_eq!(association.points_at(10, 5), vec![1, 2]);
        let [u, v] = association.point_uv[0];
        assert!((u - 10.2).abs() < 1e-4 && (v - 5.2).abs() < 1e-4);
        assert!((association.point_z[2] - 4.0).abs() < 1e-6);
        assert!(association.point_uv[3][0].is_nan() && association.point_z[3].is_nan());
        assert!((association.point_uv[4][0] - 40.0).abs() < 1e-3);
        let covered = association.covered_pixels();
        assert_eq!(covered.iter().filter(|&&c| c).count(), 1);
        assert!(covered[5 * 32 + 10]);
    }

    #[test]
    fn moved_camera_sees_points_where_projection_says() {
        let k = Intrinsics::new(30.0, 30.0, 15.5, 11.5).unwrap();
        let rotation = nalgebra::Rotation3::from_euler_angles(0.05, -0.1, 0.2).into_inner();
        let pose = Pose::from_rotation_translation(rotation, Vector3::new(0.2, -0.1, 0.5));
        let positions: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let t = i as f32 / 200.0;
                [t - 0.5, 0.3 * (7.0 * t).sin(), 2.0 + t]
            })
            .collect();
        let association = associate(&positions, &k, &pose, 32, 24, 1, 0.1, 100.0);
        for (i, p) in positions.iter().enumerate() {
            let world = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (u, v, z) = crate::projection::project_world(&world, &k, &pose).unwrap();
            let [au, av] = association.point_uv[i];
            assert!((au as f64 - u).abs() < 1e-3 && (av as f64 - v).abs() < 1e-3);
            assert!((association.point_z[i] as f64 - z).abs() < 1e-5);
        }
        assert!((0..positions.len()).any(|i| association.is_matched(i)));
    }
}
