//! Smooth random motion: positions as a sum of a few sines (bounded for any clip length,
//! infinitely differentiable) and orientations as a steady spin plus a sinusoidal wobble.
//! Time is measured in frames.

use super::rng::SynthRng;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// One sinusoidal component of a position: `amplitude · sin(omega·t + phase)`.
#[derive(Clone, Debug, PartialEq)]
pub struct SineTerm {
    /// Peak displacement along each world axis, metres.
    pub amplitude: Vector3<f64>,
    /// Angular frequency, radians per frame.
    pub omega: f64,
    /// Phase, radians.
    pub phase: f64,
}

/// How an object (or a point the camera uses) moves: `at(t)` is its local-to-world transform.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Position the sines oscillate around, world, metres.
    pub centre: Vector3<f64>,
    /// The sine components of the position.
    pub terms: Vec<SineTerm>,
    /// Base orientation, before spin and wobble.
    pub orientation: UnitQuaternion<f64>,
    /// The axis of the spin and the wobble.
    pub spin_axis: Unit<Vector3<f64>>,
    /// Radians per frame of steady rotation around `spin_axis`.
    pub spin_rate: f64,
    /// Amplitude (radians), angular frequency and phase of the wobble around `spin_axis`.
    pub wobble: [f64; 3],
}

/// Ranges for random trajectories.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionRange {
    /// Largest displacement from the centre along each world axis, metres.
    pub amplitude: Vector3<f64>,
    /// Angular frequency range of the position sines, radians per frame.
    pub omega: (f64, f64),
    /// Largest steady spin, radians per frame.
    pub spin_rate: f64,
    /// Largest wobble amplitude, radians.
    pub wobble: f64,
}

impl Trajectory {
    /// Never moves: `at(t)` is the same for every `t`.
    pub fn fixed(centre: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Self {
        Self {
            centre,
            terms: Vec::new(),
            orientation,
            spin_axis: Vector3::z_axis(),
            spin_rate: 0.0,
            wobble: [0.0; 3],
        }
    }

    /// A random smooth motion around `centre` within `range` (two or three sine terms whose
    /// amplitudes add up to at most `range.amplitude` per axis).
    pub fn random(rng: &mut SynthRng, centre: Vector3<f64>, range: &MotionRange) -> Self {
        let count = rng.int(2, 3);
        let mut weights: Vec<f64> = (0..count).map(|_| rng.uniform(0.2, 1.0)).collect();
        let total: f64 = weights.iter().sum();
        weights.iter_mut().for_each(|w| *w /= total);
        let terms = weights
            .into_iter()
            .map(|w| SineTerm {
                amplitude: range.amplitude.map(|a| a * w * rng.uniform(0.5, 1.0)),
                omega: rng.uniform(range.omega.0, range.omega.1),
                phase: rng.uniform(0.0, std::f64::consts::TAU),
            })
            .collect();
        let orientation = UnitQuaternion::from_scaled_axis(
            rng.unit_vector() * rng.uniform(0.0, std::f64::consts::PI),
        );
        Self {
            centre,
            terms,
            orientation,
            spin_axis: Unit::new_normalize(rng.unit_vector()),
            spin_rate: rng.uniform(-range.spin_rate, range.spin_rate),
            wobble: [
                rng.uniform(0.0, range.wobble),
                rng.uniform(range.omega.0, range.omega.1),
                rng.uniform(0.0, std::f64::consts::TAU),
            ],
        }
    }

    /// Whether it never moves.
    pub fn is_static(&self) -> bool {
        self.terms.iter().all(|t| t.amplitude == Vector3::zeros())
            && self.spin_rate == 0.0
            && self.wobble[0] == 0.0
    }

    /// Position at time `t` (frames), world coordinates, metres.
    pub fn position(&self, t: f64) -> Vector3<f64> {
        self.terms.iter().fold(self.centre, |p, term| {
            p + term.amplitude * (term.omega * t + term.phase).sin()
        })
    }

    /// Orientation at time `t` (frames).
    pub fn rotation(&self, t: f64) -> UnitQuaternion<f64> {
        let [amplitude, omega, phase] = self.wobble;
        let angle = self.spin_rate * t + amplitude * (omega * t + phase).sin();
        UnitQuaternion::from_axis_angle(&self.spin_axis, angle) * self.orientation
    }

    /// Local-to-world transform at time `t` (frames).
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position(t)), self.rotation(t))
    }
}

/// A camera path: the eye and the point it looks at both move smoothly; image-up is world −y
/// (the world uses the OpenCV-like convention y down, so the floor is at +y).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraPath {
    /// The camera centre's motion.
    pub eye: Trajectory,
    /// The motion of the point it looks at.
    pub target: Trajectory,
}

impl CameraPath {
    /// World-to-camera pose at time `t` (frames), OpenCV axes.
    pub fn pose(&self, t: f64) -> tcod_geometry::Pose {
        let eye = self.eye.position(t);
        let target = self.target.position(t);
        tcod_geometry::Pose::look_at(Point3::from(eye), Point3::from(target), -Vector3::y())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_motion_is_smooth_and_bounded() {
        let mut rng = SynthRng::new(4);
        let range = MotionRange {
            amplitude: Vector3::new(0.5, 0.2, 0.4),
            omega: (0.05, 0.1),
            spin_rate: 0.05,
            wobble: 0.2,
        };
        let centre = Vector3::new(1.0, 0.0, 2.0);
        let trajectory = Trajectory::random(&mut rng, centre, &range);
        assert!(!trajectory.is_static());
        for k in 0..200 {
            let t = k as f64 * 0.5;
            let offset = trajectory.position(t) - centre;
            assert!((0..3).all(|a| offset[a].abs() <= range.amplitude[a] + 1e-12));
            // Speed ≤ Σ A·ω ≤ amplitude·ω_max per axis.
            let step = (trajectory.position(t + 1.0) - trajectory.position(t)).norm();
            assert!(step <= range.amplitude.norm() * 0.1 + 1e-12, "step {step}");
            let turn = trajectory
                .rotation(t)
                .angle_to(&trajectory.rotation(t + 1.0));
            assert!(turn <= 0.05 + 0.2 * 0.1 + 1e-9, "turn {turn}");
        }
        let fixed = Trajectory::fixed(centre, UnitQuaternion::identity());
        assert!(fixed.is_static());
        assert_eq!(fixed.at(0.0), fixed.at(17.0));
    }

    #[test]
    fn the_camera_looks_at_its_target() {
        let path = CameraPath {
            eye: Trajectory::fixed(Vector3::new(0.0, -0.5, -2.0), UnitQuaternion::identity()),
            target: Trajectory::fixed(Vector3::new(0.5, 0.0, 2.0), UnitQuaternion::identity()),
        };
        let pose = path.pose(3.0);
        let target = pose.world_to_camera_point(&Vector3::new(0.5, 0.0, 2.0));
        assert!(target.x.abs() < 1e-12 && target.y.abs() < 1e-12 && target.z > 0.0);
        // World −y (up) appears towards the top of the image (negative camera y).
        let above = pose.world_to_camera_point(&Vector3::new(0.5, -1.0, 2.0));
        assert!(above.y < 0.0);
    }
}
