//! The projection and Z-buffer core shared by the splat renderer and the association pass.
//!
//! Every point is transformed by one precomputed f32 3×4 matrix (`K_fine·[R|t]`), rounded to
//! the nearest pixel of the fine (supersampled) grid and offered to that pixel's slot. A slot
//! is one `AtomicU64` holding the key `depth_bits << 32 | point_index`: for positive finite
//! depths the IEEE bits order like the depths, so a plain integer comparison is "nearest
//! first, then lower index". Equal depths compare confidences (higher wins) before indices;
//! the confidences are read-only during the pass, so the compare-and-swap loop below always
//! keeps the minimum of one fixed total order, whatever the thread count or the interleaving.
//! That makes the result deterministic without sorting or binning.

use crate::camera::{Intrinsics, Pose};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The key of a slot no point has reached. Its depth bits (all ones) exceed those of every
/// finite depth and its index bits are [`crate::association::NO_POINT`].
pub(crate) const EMPTY: u64 = u64::MAX;

/// Points per parallel work item: large enough to amortise scheduling, small enough to
/// balance two cores on a million points.
const CHUNK: usize = 8192;

/// The key of point `index` at camera depth `z` (positive and finite).
#[inline]
pub(crate) fn key(z: f32, index: u32) -> u64 {
    ((z.to_bits() as u64) << 32) | index as u64
}

/// Camera depth stored in a (non-empty) key.
#[inline]
pub(crate) fn key_depth(key: u64) -> f32 {
    f32::from_bits((key >> 32) as u32)
}

/// Point index stored in a key ([`crate::association::NO_POINT`] for [`EMPTY`]).
#[inline]
pub(crate) fn key_index(key: u64) -> u32 {
    key as u32
}

/// True when the sample `a` is in front of `b` in the renderer's one total order: smaller
/// depth, then higher confidence (when confidences are given), then lower point index.
#[inline]
pub(crate) fn precedes(a: u64, b: u64, confidences: Option<&[f32]>) -> bool {
    if a == b {
        return false;
    }
    let (depth_a, depth_b) = (a >> 32, b >> 32);
    if depth_a != depth_b {
        return depth_a < depth_b;
    }
    // Equal depth bits of two different keys: neither is EMPTY, because a valid depth never
    // has all bits set.
    if let Some(confidences) = confidences {
        let (ca, cb) = (
            confidences[key_index(a) as usize],
            confidences[key_index(b) as usize],
        );
        if ca != cb {
            return ca > cb;
        }
    }
    key_index(a) < key_index(b)
}

/// World points → continuous pixel coordinates of the fine grid and camera z.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Projector {
    rows: [[f32; 4]; 3],
    /// Size of the fine grid (`s·W × s·H`).
    pub fine_width: usize,
    pub fine_height: usize,
    pub supersampling: usize,
    z_near: f32,
    z_far: f32,
}

impl Projector {
    /// The projection into the `s·W × s·H` grid of a `W × H` camera.
    pub fn new(
        intrinsics: &Intrinsics,
        pose: &Pose,
        width: usize,
        height: usize,
        supersampling: usize,
        z_near: f32,
        z_far: f32,
    ) -> Self {
        assert!(
            supersampling >= 1,
            "supersampling factor must be at least 1"
        );
        let (fine_width, fine_height) = (width * supersampling, height * supersampling);
        let fine = intrinsics.rescaled((width, height), (fine_width, fine_height));
        let m = fine.matrix() * pose.world_to_camera().fixed_view::<3, 4>(0, 0);
        let mut rows = [[0.0f32; 4]; 3];
        for (r, row) in rows.iter_mut().enumerate() {
            for (c, value) in row.iter_mut().enumerate() {
                *value = m[(r, c)] as f32;
            }
        }
        Self {
            rows,
            fine_width,
            fine_height,
            supersampling,
            z_near,
            z_far,
        }
    }

    /// `(u, v, z)` on the fine grid, or `None` when z is outside `[z_near, z_far]` (which
    /// includes everything behind the camera and every non-finite point).
    #[inline]
    pub fn project(&self, p: &[f32; 3]) -> Option<[f32; 3]> {
        let [r0, r1, r2] = &self.rows;
        let z = r2[0] * p[0] + r2[1] * p[1] + r2[2] * p[2] + r2[3];
        if !(z >= self.z_near && z <= self.z_far) {
            return None;
        }
        let inverse = 1.0 / z;
        let u = (r0[0] * p[0] + r0[1] * p[1] + r0[2] * p[2] + r0[3]) * inverse;
        let v = (r1[0] * p[0] + r1[1] * p[1] + r1[2] * p[2] + r1[3]) * inverse;
        Some([u, v, z])
    }

    /// Index of the fine pixel whose centre is nearest to `(u, v)`, or `None` off the grid.
    #[inline]
    pub fn fine_pixel(&self, u: f32, v: f32) -> Option<usize> {
        let (x, y) = (u + 0.5, v + 0.5);
        // Written so that NaN fails every comparison.
        if !(x >= 0.0 && y >= 0.0 && x < self.fine_width as f32 && y < self.fine_height as f32) {
            return None;
        }
        Some(y as usize * self.fine_width + x as usize)
    }
}

/// Where a point went, for callers that keep per-point results.
pub(crate) struct PointRecords<'a> {
    /// Fine-grid `(u, v)`, NaN when culled by z.
    pub uv: &'a mut [[f32; 2]],
    /// Camera z, NaN when culled by z.
    pub z: &'a mut [f32],
    /// Fine pixel index, `NO_POINT` when culled or off the grid.
    pub fine_pixel: &'a mut [u32],
}

/// Confidence handling of a Z-buffer pass: the tie-break values and the culling threshold.
#[derive(Clone, Copy)]
pub(crate) struct ConfidenceRule<'a> {
    pub confidences: &'a [f32],
    pub minimum: f32,
}

/// The Z-buffer pass: one slot per fine pixel holding the key of its front-most point.
pub(crate) fn rasterise(
    projector: &Projector,
    positions: &[[f32; 3]],
    confidence: Option<ConfidenceRule<'_>>,
    records: Option<PointRecords<'_>>,
) -> Vec<AtomicU64> {
    assert!(
        positions.len() < crate::association::NO_POINT as usize,
        "at most u32::MAX - 1 points can be rendered, got {}",
        positions.len()
    );
    if let Some(rule) = confidence {
        assert_eq!(
            rule.confidences.len(),
            positions.len(),
            "one confidence per point"
        );
    }
    let slots: Vec<AtomicU64> = (0..projector.fine_width * projector.fine_height)
        .into_par_iter()
        .map(|_| AtomicU64::new(EMPTY))
        .collect();
    match records {
        None => positions
            .par_chunks(CHUNK)
            .enumerate()
            .for_each(|(chunk, points)| {
                rasterise_chunk(
                    projector,
                    &slots,
                    chunk * CHUNK,
                    points,
                    confidence,
                    |_, _| {},
                );
            }),
        Some(records) => {
            assert!(records.uv.len() == positions.len() && records.z.len() == positions.len());
            assert_eq!(records.fine_pixel.len(), positions.len());
            positions
                .par_chunks(CHUNK)
                .zip(records.uv.par_chunks_mut(CHUNK))
                .zip(records.z.par_chunks_mut(CHUNK))
                .zip(records.fine_pixel.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(chunk, (((points, uv), z), fine_pixel))| {
                    rasterise_chunk(
                        projector,
                        &slots,
                        chunk * CHUNK,
                        points,
                        confidence,
                        |i, hit| {
                            let (point_uv, point_z, pixel) = match hit {
                                Some(([u, v, depth], pixel)) => ([u, v], depth, pixel),
                                None => ([f32::NAN; 2], f32::NAN, crate::association::NO_POINT),
                            };
                            uv[i] = point_uv;
                            z[i] = point_z;
                            fine_pixel[i] = pixel;
                        },
                    );
                })
        }
    }
    slots
}

/// The one per-point loop. `record(local_index, hit)` sees every point: `hit` is the fine
/// `(u, v, z)` (or `None` when culled by z) with the fine pixel index (`NO_POINT` off the grid
/// or culled by confidence).
#[inline]
fn rasterise_chunk(
    projector: &Projector,
    slots: &[AtomicU64],
    first: usize,
    points: &[[f32; 3]],
    confidence: Option<ConfidenceRule<'_>>,
    mut record: impl FnMut(usize, Option<([f32; 3], u32)>),
) {
    let tie_break = confidence.map(|rule| rule.confidences);
    for (local, point) in points.iter().enumerate() {
        let index = first + local;
        let Some(projected) = projector.project(point) else {
            record(local, None);
            continue;
        };
        let kept = match confidence {
            // Written so that a NaN confidence is culled.
            Some(rule) => rule.confidences[index] >= rule.minimum,
            None => true,
        };
        let pixel = if kept {
            projector.fine_pixel(projected[0], projected[1])
        } else {
            None
        };
        let Some(pixel) = pixel else {
            record(local, Some((projected, crate::association::NO_POINT)));
            continue;
        };
        record(local, Some((projected, pixel as u32)));
        offer(&slots[pixel], key(projected[2], index as u32), tie_break);
    }
}

/// Puts `candidate` into `slot` unless the slot already holds a sample in front of it.
#[inline]
fn offer(slot: &AtomicU64, candidate: u64, confidences: Option<&[f32]>) {
    let mut current = slot.load(Ordering::Relaxed);
    while precedes(candidate, current, confidences) {
        match slot.compare_exchange_weak(current, candidate, Ordering::Relaxed, Ordering::Relaxed) {
            Ok(_) => return,
            Err(actual) => current = actual,
        }
    }
}

/// Reduces each `s×s` block of fine slots to its front-most key, giving `W×H` keys.
pub(crate) fn reduce_blocks(
    projector: &Projector,
    slots: &[AtomicU64],
    confidences: Option<&[f32]>,
) -> Vec<u64> {
    let s = projector.supersampling;
    let (width, height) = (projector.fine_width / s, projector.fine_height / s);
    let mut keys = vec![EMPTY; width * height];
    keys.par_chunks_mut(width.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let mut best = EMPTY;
                for fy in y * s..(y + 1) * s {
                    let base = fy * projector.fine_width + x * s;
                    for slot in &slots[base..base + s] {
                        let k = slot.load(Ordering::Relaxed);
                        if precedes(k, best, confidences) {
                            best = k;
                        }
                    }
                }
                *out = best;
            }
        });
    keys
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_by_depth_then_confidence_then_index() {
        let confidences = [1.0, 2.0, 2.0];
        assert!(precedes(key(1.0, 2), key(1.5, 0), Some(&confidences)));
        assert!(precedes(key(1.0, 1), key(1.0, 0), Some(&confidences)));
        assert!(precedes(key(1.0, 1), key(1.0, 2), Some(&confidences)));
        assert!(!precedes(key(1.0, 1), key(1.0, 0), None));
        assert!(precedes(key(1.0e30, 7), EMPTY, Some(&confidences[..])));
        assert_eq!(key_depth(key(3.25, 9)), 3.25);
        assert_eq!(key_index(EMPTY), crate::association::NO_POINT);
    }

    #[test]
    fn projection_rounds_to_the_nearest_fine_pixel_and_culls_by_z() {
        let k = Intrinsics::new(10.0, 10.0, 3.5, 1.5).unwrap();
        let projector = Projector::new(&k, &Pose::identity(), 8, 4, 2, 0.1, 100.0);
        // The principal point (3.5, 1.5) is fine (7.5, 3.5), a pixel corner; an offset of
        // 0.1 fine pixel (fine focal length 20) to the right and down rounds to (8, 4).
        let [u, v, z] = projector.project(&[0.01, 0.01, 2.0]).unwrap();
        assert!((u - 7.6).abs() < 1e-5 && (v - 3.6).abs() < 1e-5 && z == 2.0);
        assert_eq!(projector.fine_pixel(u, v), Some(4 * 16 + 8));
        assert_eq!(projector.fine_pixel(-0.51, 0.0), None);
        assert_eq!(projector.fine_pixel(15.49, 7.49), Some(7 * 16 + 15));
        assert_eq!(projector.fine_pixel(15.5, 0.0), None);
        assert!(projector.project(&[0.0, 0.0, 0.05]).is_none());
        assert!(projector.project(&[0.0, 0.0, -1.0]).is_none());
        assert!(projector.project(&[0.0, 0.0, 101.0]).is_none());
        assert!(projector
            .project(&[f32::NAN, 0.0, 1.0])
            .map_or(true, |p| p[0].is_nan()));
    }
}
