//! Analytic shapes in their own local frame: ray intersection, outward normal and 2-D texture
//! coordinates (metres along the surface).
//!
//! Rays are `o + t·d` with `d` *not* necessarily unit length: the renderer passes the camera ray
//! whose camera-space z component is 1, so the returned `t` is directly the z-depth (a rigid
//! transform to local coordinates keeps `t`). The planes of the room are the six faces of a
//! [`Shape::Box`] seen from inside: the first positive hit is then the exit point.

use nalgebra::Vector3;

/// A shape in its local frame, sizes in metres.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box centred at the origin with half-extents `half`.
    Box {
        /// Half the side along each local axis, metres.
        half: Vector3<f64>,
    },
    /// Sphere of `radius` centred at the origin.
    Sphere {
        /// Radius, metres.
        radius: f64,
    },
    /// Capped cylinder around the local z axis, z ∈ [−half_height, half_height].
    Cylinder {
        /// Radius, metres.
        radius: f64,
        /// Half the length along z, metres.
        half_height: f64,
    },
}

/// Where a ray meets a shape: the ray parameter and which face (box: `2·axis + positive`,
/// cylinder: 0 side, 1 bottom cap, 2 top cap, sphere: 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// The ray parameter of the hit: z-depth for the renderer's rays.
    pub t: f64,
    /// The face hit, numbered as above.
    pub face: u8,
}

/// Normal and texture coordinates of a surface point, in local coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// Unit outward normal.
    pub normal: Vector3<f64>,
    /// Texture coordinates, metres along the surface.
    pub uv: [f64; 2],
}

/// The smaller root of `a·t² + b·t + c` above `t_min`, if any (numerically stable form).
#[inline]
fn first_root_above(a: f64, b: f64, c: f64, t_min: f64) -> Option<(f64, f64)> {
    let discriminant = b * b - 4.0 * a * c;
    if discriminant < 0.0 || a == 0.0 {
        return None;
    }
    let q = -0.5 * (b + b.signum() * discriminant.sqrt());
    let (r0, r1) = (q / a, if q != 0.0 { c / q } else { q / a });
    let (near, far) = if r0 < r1 { (r0, r1) } else { (r1, r0) };
    Some((near, far)).filter(|&(_, far)| far > t_min)
}

impl Shape {
    /// Radius of a sphere around the local origin that contains the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Box { half } => half.norm(),
            Shape::Sphere { radius } => *radius,
            Shape::Cylinder {
                radius,
                half_height,
            } => radius.hypot(*half_height),
        }
    }

    /// Signed distance from local point `p` to the surface (negative inside). Exact for the
    /// sphere; for the box and the cylinder exact outside and on the surface, which is what
    /// "is this point on the surface" checks need.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Box { half } => {
                let q = p.abs() - half;
                q.map(|v| v.max(0.0)).norm() + q.max().min(0.0)
            }
            Shape::Sphere { radius } => p.norm() - radius,
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let (qr, qz) = (p.x.hypot(p.y) - radius, p.z.abs() - half_height);
                qr.max(0.0).hypot(qz.max(0.0)) + qr.max(qz).min(0.0)
            }
        }
    }

    /// The first hit of the ray `o + t·d` with `t > t_min`.
    pub fn intersect(&self, o: &Vector3<f64>, d: &Vector3<f64>, t_min: f64) -> Option<Hit> {
        match self {
            Shape::Box { half } => intersect_box(half, o, d, t_min),
            Shape::Sphere { radius } => {
                let (near, far) =
                    first_root_above(d.dot(d), 2.0 * o.dot(d), o.dot(o) - radius * radius, t_min)?;
                let t = if near > t_min { near } else { far };
                Some(Hit { t, face: 0 })
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => intersect_cylinder(*radius, *half_height, o, d, t_min),
        }
    }

    /// Normal and texture coordinates at local point `p` on `face`.
    pub fn surface(&self, p: &Vector3<f64>, face: u8) -> SurfacePoint {
        match self {
            Shape::Box { .. } => {
                let axis = (face / 2) as usize;
                let sign = if face % 2 == 1 { 1.0 } else { -1.0 };
                let mut normal = Vector3::zeros();
                normal[axis] = sign;
                let uv = match axis {
                    0 => [p.y, p.z],
                    1 => [p.x, p.z],
                    _ => [p.x, p.y],
                };
                SurfacePoint { normal, uv }
            }
            Shape::Sphere { radius } => SurfacePoint {
                normal: p / *radius,
                uv: [
                    radius * p.y.atan2(p.x),
                    radius * (p.z / radius).clamp(-1.0, 1.0).asin(),
                ],
            },
            Shape::Cylinder { radius, .. } => match face {
                0 => SurfacePoint {
                    normal: Vector3::new(p.x / radius, p.y / radius, 0.0),
                    uv: [radius * p.y.atan2(p.x), p.z],
                },
                1 => SurfacePoint {
                    normal: -Vector3::z(),
                    uv: [p.x, p.y],
                },
                _ => SurfacePoint {
                    normal: Vector3::z(),
                    uv: [p.x, p.y],
                },
            },
        }
    }
}

fn intersect_box(
    half: &Vector3<f64>,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    t_min: f64,
) -> Option<Hit> {
    let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
    let (mut near_face, mut far_face) = (0u8, 0u8);
    for axis in 0..3 {
        if d[axis] == 0.0 {
            if o[axis].abs() > half[axis] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[axis];
        let (t_lo, t_hi) = ((-half[axis] - o[axis]) * inv, (half[axis] - o[axis]) * inv);
        // Entering through the −face when moving in +axis direction, and vice versa.
        let (t_enter, enter_face, t_exit, exit_face) = if inv > 0.0 {
            (t_lo, 2 * axis as u8, t_hi, 2 * axis as u8 + 1)
        } else {
            (t_hi, 2 * axis as u8 + 1, t_lo, 2 * axis as u8)
        };
        if t_enter > t_near {
            t_near = t_enter;
            near_face = enter_face;
        }
        if t_exit < t_far {
            t_far = t_exit;
            far_face = exit_face;
        }
    }
    if t_near > t_far || t_far <= t_min {
        return None;
    }
    Some(if t_near > t_min {
        Hit {
            t: t_near,
            face: near_face,
        }
    } else {
        Hit {
            t: t_far,
            face: far_face,
        }
    })
}

fn intersect_cylinder(
    radius: f64,
    half_height: f64,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    t_min: f64,
) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    let mut consider = |t: f64, face: u8| {
        if t > t_min && best.is_none_or(|b| t < b.t) {
            best = Some(Hit { t, face });
        }
    };
    let a = d.x * d.x + d.y * d.y;
    if let Some((near, far)) = first_root_above(
        a,
        2.0 * (o.x * d.x + o.y * d.y),
        o.x * o.x + o.y * o.y - radius * radius,
        t_min,
    ) {
        for t in [near, far] {
            if (o.z + t * d.z).abs() <= half_height {
                consider(t, 0);
            }
        }
    }
    if d.z != 0.0 {
        for (z, face) in [(-half_height, 1u8), (half_height, 2u8)] {
            let t = (z - o.z) / d.z;
            let (x, y) = (o.x + t * d.x, o.y + t * d.y);
            if x * x + y * y <= radius * radius {
                consider(t, face);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on_surface(shape: &Shape, p: &Vector3<f64>) -> bool {
        match shape {
            Shape::Box { half } => {
                let inside = (0..3).all(|a| p[a].abs() <= half[a] + 1e-9);
                inside && (0..3).any(|a| (p[a].abs() - half[a]).abs() < 1e-9)
            }
            Shape::Sphere { radius } => (p.norm() - radius).abs() < 1e-9,
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let r = p.x.hypot(p.y);
                let side = (r - radius).abs() < 1e-9 && p.z.abs() <= half_height + 1e-9;
                let cap = (p.z.abs() - half_height).abs() < 1e-9 && r <= radius + 1e-9;
                side || cap
            }
        }
    }

    #[test]
    fn random_rays_hit_the_surface_and_nothing_closer() {
        let shapes = [
            Shape::Box {
                half: Vector3::new(0.5, 0.3, 0.8),
            },
            Shape::Sphere { radius: 0.7 },
            Shape::Cylinder {
                radius: 0.4,
                half_height: 0.6,
            },
        ];
        let mut rng = super::super::rng::SynthRng::new(1);
        for shape in &shapes {
            let mut hits = 0;
            for _ in 0..2000 {
                let o = rng.unit_vector() * 3.0;
                let target = rng.unit_vector() * 0.6;
                let d = (target - o) * rng.uniform(0.3, 2.0);
                let Some(hit) = shape.intersect(&o, &d, 1e-9) else {
                    continue;
                };
                hits += 1;
                let p = o + d * hit.t;
                assert!(on_surface(shape, &p), "{shape:?}: {p:?} not on the surface");
                assert!(shape.signed_distance(&p).abs() < 1e-9);
                assert!(
                    shape.signed_distance(&(p * 0.9)) < 0.0
                        && shape.signed_distance(&(p * 1.1)) > 0.0
                );
                // Marching along the ray before the hit never enters the shape.
                for k in 1..50 {
                    let q = o + d * (hit.t * k as f64 / 50.0 - 1e-6);
                    let inside = match shape {
                        Shape::Box { half } => (0..3).all(|a| q[a].abs() < half[a] - 1e-6),
                        Shape::Sphere { radius } => q.norm() < radius - 1e-6,
                        Shape::Cylinder {
                            radius,
                            half_height,
                        } => q.x.hypot(q.y) < radius - 1e-6 && q.z.abs() < half_height - 1e-6,
                    };
                    assert!(
                        !inside,
                        "{shape:?}: the ray was inside before its first hit"
                    );
                }
                let surface = shape.surface(&p, hit.face);
                assert!((surface.normal.norm() - 1.0).abs() < 1e-9);
                // The outward normal faces the ray origin at an entry point.
                assert!(surface.normal.dot(&d) < 1e-9);
            }
            assert!(hits > 200, "{shape:?}: only {hits} hits");
        }
    }

    #[test]
    fn a_ray_from_inside_a_box_hits_its_wall_with_z_as_parameter() {
        let room = Shape::Box {
            half: Vector3::new(2.0, 1.5, 3.0),
        };
        // Direction with z = 1: t is the z distance travelled.
        let hit = room
            .intersect(
                &Vector3::new(0.0, 0.0, -1.0),
                &Vector3::new(0.1, 0.0, 1.0),
                1e-9,
            )
            .unwrap();
        assert!((hit.t - 4.0).abs() < 1e-12);
        assert_eq!(hit.face, 5);
        let surface = room.surface(&Vector3::new(0.4, 0.2, 3.0), hit.face);
        assert_eq!(surface.normal, Vector3::z());
        assert_eq!(surface.uv, [0.4, 0.2]);
        assert!(room
            .intersect(
                &Vector3::new(0.0, 5.0, 0.0),
                &Vector3::new(1.0, 0.0, 0.0),
                1e-9
            )
            .is_none());
    }
}
