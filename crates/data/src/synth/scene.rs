//! A random scene: a textured room (an inward-facing box: floor, ceiling, four walls), 4–12
//! textured objects (boxes, spheres, cylinders) on smooth random trajectories, some of them
//! static, a moving camera and a fixed directional light.
//!
//! World axes follow the cameras' convention: y points down, so the floor is the room's +y face.

use super::rng::SynthRng;
use super::shapes::{Hit, Shape};
use super::textures::{Rgb, Texture};
use super::trajectory::{CameraPath, MotionRange, Trajectory};
use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};

/// One thing in the scene. Object 0 of a [`Scene`] is always the room.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// The shape, in the object's local frame.
    pub shape: Shape,
    /// Face `f` uses `textures[f % textures.len()]`.
    pub textures: Vec<Texture>,
    /// Its local-to-world motion over time.
    pub motion: Trajectory,
}

/// Ranges a random scene is drawn from.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneConfig {
    /// Number of foreground objects, inclusive range.
    pub objects: (usize, usize),
    /// Probability that an object does not move (at least one is static and one moves).
    pub static_probability: f64,
    /// Room extents in metres: width (x), height (y), depth (z) ranges.
    pub room_width: (f64, f64),
    /// Room height (y) range, metres.
    pub room_height: (f64, f64),
    /// Room depth (z) range, metres.
    pub room_depth: (f64, f64),
    /// How objects move.
    pub object_motion: MotionRange,
    /// Amplitude of the camera eye's wandering, metres per axis, and its angular frequencies.
    pub camera_motion: MotionRange,
    /// Amplitude of the wandering of the point the camera looks at.
    pub target_motion: MotionRange,
    /// Ambient share of the lighting; the directional light supplies `1 − ambient`.
    pub ambient: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            objects: (4, 12),
            static_probability: 0.35,
            room_width: (5.0, 8.0),
            room_height: (2.6, 3.6),
            room_depth: (6.0, 10.0),
            object_motion: MotionRange {
                amplitude: Vector3::new(0.8, 0.35, 0.8),
                omega: (0.05, 0.15),
                spin_rate: 0.08,
                wobble: 0.3,
            },
            camera_motion: MotionRange {
                amplitude: Vector3::new(0.35, 0.15, 0.35),
                omega: (0.03, 0.08),
                spin_rate: 0.0,
                wobble: 0.0,
            },
            target_motion: MotionRange {
                amplitude: Vector3::new(0.8, 0.3, 0.6),
                omega: (0.03, 0.08),
                spin_rate: 0.0,
                wobble: 0.0,
            },
            ambient: 0.35,
        }
    }
}

/// A random scene: the room, its objects, the camera path and the light.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Object 0 is the room.
    pub objects: Vec<SceneObject>,
    /// The camera's path over time.
    pub camera: CameraPath,
    /// Unit vector pointing towards the light, world space.
    pub light: Vector3<f64>,
    /// Ambient share of the lighting; the directional light supplies `1 − ambient`.
    pub ambient: f64,
}

/// A ray's first hit in a [`SceneState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    /// Index of the object hit in [`Scene::objects`].
    pub object: usize,
    /// The ray parameter and face of the hit.
    pub hit: Hit,
    /// The hit point in the object's local frame (it moves with the object).
    pub local: Vector3<f64>,
    /// The hit point in world space.
    pub world: Vector3<f64>,
}

/// An object's pose at one instant, prepared for fast ray tests.
#[derive(Clone, Debug)]
pub struct Placement {
    /// The object's local-to-world transform at this time.
    pub local_to_world: Isometry3<f64>,
    rotation: Matrix3<f64>,
    centre: Vector3<f64>,
    bound_squared: f64,
}

/// The scene frozen at one time: every object's placement.
pub struct SceneState<'a> {
    /// The scene.
    pub scene: &'a Scene,
    /// The time, in frames.
    pub time: f64,
    /// Every object's placement, by object index.
    pub placements: Vec<Placement>,
}

/// Rays start a hair in front of the camera so nothing behind it is hit.
const T_MIN: f64 = 1e-6;

impl Scene {
    /// A random scene for `seed`; the camera's first frame defines the view used to place
    /// objects, so that they start in view.
    pub fn random(seed: u64, config: &SceneConfig, field_of_view: (f64, f64)) -> Self {
        let mut rng = SynthRng::stream(seed, "scene", 0);
        let room_half = Vector3::new(
            rng.uniform(config.room_width.0, config.room_width.1) / 2.0,
            rng.uniform(config.room_height.0, config.room_height.1) / 2.0,
            rng.uniform(config.room_depth.0, config.room_depth.1) / 2.0,
        );
        let room_textures = (0..6).map(|_| Texture::random(&mut rng, 2.0)).collect();
        let room = SceneObject {
            shape: Shape::Box { half: room_half },
            textures: room_textures,
            motion: Trajectory::fixed(Vector3::zeros(), UnitQuaternion::identity()),
        };

        // The camera wanders near the back wall and looks towards the far half of the room.
        let eye_centre = Vector3::new(
            rng.uniform(-0.3, 0.3) * room_half.x,
            rng.uniform(-0.3, 0.2) * room_half.y,
            -room_half.z + 0.8 + config.camera_motion.amplitude.z,
        );
        let target_centre = Vector3::new(
            rng.uniform(-0.3, 0.3) * room_half.x,
            rng.uniform(-0.1, 0.3) * room_half.y,
            room_half.z * rng.uniform(0.0, 0.5),
        );
        let camera = CameraPath {
            eye: Trajectory::random(&mut rng, eye_centre, &config.camera_motion),
            target: Trajectory::random(&mut rng, target_centre, &config.target_motion),
        };

        let count = rng.int(config.objects.0, config.objects.1);
        let first_pose = camera.pose(0.0);
        let mut objects = vec![room];
        for index in 0..count {
            let shape = random_shape(&mut rng);
            let bound = shape.bounding_radius();
            let is_static = match index {
                0 => true,
                1 => false,
                _ => rng.chance(config.static_probability),
            };
            let reach = if is_static {
                Vector3::zeros()
            } else {
                config.object_motion.amplitude
            };
            // Far enough from the camera's wandering eye that they never meet.
            let clearance = bound + reach.norm() + config.camera_motion.amplitude.norm() + 0.4;
            let depth = rng.uniform(clearance, clearance + 3.0);
            let image_x = rng.uniform(-0.8, 0.8) * field_of_view.0;
            let image_y = rng.uniform(-0.6, 0.8) * field_of_view.1;
            let camera_point = Vector3::new(image_x * depth, image_y * depth, depth);
            let wanted = first_pose.camera_to_world_point(&camera_point);
            // Keep the object (and its motion) inside the room.
            let margin = (room_half - reach).map(|h| (h - bound - 0.05).max(0.0));
            let centre = Vector3::from_fn(|a, _| wanted[a].clamp(-margin[a], margin[a]));
            let motion = if is_static {
                let orientation =
                    UnitQuaternion::from_scaled_axis(rng.unit_vector() * rng.uniform(0.0, 3.0));
                Trajectory::fixed(centre, orientation)
            } else {
                Trajectory::random(&mut rng, centre, &config.object_motion)
            };
            let faces = match shape {
                Shape::Box { .. } => 6,
                Shape::Sphere { .. } => 1,
                Shape::Cylinder { .. } => 3,
            };
            let shared = Texture::random(&mut rng, bound * 2.0);
            let textures = if rng.chance(0.5) {
                vec![shared]
            } else {
                (0..faces)
                    .map(|_| Texture::random(&mut rng, bound * 2.0))
                    .collect()
            };
            objects.push(SceneObject {
                shape,
                textures,
                motion,
            });
        }

        let light = Vector3::new(rng.uniform(-0.5, 0.5), -1.0, rng.uniform(-0.7, 0.1)).normalize();
        Self {
            objects,
            camera,
            light,
            ambient: config.ambient,
        }
    }

    /// Every object's placement at `time` (frames).
    pub fn at(&self, time: f64) -> SceneState<'_> {
        let placements = self
            .objects
            .iter()
            .map(|object| {
                let local_to_world = object.motion.at(time);
                let bound = object.shape.bounding_radius();
                Placement {
                    rotation: local_to_world.rotation.to_rotation_matrix().into_inner(),
                    centre: local_to_world.translation.vector,
                    bound_squared: bound * bound,
                    local_to_world,
                }
            })
            .collect();
        SceneState {
            scene: self,
            time,
            placements,
        }
    }

    /// The Lambertian + ambient colour of a hit seen along `direction`. View-independent: the
    /// normal is only flipped to the side the ray comes from (the inside of the room).
    pub fn shade(&self, hit: &SurfaceHit, placement: &Placement, direction: &Vector3<f64>) -> Rgb {
        let object = &self.objects[hit.object];
        let surface = object.shape.surface(&hit.local, hit.hit.face);
        let mut normal = placement.rotation * surface.normal;
        if normal.dot(direction) > 0.0 {
            normal = -normal;
        }
        let lighting = self.ambient + (1.0 - self.ambient) * normal.dot(&self.light).max(0.0);
        let texture = &object.textures[hit.hit.face as usize % object.textures.len()];
        texture
            .albedo(surface.uv[0], surface.uv[1])
            .map(|c| c * lighting)
    }
}

impl SceneState<'_> {
    /// The first surface along `origin + t·direction`, `t > 0` (for a direction with camera
    /// z = 1, `t` is the z-depth).
    pub fn cast(&self, origin: &Vector3<f64>, direction: &Vector3<f64>) -> Option<SurfaceHit> {
        let dd = direction.dot(direction);
        let mut best: Option<(usize, Hit, Vector3<f64>)> = None;
        for (index, placement) in self.placements.iter().enumerate() {
            // Bounding-sphere rejection, also against the best hit so far.
            let offset = origin - placement.centre;
            let b = offset.dot(direction);
            let c = offset.dot(&offset) - placement.bound_squared;
            let discriminant = b * b - dd * c;
            if discriminant < 0.0 {
                continue;
            }
            let root = discriminant.sqrt();
            if (-b + root) / dd <= T_MIN {
                continue;
            }
            if let Some((_, hit, _)) = &best {
                if (-b - root) / dd >= hit.t {
                    continue;
                }
            }
            let local_origin = placement.rotation.tr_mul(&offset);
            let local_direction = placement.rotation.tr_mul(direction);
            let shape = &self.scene.objects[index].shape;
            if let Some(hit) = shape.intersect(&local_origin, &local_direction, T_MIN) {
                if best.as_ref().is_none_or(|(_, b, _)| hit.t < b.t) {
                    best = Some((index, hit, local_origin + local_direction * hit.t));
                }
            }
        }
        best.map(|(object, hit, local)| SurfaceHit {
            object,
            hit,
            local,
            world: origin + direction * hit.t,
        })
    }

    /// Where a surface point (given in its object's local frame) is at this state's time.
    pub fn world_point(&self, object: usize, local: &Vector3<f64>) -> Vector3<f64> {
        self.placements[object]
            .local_to_world
            .transform_point(&(*local).into())
            .coords
    }

    /// The placement of object `object` at this time.
    pub fn placement(&self, object: usize) -> &Placement {
        &self.placements[object]
    }
}

fn random_shape(rng: &mut SynthRng) -> Shape {
    match rng.int(0, 2) {
        0 => Shape::Box {
            half: Vector3::new(
                rng.uniform(0.15, 0.5),
                rng.uniform(0.15, 0.5),
                rng.uniform(0.15, 0.5),
            ),
        },
        1 => Shape::Sphere {
            radius: rng.uniform(0.2, 0.6),
        },
        _ => Shape::Cylinder {
            radius: rng.uniform(0.15, 0.45),
            half_height: rng.uniform(0.2, 0.7),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_scenes_have_static_and_moving_objects_inside_the_room() {
        for seed in 0..20 {
            let scene = Scene::random(seed, &SceneConfig::default(), (0.6, 0.45));
            let count = scene.objects.len() - 1;
            assert!((4..=12).contains(&count), "{count} objects");
            assert!(scene.objects[1..].iter().any(|o| o.motion.is_static()));
            assert!(scene.objects[1..].iter().any(|o| !o.motion.is_static()));
            let Shape::Box { half } = scene.objects[0].shape else {
                panic!("room is a box")
            };
            for object in &scene.objects[1..] {
                for k in 0..60 {
                    let p = object.motion.position(k as f64);
                    let r = object.shape.bounding_radius();
                    assert!(
                        (0..3).all(|a| p[a].abs() + r <= half[a] + 1e-9),
                        "object leaves the room"
                    );
                    let eye = scene.camera.eye.position(k as f64);
                    assert!((p - eye).norm() > r + 0.3, "object meets the camera");
                }
            }
        }
    }

    #[test]
    fn every_camera_ray_hits_something_and_the_room_encloses_the_camera() {
        let scene = Scene::random(3, &SceneConfig::default(), (0.6, 0.45));
        let state = scene.at(5.0);
        let pose = scene.camera.pose(5.0);
        let origin = pose.centre();
        for k in 0..100 {
            let camera_dir = Vector3::new(k as f64 / 50.0 - 1.0, (k % 7) as f64 / 7.0 - 0.5, 1.0);
            let direction = pose.camera_to_world_point(&camera_dir) - origin;
            let hit = state.cast(&origin, &direction).expect("a closed room");
            // t is the z-depth of the hit in the camera.
            let z = pose.world_to_camera_point(&hit.world).z;
            assert!((z - hit.hit.t).abs() < 1e-9);
            assert!((state.world_point(hit.object, &hit.local) - hit.world).norm() < 1e-9);
        }
    }
}
