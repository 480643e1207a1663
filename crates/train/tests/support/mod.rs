//! An analytic scene for the sample tests: a textured wall at z = 6 m (world), and a square
//! object at 2.5 m that slides along +x, seen by a camera that translates and turns. Depth is
//! exact (ray–plane intersections), so a reprojection can be checked to the last per mille.

#![allow(dead_code)]

use std::sync::Arc;

use tcod_geometry::nalgebra::{Matrix3, Rotation3, Vector3};
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};
use tcod_train::samples::SampleError;
use tcod_train::sources::sequence::{SequenceSource, TrainingFrame};

pub const WALL_Z: f64 = 6.0;
pub const OBJECT_Z: f64 = 2.5;
pub const OBJECT_HALF: f64 = 0.35;

/// What the camera and the object do from frame to frame.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    /// Camera x translation per frame, metres.
    pub camera_step: f64,
    /// Camera yaw per frame, radians.
    pub yaw_step: f64,
    /// Object x translation per frame, metres.
    pub object_step: f64,
}

pub struct AnalyticScene {
    pub width: usize,
    pub height: usize,
    pub frames: usize,
    pub motion: Motion,
    /// A pixel of every frame with a depth spike and a pure red colour (alignment tests).
    pub marker: Option<(usize, usize)>,
}

impl AnalyticScene {
    pub fn new(width: usize, height: usize, frames: usize, motion: Motion) -> Self {
        Self {
            width,
            height,
            frames,
            motion,
            marker: None,
        }
    }

    pub fn intrinsics(&self) -> Intrinsics {
        let f = 0.9 * self.width as f64;
        Intrinsics::new(
            f,
            f,
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        )
        .unwrap()
    }

    pub fn pose(&self, frame: usize) -> Pose {
        let t = frame as f64;
        let rotation: Matrix3<f64> =
            Rotation3::from_euler_angles(0.0, self.motion.yaw_step * t, 0.0).into_inner();
        let centre = Vector3::new(self.motion.camera_step * t, 0.0, 0.0);
        // World-to-camera: x_c = R (x_w − c).
        Pose::from_rotation_translation(rotation, -(rotation * centre))
    }

    pub fn object_centre_x(&self, frame: usize) -> f64 {
        -0.3 + self.motion.object_step * frame as f64
    }

    /// Ground truth of one frame: depth and the object mask.
    pub fn render(&self, frame: usize) -> (DepthMap, Image<u8>, Image<f32>) {
        let k = self.intrinsics();
        let pose = self.pose(frame);
        let c2w = pose.camera_to_world();
        let origin = Vector3::new(c2w[(0, 3)], c2w[(1, 3)], c2w[(2, 3)]);
        let rotation = c2w.fixed_view::<3, 3>(0, 0).into_owned();
        let mut depth = Image::new(self.width, self.height, 1);
        let mut object = Image::new(self.width, self.height, 1);
        let mut rgb = Image::new(self.width, self.height, 3);
        let ox = self.object_centre_x(frame);
        for y in 0..self.height {
            for x in 0..self.width {
                let ray_cam = Vector3::new((x as f64 - k.cx) / k.fx, (y as f64 - k.cy) / k.fy, 1.0);
                let ray = rotation * ray_cam;
                let hit = |z: f64| {
                    let s = (z - origin.z) / ray.z;
                    (s, origin + ray * s)
                };
                let (s_obj, p_obj) = hit(OBJECT_Z);
                let on_object = (p_obj.x - ox).abs() <= OBJECT_HALF
                    && p_obj.y.abs() <= OBJECT_HALF
                    && s_obj > 0.0;
                let (s, p, colour) = if on_object {
                    (s_obj, p_obj, [0.2, 0.8, 0.3])
                } else {
                    let (s, p) = hit(WALL_Z);
                    let checker = ((p.x * 4.0).floor() + (p.y * 4.0).floor()) as i64 % 2 == 0;
                    let v = if checker { 0.75 } else { 0.35 };
                    (s, p, [v, v * 0.9, 0.5 + 0.3 * (p.x * 0.5).sin().abs()])
                };
                let _ = p;
                // z-depth of the hit: the ray's camera z is 1 per unit of s.
                depth.set(x, y, 0, s as f32);
                object.set(x, y, 0, u8::from(on_object));
                rgb.pixel_mut(x, y)
                    .copy_from_slice(&colour.map(|c| c as f32));
            }
        }
        if let Some((mx, my)) = self.marker {
            depth.set(mx, my, 0, 1.0);
            rgb.pixel_mut(mx, my).copy_from_slice(&[1.0, 0.0, 0.0]);
        }
        (depth, object, rgb)
    }
}

impl SequenceSource for AnalyticScene {
    fn name(&self) -> &str {
        "analytic"
    }

    fn frame_count(&self) -> usize {
        self.frames
    }

    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        AnalyticScene::intrinsics(self)
    }

    fn frame(&self, index: usize) -> Result<Arc<TrainingFrame>, SampleError> {
        let (gt, _, rgb) = self.render(index);
        // The "estimate": the ground truth 2 % too far, so it is never exactly g.
        let depth = gt.map(|&d| d * 1.02);
        Ok(Arc::new(TrainingFrame {
            pose: self.pose(index),
            rgb: rgb.map(|&v| (v * 255.0).round().clamp(0.0, 255.0) as u8),
            depth,
            gt,
        }))
    }
}
