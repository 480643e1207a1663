//! Cameras and the project's one set of conventions.
//!
//! - Camera axes are OpenCV's: x right, y down, z forward.
//! - A pose is the 4×4 **world-to-camera** transform, `X_cam = T · X_world`.
//! - Depth is the z coordinate in camera space (not the length of the ray), in metres.
//! - Pixel `(x, y)` has its centre at the continuous coordinate `(x, y)`, so
//!   `u = fx·X/Z + cx` lands on pixel centres at integers.
//!
//! Everything else (Blender/OpenGL axes, camera-to-world files) is converted at the edges with
//! the functions below.

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Errors of camera parameters read from files or given by users.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("intrinsics must be finite with positive focal lengths, got fx={fx} fy={fy} cx={cx} cy={cy}")]
    BadIntrinsics { fx: f64, fy: f64, cx: f64, cy: f64 },
    #[error(
        "intrinsics fx={fx} fy={fy} cx={cx} cy={cy} do not fit a {width}x{height} image: {reason}"
    )]
    ImplausibleIntrinsics {
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        width: usize,
        height: usize,
        reason: &'static str,
    },
    #[error("pose has a non-finite entry")]
    NonFinitePose,
    #[error("pose is not invertible")]
    SingularPose,
    #[error("pose bottom row is {0:?}, expected [0, 0, 0, 1]")]
    NotAffine([f64; 4]),
    #[error("pose rotation is not orthonormal with determinant +1 (max deviation {0:.3e})")]
    NotRigid(f64),
}

impl Intrinsics {
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self, CameraError> {
        let intrinsics = Self { fx, fy, cx, cy };
        intrinsics.validate()?;
        Ok(intrinsics)
    }

    /// Checks finiteness and positive focal lengths.
    pub fn validate(&self) -> Result<(), CameraError> {
        let Self { fx, fy, cx, cy } = *self;
        let finite = [fx, fy, cx, cy].iter().all(|v| v.is_finite());
        if !finite || fx <= 0.0 || fy <= 0.0 {
            return Err(CameraError::BadIntrinsics { fx, fy, cx, cy });
        }
        Ok(())
    }

    /// [`Intrinsics::validate`], and a camera that could have taken a `width`×`height` image:
    /// a field of view between about 0.1° and 179° on each axis (focal between W/230 and 600·W)
    /// and the principal point within one image size of the image. Anything else is a unit or
    /// field mix-up (e.g. focal in millimetres, or 1e308), whose projections would be silently
    /// meaningless.
    pub fn validate_for_image(&self, width: usize, height: usize) -> Result<(), CameraError> {
        self.validate()?;
        let Self { fx, fy, cx, cy } = *self;
        let (w, h) = (width.max(1) as f64, height.max(1) as f64);
        let reason = if !(w / 230.0..=600.0 * w).contains(&fx) {
            Some("fx gives a field of view outside 0.1°–179°")
        } else if !(h / 230.0..=600.0 * h).contains(&fy) {
            Some("fy gives a field of view outside 0.1°–179°")
        } else if !(-w..=2.0 * w).contains(&cx) || !(-h..=2.0 * h).contains(&cy) {
            Some("the principal point lies more than one image size outside the image")
        } else {
            None
        };
        match reason {
            Some(reason) => Err(CameraError::ImplausibleIntrinsics {
                fx,
                fy,
                cx,
                cy,
                width,
                height,
                reason,
            }),
            None => Ok(()),
        }
    }

    /// The same camera seen at another resolution. Pixel centres sit at integers, so the
    /// image edge `-0.5` maps to `-0.5`: `c' = (c + 0.5)·s − 0.5`.
    pub fn rescaled(&self, from: (usize, usize), to: (usize, usize)) -> Self {
        let sx = to.0 as f64 / from.0 as f64;
        let sy = to.1 as f64 / from.1 as f64;
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    /// The same camera after cropping `left` columns and `top` rows away.
    pub fn cropped(&self, left: usize, top: usize) -> Self {
        Self {
            cx: self.cx - left as f64,
            cy: self.cy - top as f64,
            ..*self
        }
    }

    /// The 3×3 matrix `K`.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Reads `fx, fy, cx, cy` from the top-left of a 3×3 or 4×4 `K`.
    pub fn from_matrix_entries(k: &[[f64; 3]; 3]) -> Result<Self, CameraError> {
        Self::new(k[0][0], k[1][1], k[0][2], k[1][2])
    }

    /// Camera-space point of pixel `(u, v)` at z-depth `z`.
    #[inline]
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }

    /// Pixel coordinates and z of a camera-space point; `None` behind the camera (z ≤ 0).
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        if p.z <= 0.0 || !p.z.is_finite() {
            return None;
        }
        Some((
            self.fx * p.x / p.z + self.cx,
            self.fy * p.y / p.z + self.cy,
            p.z,
        ))
    }
}

/// A camera pose, stored as the 4×4 world-to-camera transform in OpenCV axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    world_to_camera: Matrix4<f64>,
    camera_to_world: Matrix4<f64>,
}

/// How far a rotation may be from orthonormal before a pose is rejected as non-rigid.
const RIGIDITY_TOLERANCE: f64 = 1e-3;

impl Pose {
    pub fn identity() -> Self {
        Self {
            world_to_camera: Matrix4::identity(),
            camera_to_world: Matrix4::identity(),
        }
    }

    /// From a world-to-camera matrix; checks it is finite, affine, invertible and rigid.
    pub fn from_world_to_camera(world_to_camera: Matrix4<f64>) -> Result<Self, CameraError> {
        let world_to_camera = checked_rigid(world_to_camera)?;
        let camera_to_world = invert_rigid(&world_to_camera)?;
        Ok(Self {
            world_to_camera,
            camera_to_world,
        })
    }

    /// From a camera-to-world matrix (the convention of ScanNet and most SLAM outputs).
    pub fn from_camera_to_world(camera_to_world: Matrix4<f64>) -> Result<Self, CameraError> {
        let camera_to_world = checked_rigid(camera_to_world)?;
        let world_to_camera = invert_rigid(&camera_to_world)?;
        Ok(Self {
            world_to_camera,
            camera_to_world,
        })
    }

    /// From 16 numbers in row-major order (world-to-camera), as `sequence.json` stores them.
    pub fn from_row_major(values: &[f64; 16]) -> Result<Self, CameraError> {
        Self::from_world_to_camera(Matrix4::from_row_slice(values))
    }

    /// From a rotation and translation of world-to-camera: `X_cam = R·X_world + t`.
    pub fn from_rotation_translation(rotation: Matrix3<f64>, translation: Vector3<f64>) -> Self {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rotation);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&translation);
        Self::from_world_to_camera(m).expect("a rotation and a translation make a rigid pose")
    }

    /// A camera at `eye` looking at `target`, with image-up roughly along `up` (OpenCV axes:
    /// the camera's y points down, so its y axis is −up projected).
    pub fn look_at(eye: Point3<f64>, target: Point3<f64>, up: Vector3<f64>) -> Self {
        let z = (target - eye).normalize();
        let x = (-up).cross(&z).normalize();
        let y = z.cross(&x);
        let rotation = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let translation = -(rotation * eye.coords);
        Self::from_rotation_translation(rotation, translation)
    }

    pub fn world_to_camera(&self) -> &Matrix4<f64> {
        &self.world_to_camera
    }

    pub fn camera_to_world(&self) -> &Matrix4<f64> {
        &self.camera_to_world
    }

    /// The 16 world-to-camera numbers in row-major order.
    pub fn to_row_major(&self) -> [f64; 16] {
        let mut out = [0.0; 16];
        for r in 0..4 {
            for c in 0..4 {
                out[r * 4 + c] = self.world_to_camera[(r, c)];
            }
        }
        out
    }

    pub fn rotation(&self) -> Matrix3<f64> {
        self.world_to_camera.fixed_view::<3, 3>(0, 0).into_owned()
    }

    pub fn translation(&self) -> Vector3<f64> {
        self.world_to_camera.fixed_view::<3, 1>(0, 3).into_owned()
    }

    /// The camera centre in world coordinates.
    pub fn centre(&self) -> Vector3<f64> {
        self.camera_to_world.fixed_view::<3, 1>(0, 3).into_owned()
    }

    #[inline]
    pub fn world_to_camera_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let m = &self.world_to_camera;
        Vector3::new(
            m[(0, 0)] * p.x + m[(0, 1)] * p.y + m[(0, 2)] * p.z + m[(0, 3)],
            m[(1, 0)] * p.x + m[(1, 1)] * p.y + m[(1, 2)] * p.z + m[(1, 3)],
            m[(2, 0)] * p.x + m[(2, 1)] * p.y + m[(2, 2)] * p.z + m[(2, 3)],
        )
    }

    #[inline]
    pub fn camera_to_world_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let m = &self.camera_to_world;
        Vector3::new(
            m[(0, 0)] * p.x + m[(0, 1)] * p.y + m[(0, 2)] * p.z + m[(0, 3)],
            m[(1, 0)] * p.x + m[(1, 1)] * p.y + m[(1, 2)] * p.z + m[(1, 3)],
            m[(2, 0)] * p.x + m[(2, 1)] * p.y + m[(2, 2)] * p.z + m[(2, 3)],
        )
    }

    /// The transform taking camera coordinates of `self` to camera coordinates of `other`.
    pub fn relative_to(&self, other: &Pose) -> Matrix4<f64> {
        other.world_to_camera * self.camera_to_world
    }

    /// This pose after the world is moved by `motion` (world-to-world): `T' = T · motion⁻¹`.
    pub fn compose_world_motion(&self, motion: &Matrix4<f64>) -> Result<Self, CameraError> {
        let inverse = motion.try_inverse().ok_or(CameraError::SingularPose)?;
        Self::from_world_to_camera(self.world_to_camera * inverse)
    }
}

/// How far the bottom row may be from `[0, 0, 0, 1]`: matrices inverted by other tools often
/// end in `1.0000000000000002`. Within it the row is snapped to the exact value.
const AFFINE_TOLERANCE: f64 = 1e-9;

/// Checks a rigid transform and returns it with its bottom row exactly `[0, 0, 0, 1]`.
fn checked_rigid(mut m: Matrix4<f64>) -> Result<Matrix4<f64>, CameraError> {
    if m.iter().any(|v| !v.is_finite()) {
        return Err(CameraError::NonFinitePose);
    }
    let bottom = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    let ideal = [0.0, 0.0, 0.0, 1.0];
    if bottom
        .iter()
        .zip(ideal)
        .any(|(v, i)| (v - i).abs() > AFFINE_TOLERANCE)
    {
        return Err(CameraError::NotAffine(bottom));
    }
    for (c, value) in ideal.into_iter().enumerate() {
        m[(3, c)] = value;
    }
    let r = m.fixed_view::<3, 3>(0, 0);
    if r.determinant().abs() < 1e-12 {
        return Err(CameraError::SingularPose);
    }
    let deviation = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det_error = (r.determinant() - 1.0).abs();
    let worst = deviation.max(det_error);
    if worst > RIGIDITY_TOLERANCE {
        return Err(CameraError::NotRigid(worst));
    }
    Ok(m)
}

/// The inverse of a checked rigid transform, with its bottom row exactly `[0, 0, 0, 1]`.
fn invert_rigid(m: &Matrix4<f64>) -> Result<Matrix4<f64>, CameraError> {
    let mut inverse = m.try_inverse().ok_or(CameraError::SingularPose)?;
    for (c, value) in [0.0, 0.0, 0.0, 1.0].into_iter().enumerate() {
        inverse[(3, c)] = value;
    }
    Ok(inverse)
}

/// The axis flip between OpenGL/Blender cameras (x right, y up, z backward) and OpenCV cameras
/// (x right, y down, z forward). It is its own inverse.
pub fn opengl_to_opencv_axes() -> Matrix4<f64> {
    Matrix4::from_diagonal(&nalgebra::Vector4::new(1.0, -1.0, -1.0, 1.0))
}

/// A camera-to-world matrix in OpenGL/Blender camera axes → our pose.
pub fn pose_from_opengl_camera_to_world(
    camera_to_world_gl: Matrix4<f64>,
) -> Result<Pose, CameraError> {
    Pose::from_camera_to_world(camera_to_world_gl * opengl_to_opencv_axes())
}

/// A world-to-camera matrix in OpenGL/Blender camera axes → our pose.
pub fn pose_from_opengl_world_to_camera(
    world_to_camera_gl: Matrix4<f64>,
) -> Result<Pose, CameraError> {
    Pose::from_world_to_camera(opengl_to_opencv_axes() * world_to_camera_gl)
}

/// Our pose → a camera-to-world matrix in OpenGL/Blender camera axes.
pub fn pose_to_opengl_camera_to_world(pose: &Pose) -> Matrix4<f64> {
    pose.camera_to_world() * opengl_to_opencv_axes()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_that_no_camera_of_the_image_size_has_are_refused() {
        let ok = Intrinsics {
            fx: 525.0,
            fy: 525.0,
            cx: 319.5,
            cy: 239.5,
        };
        assert_eq!(ok.validate_for_image(640, 480), Ok(()));
        for (bad, what) in [
            (Intrinsics { fx: 1e308, ..ok }, "fx"),
            (Intrinsics { fy: 1.0, ..ok }, "fy"),
            (Intrinsics { cx: 5000.0, ..ok }, "principal point"),
            (Intrinsics { cy: -600.0, ..ok }, "principal point"),
        ] {
            let error = bad.validate_for_image(640, 480).unwrap_err().to_string();
            assert!(error.contains(what) && error.contains("640x480"), "{error}");
        }
        // A tiny image keeps a proportionate camera.
        let tiny = Intrinsics {
            fx: 2.0,
            fy: 2.0,
            cx: 0.5,
            cy: 0.5,
        };
        assert_eq!(tiny.validate_for_image(2, 2), Ok(()));
    }

    fn some_pose() -> Pose {
        let rotation = nalgebra::Rotation3::from_euler_angles(0.1, -0.3, 0.7).into_inner();
        Pose::from_rotation_translation(rotation, Vector3::new(0.5, -1.0, 2.0))
    }

    #[test]
    fn world_camera_round_trip() {
        let pose = some_pose();
        let p = Vector3::new(1.0, 2.0, 3.0);
        let back = pose.camera_to_world_point(&pose.world_to_camera_point(&p));
        assert!((back - p).norm() < 1e-12);
        let again = Pose::from_camera_to_world(*pose.camera_to_world()).unwrap();
        // An inverse fed back in as a pose is accepted (its bottom row is exact).
        let swapped = Pose::from_world_to_camera(*pose.camera_to_world()).unwrap();
        assert_eq!(swapped.camera_to_world()[(3, 3)], 1.0);
        let mut nearly = *pose.world_to_camera();
        nearly[(3, 3)] = 1.0 + 2e-16;
        assert_eq!(Pose::from_world_to_camera(nearly).unwrap(), pose);
        assert!(
            (again.world_to_camera() - pose.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
        let rows = Pose::from_row_major(&pose.to_row_major()).unwrap();
        assert_eq!(rows, pose);
    }

    #[test]
    fn opengl_conversion_round_trips_and_flips_axes() {
        let pose = some_pose();
        let gl = pose_to_opengl_camera_to_world(&pose);
        let back = pose_from_opengl_camera_to_world(gl).unwrap();
        assert!(
            (back.world_to_camera() - pose.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
        // A point in front of an OpenGL camera has negative z there and positive z for us.
        let ahead_gl = gl * nalgebra::Vector4::new(0.0, 0.0, -2.0, 1.0);
        let cam = pose.world_to_camera_point(&ahead_gl.xyz());
        assert!((cam - Vector3::new(0.0, 0.0, 2.0)).norm() < 1e-12);
        let w2c_gl = gl.try_inverse().unwrap();
        let from_w2c = pose_from_opengl_world_to_camera(w2c_gl).unwrap();
        assert!(
            (from_w2c.world_to_camera() - pose.world_to_camera())
                .abs()
                .max()
                < 1e-12
        );
    }

    #[test]
    fn bad_poses_are_rejected() {
        let mut m = *some_pose().world_to_camera();
        m[(0, 0)] = f64::NAN;
        assert_eq!(
            Pose::from_world_to_camera(m),
            Err(CameraError::NonFinitePose)
        );
        assert_eq!(
            Pose::from_world_to_camera(Matrix4::zeros()),
            Err(CameraError::NotAffine([0.0, 0.0, 0.0, 0.0]))
        );
        let mut scaled = Matrix4::identity() * 2.0;
        scaled[(3, 3)] = 1.0;
        assert!(matches!(
            Pose::from_world_to_camera(scaled),
            Err(CameraError::NotRigid(_))
        ));
    }

    #[test]
    fn projection_inverts_unprojection() {
        let k = Intrinsics::new(500.0, 480.0, 320.0, 240.0).unwrap();
        let p = k.unproject(100.25, 300.5, 2.5);
        let (u, v, z) = k.project(&p).unwrap();
        assert!((u - 100.25).abs() < 1e-12 && (v - 300.5).abs() < 1e-12 && (z - 2.5).abs() < 1e-12);
        assert!(k.project(&Vector3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn rescaling_keeps_pixel_edges() {
        let k = Intrinsics::new(100.0, 100.0, 63.5, 31.5).unwrap();
        let half = k.rescaled((128, 64), (64, 32));
        assert_eq!(
            half,
            Intrinsics {
                fx: 50.0,
                fy: 50.0,
                cx: 31.5,
                cy: 15.5
            }
        );
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0).is_err());
    }

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let pose = Pose::look_at(
            Point3::new(1.0, -0.5, -3.0),
            Point3::new(0.0, 0.0, 0.0),
            Vector3::new(0.0, -1.0, 0.0),
        );
        let target = pose.world_to_camera_point(&Vector3::zeros());
        assert!(target.x.abs() < 1e-12 && target.y.abs() < 1e-12 && target.z > 0.0);
        assert!((pose.centre() - Vector3::new(1.0, -0.5, -3.0)).norm() < 1e-12);
    }
}
