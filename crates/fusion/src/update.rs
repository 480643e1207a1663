//! Step 4 of docs/method.md §1: the update of the global point cloud from one fused frame.
//!
//! For every point `x` the association pass gives its sub-pixel projection `x̂` and whether it
//! won its fine pixel (visible and unoccluded). A won point in a static region
//! (`α[x̂] < 0.5`) is pulled towards the observation:
//! `x ← (β[x̂]·x + γ[x̂]·z_t[x̂])/(β[x̂]+γ[x̂])`, the colour likewise, `ρ ← β[x̂] + γ[x̂]`.
//! Every other point loses one (`ρ ← ρ − 1`). Pixels with `α ≥ 0.5`, or that no point
//! reached, become new points with `ρ = γ`. Confidences are clamped to `max_w` and points under
//! ε are removed.
//!
//! Choices the method leaves open, made here:
//! - `z_t[x̂]` is the back-projection of the bilinearly sampled `d_t` at `x̂` along the ray of
//!   `x̂`, so a point only moves along its viewing ray (no sideways drift from mixing four
//!   neighbouring rays); `d_t` is the observed depth (paper: "the inverse projection of d^t").
//! - A bilinear sample needs four valid depths (no blending across holes); where one is
//!   missing the nearest pixel's depth is used if valid, else the point is not updated.
//! - Points projecting into the outer half pixel of the image are sampled at the clamped
//!   coordinate, so the border rows and columns are updated like the interior.
//! - New points whose γ is already under ε are not inserted (they would be removed at once).

use crate::config::FusionConfig;
use crate::point_cloud::GlobalPointCloud;
use rayon::prelude::*;
use tcod_geometry::association::associate;
use tcod_geometry::sampling::{sample_depth, sample_into};
use tcod_geometry::{is_valid_depth, DepthMap, Image, Intrinsics, Pose};

/// The maps of one fused frame that the update reads.
pub struct UpdateInputs<'a> {
    /// The observed depth `d_t` (after the optional scale alignment).
    pub depth: &'a DepthMap,
    /// `c_t`, RGB in [0, 1].
    pub rgb: &'a Image<f32>,
    /// Θ's weight of the input per pixel.
    pub alpha: &'a Image<f32>,
    /// Φ's confidence of the blend `d_f` (Eq. 3).
    pub beta: &'a Image<f32>,
    /// Φ's confidence of the input `d_t` (Eq. 2).
    pub gamma: &'a Image<f32>,
    /// The frame's camera.
    pub intrinsics: &'a Intrinsics,
    /// The frame's world-to-camera pose.
    pub pose: &'a Pose,
}

/// What one update did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UpdateStats {
    /// Points blended with the observation.
    pub updated: usize,
    /// Points that lost one (not visible, occluded, dynamic or without a usable sample).
    pub decayed: usize,
    /// Points removed for ρ < ε.
    pub removed: usize,
    /// New points inserted from pixels.
    pub added: usize,
}

/// Updates `cloud` in place from one frame (docs/method.md §1 step 4).
pub fn update_point_cloud(
    cloud: &mut GlobalPointCloud,
    inputs: &UpdateInputs,
    config: &FusionConfig,
) -> UpdateStats {
    let (width, height) = inputs.depth.size();
    let association = associate(
        cloud.positions(),
        inputs.intrinsics,
        inputs.pose,
        width,
        height,
        config.match_supersampling,
        config.z_near,
        config.z_far,
    );
    let covered = association.covered_pixels();
    let threshold = config.static_alpha_threshold;
    let max_w = config.max_confidence;

    let (positions, colours, confidences) = cloud.arrays_mut();
    let updated: usize = positions
        .par_iter_mut()
        .zip(colours.par_iter_mut())
        .zip(confidences.par_iter_mut())
        .enumerate()
        .map(|(i, ((position, colour), rho))| {
            let observed = association
                .is_matched(i)
                .then(|| {
                    let [u, v] = association.point_uv[i];
                    observe_at(inputs, u as f64, v as f64, threshold)
                })
                .flatten();
            match observed {
                Some(observation) => {
                    let (b, g) = (observation.beta, observation.gamma);
                    let total = b + g;
                    for k in 0..3 {
                        position[k] =
                            ((b * position[k] as f64 + g * observation.world[k]) / total) as f32;
                        colour[k] = ((b * colour[k] as f64 + g * observation.colour[k] as f64)
                            / total) as f32;
                    }
                    *rho = (total as f32).min(max_w);
                    1
                }
                None => {
                    *rho = (*rho - 1.0).min(max_w);
                    0
                }
            }
        })
        .sum();
    let decayed = cloud.len() - updated;
    let epsilon = config.min_point_confidence;
    let removed = cloud.retain_by_confidence(|rho| rho >= epsilon);

    let added = insert_new_points(cloud, inputs, &covered, config);
    UpdateStats {
        updated,
        decayed,
        removed,
        added,
    }
}

/// Replaces the cloud by the back-projection of one depth map (the "No Global PC" ablation):
/// every valid pixel becomes a point with ρ = min(β + γ, max_w), the confidence a matched point
/// would receive there.
pub fn replace_with_frame(
    cloud: &mut GlobalPointCloud,
    depth: &DepthMap,
    inputs: &UpdateInputs,
    config: &FusionConfig,
) -> usize {
    cloud.clear();
    let width = depth.width();
    for (i, &z) in depth.data().iter().enumerate() {
        if !is_valid_depth(z) {
            continue;
        }
        let rho = (inputs.beta.data()[i] + inputs.gamma.data()[i]).min(config.max_confidence);
        if rho.is_nan() || rho < config.min_point_confidence {
            continue;
        }
        let (x, y) = (i % width, i / width);
        cloud.push(
            narrow(world_point(inputs, x as f64, y as f64, z as f64)),
            rgb_at(inputs.rgb, i),
            rho,
        );
    }
    cloud.len()
}

/// Pixels with α ≥ threshold, or not reached by any point, become new points with ρ = γ.
fn insert_new_points(
    cloud: &mut GlobalPointCloud,
    inputs: &UpdateInputs,
    covered: &[bool],
    config: &FusionConfig,
) -> usize {
    let width = inputs.depth.width();
    let before = cloud.len();
    for (i, &z) in inputs.depth.data().iter().enumerate() {
        if !is_valid_depth(z) {
            continue;
        }
        let dynamic = inputs.alpha.data()[i] >= config.static_alpha_threshold;
        if !dynamic && covered[i] {
            continue;
        }
        let rho = inputs.gamma.data()[i].min(config.max_confidence);
        if rho.is_nan() || rho < config.min_point_confidence {
            continue;
        }
        let (x, y) = (i % width, i / width);
        cloud.push(
            narrow(world_point(inputs, x as f64, y as f64, z as f64)),
            rgb_at(inputs.rgb, i),
            rho,
        );
    }
    cloud.len() - before
}

/// The observation a point at `(u, v)` is blended with.
struct Observation {
    world: [f64; 3],
    colour: [f32; 3],
    beta: f64,
    gamma: f64,
}

/// Samples α, β, γ, `d_t` and `c_t` at `(u, v)`; `None` when the point must not be updated.
fn observe_at(inputs: &UpdateInputs, u: f64, v: f64, threshold: f32) -> Option<Observation> {
    let (width, height) = inputs.depth.size();
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    let u = u.clamp(0.0, (width - 1) as f64);
    let v = v.clamp(0.0, (height - 1) as f64);
    let mut sample = [0.0f32; 3];
    if !sample_into(inputs.alpha, u, v, &mut sample) || sample[0].is_nan() || sample[0] >= threshold
    {
        return None;
    }
    let z = sample_depth(inputs.depth, u, v).or_else(|| {
        let z = inputs.depth.get(u.round() as usize, v.round() as usize, 0);
        is_valid_depth(z).then_some(z)
    })?;
    sample_into(inputs.beta, u, v, &mut sample);
    let beta = sample[0].max(0.0) as f64;
    sample_into(inputs.gamma, u, v, &mut sample);
    let gamma = sample[0].max(0.0) as f64;
    if (beta + gamma).is_nan() || beta + gamma <= 0.0 {
        return None;
    }
    let mut colour = [0.0f32; 3];
    sample_into(inputs.rgb, u, v, &mut colour);
    Some(Observation {
        world: world_point(inputs, u, v, z as f64),
        colour,
        beta,
        gamma,
    })
}

fn world_point(inputs: &UpdateInputs, u: f64, v: f64, z: f64) -> [f64; 3] {
    let world = inputs
        .pose
        .camera_to_world_point(&inputs.intrinsics.unproject(u, v, z));
    [world.x, world.y, world.z]
}

fn narrow(p: [f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

fn rgb_at(rgb: &Image<f32>, pixel: usize) -> [f32; 3] {
    let data = rgb.data();
    [data[3 * pixel], data[3 * pixel + 1], data[3 * pixel + 2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Maps {
        depth: DepthMap,
        rgb: Image<f32>,
        alpha: Image<f32>,
        beta: Image<f32>,
        gamma: Image<f32>,
    }

    fn maps(alpha_at_centre: f32) -> Maps {
        let mut alpha = Image::filled(8, 6, 1, 0.2f32);
        alpha.set(3, 2, 0, alpha_at_centre);
        Maps {
            depth: Image::filled(8, 6, 1, 2.0),
            rgb: Image::filled(8, 6, 3, 0.5),
            alpha,
            beta: Image::filled(8, 6, 1, 3.0),
            gamma: Image::filled(8, 6, 1, 1.0),
        }
    }

    /// A on the ray of pixel (3, 2) at z = 1, B behind it on the same ray, C behind the camera.
    fn cloud() -> GlobalPointCloud {
        let mut cloud = GlobalPointCloud::new();
        cloud.push([0.0, 0.0, 1.0], [0.0; 3], 4.0);
        cloud.push([0.0, 0.0, 3.0], [0.0; 3], 2.5);
        cloud.push([0.0, 0.0, -1.0], [0.0; 3], 0.5);
        cloud
    }

    fn run(cloud: &mut GlobalPointCloud, maps: &Maps) -> UpdateStats {
        // Pixel (3, 2) sits on the optical axis.
        let k = Intrinsics::new(10.0, 10.0, 3.0, 2.0).unwrap();
        let pose = Pose::identity();
        let inputs = UpdateInputs {
            depth: &maps.depth,
            rgb: &maps.rgb,
            alpha: &maps.alpha,
            beta: &maps.beta,
            gamma: &maps.gamma,
            intrinsics: &k,
            pose: &pose,
        };
        update_point_cloud(cloud, &inputs, &FusionConfig::default())
    }

    #[test]
    fn a_static_matched_point_is_blended_and_the_rest_decay() {
        let mut cloud = cloud();
        let stats = run(&mut cloud, &maps(0.2));
        assert_eq!((stats.updated, stats.decayed, stats.removed), (1, 2, 1));
        // Every pixel but A's has no point: 47 new points at d_t with ρ = γ.
        assert_eq!(stats.added, 47);
        assert_eq!(cloud.len(), 2 + 47);
        // A: x ← (β·x + γ·z_t)/(β+γ) = (3·1 + 1·2)/4 along its ray; colour likewise; ρ = β + γ.
        let a = cloud.positions()[0];
        assert!(
            a[0].abs() < 1e-6 && a[1].abs() < 1e-6 && (a[2] - 1.25).abs() < 1e-6,
            "{a:?}"
        );
        assert!((cloud.colours()[0][1] - 0.125).abs() < 1e-6);
        assert_eq!(cloud.confidences()[0], 4.0);
        // B was occluded by A: ρ − 1. C (behind the camera) went under ε and is gone.
        assert_eq!(cloud.positions()[1], [0.0, 0.0, 3.0]);
        assert_eq!(cloud.confidences()[1], 1.5);
        assert!(cloud.confidences()[2..].iter().all(|&rho| rho == 1.0));
        assert!(cloud.positions()[2..]
            .iter()
            .all(|p| (p[2] - 2.0).abs() < 1e-6));
    }

    #[test]
    fn a_dynamic_pixel_replaces_its_point_and_confidence_is_clamped() {
        let mut cloud = cloud();
        let stats = run(&mut cloud, &maps(0.9));
        // α[x̂] ≥ 0.5: A is not updated, and its pixel becomes a new point too.
        assert_eq!((stats.updated, stats.decayed, stats.added), (0, 3, 48));
        assert_eq!(cloud.confidences()[0], 3.0);
        assert_eq!(cloud.positions()[0], [0.0, 0.0, 1.0]);

        let mut cloud = cloud_with_confidence(4.5);
        let mut strong = maps(0.2);
        strong.beta = Image::filled(8, 6, 1, 6.0);
        run(&mut cloud, &strong);
        assert_eq!(
            cloud.confidences()[0],
            FusionConfig::default().max_confidence
        );
    }

    fn cloud_with_confidence(rho: f32) -> GlobalPointCloud {
        let mut cloud = GlobalPointCloud::new();
        cloud.push([0.0, 0.0, 1.0], [0.0; 3], rho);
        cloud
    }
}
