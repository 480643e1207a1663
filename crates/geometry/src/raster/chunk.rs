//! The projection of a chunk of points to the fine grid, vectorised: the first pass spends
//! most of its time here. Plain loops written so that the compiler vectorises them (no
//! branches, 32-bit lanes), compiled twice: for the baseline CPU and, chosen at run time,
//! for AVX2. Both run the same IEEE operations in the same order (Rust never fuses a
//! multiply and an add on its own), so they give the same bits.

use super::{Bands, Projector};

/// Points per chunk of the first pass: the chunk's projections (12 KiB) stay in L1.
pub(super) const BIN_CHUNK: usize = 512;

/// The projections of one chunk of points, in 32-bit lanes so that the projection loop
/// vectorises (a 64-bit entry per lane would halve its width).
pub(super) struct ChunkProjection {
    /// Fine-grid `(u, v)` and camera z of every point.
    pub(super) u: [f32; BIN_CHUNK],
    pub(super) v: [f32; BIN_CHUNK],
    pub(super) z: [f32; BIN_CHUNK],
    /// Fine pixel index (meaningful only where `target` is a band).
    pub(super) pixel: [u32; BIN_CHUNK],
    /// `band-local slot << local_bits | group-local point index`, the low word of the entry.
    pub(super) slot_and_local: [u32; BIN_CHUNK],
    /// The band the point goes to, or the band count (the discard bin) when it is culled.
    pub(super) target: [u32; BIN_CHUNK],
}

impl ChunkProjection {
    pub(super) fn new() -> Box<Self> {
        Box::new(Self {
            u: [0.0; BIN_CHUNK],
            v: [0.0; BIN_CHUNK],
            z: [0.0; BIN_CHUNK],
            pixel: [0; BIN_CHUNK],
            slot_and_local: [0; BIN_CHUNK],
            target: [0; BIN_CHUNK],
        })
    }
}

/// What the projection loop needs besides the points.
#[derive(Clone, Copy)]
pub(super) struct ChunkRule<'a> {
    pub(super) projector: &'a Projector,
    pub(super) bands: Bands,
    /// Per-point confidences of the chunk and the culling threshold, when culling applies.
    pub(super) confidence: Option<(&'a [f32], f32)>,
    /// Whether `u`, `v` and `pixel` are wanted (the association keeps them per point; the
    /// renderer only needs the entries).
    pub(super) keep_coordinates: bool,
}

/// Projects one chunk of at most [`BIN_CHUNK`] points into `out`; `first_local` is the
/// group-local index of the chunk's first point. Uses AVX2 where the CPU has it: the same
/// IEEE operations in wider registers (no fused multiply-adds), so the same bits.
pub(super) fn project_chunk(
    rule: ChunkRule<'_>,
    points: &[[f32; 3]],
    first_local: u32,
    out: &mut ChunkProjection,
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { project_chunk_avx2(rule, points, first_local, out) };
        return;
    }
    project_chunk_any(rule, points, first_local, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn project_chunk_avx2(
    rule: ChunkRule<'_>,
    points: &[[f32; 3]],
    first_local: u32,
    out: &mut ChunkProjection,
) {
    project_chunk_any(rule, points, first_local, out);
}

/// Picks the loop with or without confidence culling and coordinates (a test inside the
/// loop would keep it from vectorising).
#[inline(always)]
fn project_chunk_any(
    rule: ChunkRule<'_>,
    points: &[[f32; 3]],
    first_local: u32,
    out: &mut ChunkProjection,
) {
    // Direct calls, not a function pointer: each must inline into the caller, whose target
    // features (AVX2 or not) it then compiles with.
    match (rule.confidence.is_some(), rule.keep_coordinates) {
        (true, false) => project_chunk_body::<true, false>(rule, points, first_local, out),
        (true, true) => project_chunk_body::<true, true>(rule, points, first_local, out),
        (false, false) => project_chunk_body::<false, false>(rule, points, first_local, out),
        (false, true) => project_chunk_body::<false, true>(rule, points, first_local, out),
    }
}

/// The projection loop: no branches, so that it vectorises and so that points culled at
/// random (outside the view, low confidence) cost no mispredictions.
#[inline(always)]
fn project_chunk_body<const CULL_BY_CONFIDENCE: bool, const KEEP_COORDINATES: bool>(
    rule: ChunkRule<'_>,
    points: &[[f32; 3]],
    first_local: u32,
    out: &mut ChunkProjection,
) {
    let ChunkRule {
        projector, bands, ..
    } = rule;
    let n = points.len().min(BIN_CHUNK);
    let points = &points[..n];
    let [r0, r1, r2] = projector.rows;
    let (z_near, z_far) = (projector.z_near, projector.z_far);
    let (fine_width, fine_height) = (projector.fine_width as f32, projector.fine_height as f32);
    let row_pixels = projector.fine_width as u32;
    let band_pixels = bands.slots_per_band as u32;
    let discard = bands.count as u32;
    let (shift, local_bits) = (bands.shift, bands.local_bits);
    let (confidences, minimum) = match rule.confidence {
        Some((confidences, minimum)) if CULL_BY_CONFIDENCE => (&confidences[..n], minimum),
        _ => (&[][..], 0.0),
    };
    let ChunkProjection {
        u: out_u,
        v: out_v,
        z: out_z,
        pixel: out_pixel,
        slot_and_local: out_slot,
        target: out_target,
    } = out;
    for j in 0..n {
        let p = points[j];
        let z = r2[0] * p[0] + r2[1] * p[1] + r2[2] * p[2] + r2[3];
        let inverse = 1.0 / z;
        let u = (r0[0] * p[0] + r0[1] * p[1] + r0[2] * p[2] + r0[3]) * inverse;
        let v = (r1[0] * p[0] + r1[1] * p[1] + r1[2] * p[2] + r1[3]) * inverse;
        // Written so that NaN fails every comparison, and so is culled.
        let in_range = z >= z_near && z <= z_far;
        let kept = !CULL_BY_CONFIDENCE || confidences[j] >= minimum;
        let (x, y) = (u + 0.5, v + 0.5);
        let on_grid = x >= 0.0 && y >= 0.0 && x < fine_width && y < fine_height;
        // Clamped into the grid (NaN and ±inf to 0) so that the conversion below is exact;
        // the pixel of a culled point is never used.
        let x = if x > 0.0 { x } else { 0.0 };
        let x = if x < fine_width { x } else { 0.0 };
        let y = if y > 0.0 { y } else { 0.0 };
        let y = if y < fine_height { y } else { 0.0 };
        // SAFETY: `x` and `y` are finite and in [0, grid size), and `rasterise` asserts that
        // the grid is at most 2^24 on a side, so they fit an i32.
        let (column, row) = unsafe {
            (
                x.to_int_unchecked::<i32>() as u32,
                y.to_int_unchecked::<i32>() as u32,
            )
        };
        let pixel = row * row_pixels + column;
        let band = row >> shift;
        let slot = pixel - band * band_pixels;
        if KEEP_COORDINATES {
            out_u[j] = u;
            out_v[j] = v;
            out_pixel[j] = pixel;
        }
        out_z[j] = z;
        out_slot[j] = slot << local_bits | (first_local + j as u32);
        out_target[j] = if in_range & kept & on_grid {
            band
        } else {
            discard
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Intrinsics, Pose};

    /// The projection of the chunk by the code path this CPU picks and by the baseline one.
    fn both_paths(rule: ChunkRule<'_>, points: &[[f32; 3]]) -> [Box<ChunkProjection>; 2] {
        let (mut picked, mut baseline) = (ChunkProjection::new(), ChunkProjection::new());
        project_chunk(rule, points, 7, &mut picked);
        project_chunk_any(rule, points, 7, &mut baseline);
        [picked, baseline]
    }

    #[test]
    fn every_code_path_gives_the_same_bits() {
        // On a CPU without AVX2 both paths are the baseline one and this checks nothing new;
        // CI machines and every recent x86 CPU have it.
        let k = Intrinsics::new(300.0, 310.0, 255.5, 200.5).unwrap();
        let pose = Pose::from_rotation_translation(
            nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.05).into_inner(),
            nalgebra::Vector3::new(0.3, -0.1, 0.7),
        );
        let projector = Projector::new(&k, &pose, 512, 400, 2, 0.1, 50.0);
        let bands = Bands::new(projector.fine_width, projector.fine_height);
        // Points spread over and around the view, with non-finite ones among them; 509 is
        // not a multiple of any vector width.
        let mut points: Vec<[f32; 3]> = (0..509)
            .map(|i| {
                let t = i as f32;
                [
                    (t * 0.37).sin() * 3.0,
                    (t * 0.11).cos() * 2.0,
                    (t * 0.07).sin() * 40.0,
                ]
            })
            .collect();
        points[3] = [f32::NAN, 0.0, 1.0];
        points[100] = [f32::INFINITY, 0.0, 2.0];
        points[101] = [0.0, f32::NEG_INFINITY, 2.0];
        let confidences: Vec<f32> = (0..509).map(|i| (i % 5) as f32 * 0.5).collect();
        for confidence in [None, Some((&confidences[..], 1.0))] {
            let rule = ChunkRule {
                projector: &projector,
                bands,
                confidence,
                keep_coordinates: true,
            };
            let [picked, baseline] = both_paths(rule, &points);
            let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let n = points.len();
            assert_eq!(bits(&picked.u[..n]), bits(&baseline.u[..n]));
            assert_eq!(bits(&picked.v[..n]), bits(&baseline.v[..n]));
            assert_eq!(bits(&picked.z[..n]), bits(&baseline.z[..n]));
            assert_eq!(picked.target[..n], baseline.target[..n]);
            // Pixels and entries only matter where the point is binned.
            for j in (0..n).filter(|&j| baseline.target[j] != bands.count as u32) {
                assert_eq!(picked.pixel[j], baseline.pixel[j]);
                assert_eq!(picked.slot_and_local[j], baseline.slot_and_local[j]);
            }
            let binned = (0..n)
                .filter(|&j| baseline.target[j] != bands.count as u32)
                .count();
            assert!(
                binned > 50 && binned < n - 50,
                "the test must bin some points, cull others: {binned}"
            );
        }
    }
}
