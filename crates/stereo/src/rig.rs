//! The stereo rig of two posed cameras: the baseline is the right camera's centre seen from
//! the left camera, which for a rectified pair lies on the left camera's +x axis with no
//! rotation between the two. Anything else is refused rather than matched wrongly.

use crate::error::StereoError;
use tcod_geometry::Pose;

/// Largest rotation between the cameras, and largest share of the baseline off the x axis, a
/// pair may have and still count as rectified.
const MAX_ROTATION_DEGREES: f64 = 0.1;
const MAX_OFF_AXIS: f64 = 0.01;

/// The baseline in metres of a rectified pair with world-to-camera poses `left` and `right`.
pub fn baseline_from_poses(left: &Pose, right: &Pose) -> Result<f64, StereoError> {
    let offset = left.world_to_camera_point(&right.centre());
    let relative = right.rotation() * left.rotation().transpose();
    let cosine = ((relative.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let rotation = cosine.acos().to_degrees();
    let baseline = offset.x;
    let off_axis = offset.y.hypot(offset.z);
    // Written so that a NaN anywhere (degenerate poses) is refused too.
    let rectified =
        baseline > 0.0 && off_axis <= MAX_OFF_AXIS * baseline && rotation <= MAX_ROTATION_DEGREES;
    if !rectified {
        return Err(StereoError::NotRectified {
            offset: [offset.x, offset.y, offset.z],
            rotation_degrees: rotation,
        });
    }
    Ok(baseline)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_geometry::nalgebra::{Matrix3, Vector3};

    #[test]
    fn a_camera_to_the_right_gives_its_distance_and_others_are_refused() {
        let left =
            Pose::from_rotation_translation(Matrix3::identity(), Vector3::new(0.3, -1.0, 2.0));
        // The right camera sits 0.1 m along the left camera's +x: its translation is 0.1 less.
        let right =
            Pose::from_rotation_translation(Matrix3::identity(), Vector3::new(0.2, -1.0, 2.0));
        assert!((baseline_from_poses(&left, &right).unwrap() - 0.1).abs() < 1e-12);
        assert!(
            baseline_from_poses(&right, &left).is_err(),
            "swapped cameras"
        );
        let above =
            Pose::from_rotation_translation(Matrix3::identity(), Vector3::new(0.3, -1.1, 2.0));
        assert!(baseline_from_poses(&left, &above).is_err());
    }
}
