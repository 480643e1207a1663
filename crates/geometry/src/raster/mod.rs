//! The projection and Z-buffer core shared by the splat renderer and the association pass.
//!
//! Every point is transformed by one precomputed f32 3×4 matrix (`K_fine·[R|t]`), rounded to
//! the nearest pixel of the fine (supersampled) grid and offered to that pixel's slot. A slot
//! holds the key `depth_bits << 32 | point_index`: for positive finite depths the IEEE bits
//! order like the depths, so an integer comparison is "nearest first, then lower index".
//! Equal depths compare confidences (higher wins) before indices. That is one fixed total
//! order, and a slot keeps the minimum of the keys offered to it, so the result does not
//! depend on which points were offered first.
//!
//! Parallelism and memory, in two passes:
//! 1. The points are split into a few contiguous groups, one task each. A task projects its
//!    points, a chunk at a time in vectorised loops ([`chunk`]), and appends an 8-byte
//!    `(depth, slot, point)` entry to one bin per horizontal band of the fine grid.
//! 2. One task per band applies the bins of every group to that band's slots, which fit in
//!    the core's cache (random accesses into the whole Z-buffer would miss it on every point).
//!    Each update is a conditional move ([`front_most`]), not a branch.
//!
//! The minimum of a total order depends neither on grouping nor on order, so the output is
//! identical for any thread count; no atomics are needed.
//!
//! Scratch memory (bins and key buffers, ~16 MB for a million points) is kept in a small pool
//! between calls: on this project's machines a fresh page costs ~2 µs to fault in, so
//! allocating it anew each frame would cost more than the rendering itself.

use crate::camera::{Intrinsics, Pose};
use rayon::prelude::*;
use std::sync::Mutex;

mod chunk;
use chunk::{project_chunk, ChunkProjection, ChunkRule, BIN_CHUNK};

/// The key of a slot no point has reached. Its depth bits (all ones) exceed those of every
/// finite depth and its index bits are [`crate::association::NO_POINT`].
pub(crate) const EMPTY: u64 = u64::MAX;

/// At most this many groups of points in the first pass (bins cost memory per group).
const MAX_GROUPS: usize = 16;

/// Fewer points than this per group are not worth a task of their own.
const MIN_POINTS_PER_GROUP: usize = 16_384;

/// At most this many slots per band of the second pass (128 KiB of keys: in L2, near L1).
const BAND_SLOTS: usize = 1 << 14;

/// The key of point `index` at camera depth `z` (positive and finite).
#[cfg(test)]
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

/// The front-most of two keys under [`precedes`], without a data-dependent branch: whether
/// a new sample is nearer is a coin toss on noisy input, and a mispredicted branch costs more
/// than the rest of a Z-buffer update. Keys order by depth bits, then index, so their integer
/// minimum is the answer except at equal depths, where confidences decide first (rare, and
/// so a well-predicted branch).
#[inline(always)]
pub(crate) fn front_most(a: u64, b: u64, confidences: Option<&[f32]>) -> u64 {
    let smaller = std::hint::select_unpredictable(a < b, a, b);
    if (a ^ b) >> 32 != 0 {
        return smaller;
    }
    if precedes(a, b, confidences) {
        a
    } else {
        b
    }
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
    /// includes everything behind the camera and every non-finite point). The point-by-point
    /// statement of what the vectorised chunk projection computes, kept for the tests.
    #[cfg(test)]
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

    /// Column and row of the fine pixel whose centre is nearest to `(u, v)`, or `None` off
    /// the grid (the tests' reference, like [`Self::project`]).
    #[cfg(test)]
    pub fn fine_cell(&self, u: f32, v: f32) -> Option<(usize, usize)> {
        let (x, y) = (u + 0.5, v + 0.5);
        // Written so that NaN fails every comparison.
        if !(x >= 0.0 && y >= 0.0 && x < self.fine_width as f32 && y < self.fine_height as f32) {
            return None;
        }
        Some((x as usize, y as usize))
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

/// The first pass's output of one group: per band, one 8-byte entry per point, `depth bits
/// << 32 | band-local slot << local_bits | group-local point index` (see [`Bands`]). Less
/// than the 12 bytes of three separate words: the bins are written once and read once, so
/// this pass is bound by their memory traffic.
struct GroupBins {
    bands: Vec<Vec<u64>>,
    /// The projections of the chunk being binned, kept with the bins so that a render
    /// allocates nothing once the pool holds its scratch.
    projection: Box<ChunkProjection>,
}

impl Default for GroupBins {
    fn default() -> Self {
        Self {
            bands: Vec::new(),
            projection: ChunkProjection::new(),
        }
    }
}

impl GroupBins {
    /// Empties the bins for `bands` bands, keeping their memory.
    fn reset(&mut self, bands: usize) {
        // One more: the discard bin of culled points (see `bin_points`).
        self.bands.resize_with(bands + 1, Vec::new);
        self.bands.iter_mut().for_each(Vec::clear);
    }
}

/// Scratch memory of one render or association pass, reused through a pool.
#[derive(Default)]
pub(crate) struct Scratch {
    bins: Vec<GroupBins>,
    /// The fine-grid Z-buffer written by [`rasterise`].
    pub slots: Vec<u64>,
    /// `W×H` keys: the reduced Z-buffer, then the state of hole filling.
    pub keys: Vec<u64>,
    /// The second buffer of hole filling.
    pub next: Vec<u64>,
}

/// Scratch sets kept for reuse (one per concurrent render; more are freed).
static SCRATCH_POOL: Mutex<Vec<Scratch>> = Mutex::new(Vec::new());
const SCRATCH_POOL_SIZE: usize = 2;

impl Scratch {
    /// A scratch set from the pool, or a new one.
    pub fn take() -> Self {
        let reused = SCRATCH_POOL.lock().ok().and_then(|mut pool| pool.pop());
        reused.unwrap_or_default()
    }

    /// Returns this set to the pool (or frees it when the pool is full).
    pub fn give_back(self) {
        if let Ok(mut pool) = SCRATCH_POOL.lock() {
            if pool.len() < SCRATCH_POOL_SIZE {
                pool.push(self);
            }
        }
    }
}

/// Resizes `buffer` to `len` entries for a caller that overwrites all of them: reused
/// entries keep stale values (only new ones are written, as [`EMPTY`]).
pub(crate) fn resize_uninitialised(buffer: &mut Vec<u64>, len: usize) {
    buffer.resize(len, EMPTY);
}

/// How the fine grid is cut into bands: `2^shift` rows each. A bin entry's low 32 bits hold
/// the band-local slot above `local_bits` bits of group-local point index.
#[derive(Clone, Copy)]
struct Bands {
    shift: u32,
    count: usize,
    slots_per_band: usize,
    local_bits: u32,
}

impl Bands {
    fn new(fine_width: usize, fine_height: usize) -> Self {
        let rows = (BAND_SLOTS / fine_width.max(1)).max(1);
        // Largest power of two not above `rows`, so that a row's band is a shift away.
        let shift = usize::BITS - 1 - rows.leading_zeros();
        let rows = 1usize << shift;
        let slots_per_band = rows * fine_width;
        let slot_bits = usize::BITS - (slots_per_band.max(2) - 1).leading_zeros();
        assert!(
            slot_bits <= 24,
            "fine grid rows of {fine_width} pixels are wider than the renderer supports (2^24)"
        );
        Self {
            shift,
            count: fine_height.div_ceil(rows).max(1),
            slots_per_band,
            local_bits: 32 - slot_bits,
        }
    }

    /// The most points a group may hold, so that its local indices fit in `local_bits`.
    fn max_group_len(&self) -> usize {
        1 << self.local_bits
    }
}

/// The Z-buffer pass: writes into `scratch.slots` the key of the front-most point of every
/// fine pixel (row-major, [`EMPTY`] where none landed).
pub(crate) fn rasterise(
    projector: &Projector,
    positions: &[[f32; 3]],
    confidence: Option<ConfidenceRule<'_>>,
    records: Option<PointRecords<'_>>,
    scratch: &mut Scratch,
) {
    let count = positions.len();
    assert!(
        count < crate::association::NO_POINT as usize,
        "at most u32::MAX - 1 points can be rendered, got {count}"
    );
    if let Some(rule) = confidence {
        assert_eq!(rule.confidences.len(), count, "one confidence per point");
    }
    // Fine pixels are numbered in 32 bits (u32::MAX means "none"), and their coordinates must
    // be exact in f32 (the chunk projection relies on both).
    let fine_pixels = projector.fine_width as u64 * projector.fine_height as u64;
    assert!(
        fine_pixels < u32::MAX as u64 && projector.fine_width.max(projector.fine_height) <= 1 << 24,
        "a fine grid of {}×{} pixels is larger than the renderer supports \
         (2^32 - 1 pixels, 2^24 on a side)",
        projector.fine_width,
        projector.fine_height
    );
    let bands = Bands::new(projector.fine_width, projector.fine_height);
    // A few groups per thread, so that work stealing evens out a thread that gets less CPU.
    let groups = (4 * rayon::current_num_threads())
        .min(MAX_GROUPS)
        .min(count.div_ceil(MIN_POINTS_PER_GROUP))
        .max(count.div_ceil(bands.max_group_len()))
        .max(1);
    let group_len = count.div_ceil(groups).max(1);
    let Scratch { bins, slots, .. } = scratch;
    bins.resize_with(groups, GroupBins::default);
    bins.truncate(groups);
    // Reset here, not in the tasks: with no points there are no tasks, yet every band must
    // start empty.
    bins.iter_mut().for_each(|group| group.reset(bands.count));
    match records {
        None => positions
            .par_chunks(group_len)
            .zip(bins.par_iter_mut())
            .enumerate()
            .for_each(|(group, (points, bins))| {
                bin_points(
                    projector,
                    bands,
                    bins,
                    group * group_len,
                    points,
                    confidence,
                    None::<fn(usize, Option<([f32; 3], u32)>)>,
                );
            }),
        Some(records) => {
            assert!(records.uv.len() == count && records.z.len() == count);
            assert_eq!(records.fine_pixel.len(), count);
            positions
                .par_chunks(group_len)
                .zip(records.uv.par_chunks_mut(group_len))
                .zip(records.z.par_chunks_mut(group_len))
                .zip(records.fine_pixel.par_chunks_mut(group_len))
                .zip(bins.par_iter_mut())
                .enumerate()
                .for_each(|(group, ((((points, uv), z), fine_pixel), bins))| {
                    bin_points(
                        projector,
                        bands,
                        bins,
                        group * group_len,
                        points,
                        confidence,
                        Some(|i, hit: Option<([f32; 3], u32)>| {
                            let (point_uv, point_z, pixel) = match hit {
                                Some(([u, v, depth], pixel)) => ([u, v], depth, pixel),
                                None => ([f32::NAN; 2], f32::NAN, crate::association::NO_POINT),
                            };
                            uv[i] = point_uv;
                            z[i] = point_z;
                            fine_pixel[i] = pixel;
                        }),
                    );
                })
        }
    }
    let tie_break = confidence.map(|rule| rule.confidences);
    // Every band empties its own slots: in parallel, and just before it uses them.
    resize_uninitialised(slots, projector.fine_width * projector.fine_height);
    let bins = &*bins;
    slots
        .par_chunks_mut(bands.slots_per_band)
        .enumerate()
        .for_each(|(band, band_slots)| {
            band_slots.fill(EMPTY);
            for (group_index, group) in bins.iter().enumerate() {
                let first = (group_index * group_len) as u64;
                apply_bin(
                    band_slots,
                    &group.bands[band],
                    first,
                    bands.local_bits,
                    tie_break,
                );
            }
        });
}

/// Offers the entries of one bin to the slots of its band (second pass); `first` is the
/// index of the group's first point.
#[inline]
fn apply_bin(
    band_slots: &mut [u64],
    entries: &[u64],
    first: u64,
    local_bits: u32,
    tie_break: Option<&[f32]>,
) {
    let local_mask = (1u64 << local_bits) - 1;
    for &entry in entries {
        // The key: depth bits kept, slot and local index replaced by the index.
        let candidate = (entry & !(u32::MAX as u64)) | (first + (entry & local_mask));
        let slot = (entry as u32 >> local_bits) as usize;
        band_slots[slot] = front_most(candidate, band_slots[slot], tie_break);
    }
}

/// The one per-point loop (first pass). When given, `record(local_index, hit)` sees every
/// point: `hit` is the fine `(u, v, z)` (or `None` when culled by z) with the fine pixel index
/// (`NO_POINT` off the grid or culled by confidence).
///
/// Each chunk is projected without branches (see [`project_chunk`]); its entries are then
/// appended to their bins, culled points to a discard bin that is emptied after each chunk.
#[inline]
fn bin_points(
    projector: &Projector,
    bands: Bands,
    bins: &mut GroupBins,
    first: usize,
    points: &[[f32; 3]],
    confidence: Option<ConfidenceRule<'_>>,
    mut record: Option<impl FnMut(usize, Option<([f32; 3], u32)>)>,
) {
    let discard = bands.count;
    let keep_coordinates = record.is_some();
    let (z_near, z_far) = (projector.z_near, projector.z_far);
    let GroupBins {
        bands: band_bins,
        projection,
    } = bins;
    let (out, band_bins) = (&mut **projection, &mut band_bins[..]);
    for (chunk_index, chunk) in points.chunks(BIN_CHUNK).enumerate() {
        let chunk_first = chunk_index * BIN_CHUNK;
        let rule = ChunkRule {
            projector,
            bands,
            confidence: confidence.map(|rule| {
                (
                    &rule.confidences[first + chunk_first..][..chunk.len()],
                    rule.minimum,
                )
            }),
            keep_coordinates,
        };
        project_chunk(rule, chunk, chunk_first as u32, out);
        if let Some(record) = record.as_mut() {
            for j in 0..chunk.len() {
                let z = out.z[j];
                let hit = (z >= z_near && z <= z_far).then(|| {
                    let pixel = if out.target[j] as usize == discard {
                        crate::association::NO_POINT
                    } else {
                        out.pixel[j]
                    };
                    ([out.u[j], out.v[j], z], pixel)
                });
                record(chunk_first + j, hit);
            }
        }
        let entries = out.z.iter().zip(&out.slot_and_local).zip(&out.target);
        for ((&z, &low), &target) in entries.take(chunk.len()) {
            band_bins[target as usize].push((z.to_bits() as u64) << 32 | low as u64);
        }
        band_bins[discard].clear();
    }
}

/// Reduces each `s×s` block of `fine` keys to its front-most key, giving `W×H` keys in `out`.
pub(crate) fn reduce_blocks(
    projector: &Projector,
    fine: &mut Vec<u64>,
    confidences: Option<&[f32]>,
    out: &mut Vec<u64>,
) {
    let s = projector.supersampling;
    if s == 1 {
        std::mem::swap(fine, out);
        return;
    }
    let (width, height) = (projector.fine_width / s, projector.fine_height / s);
    resize_uninitialised(out, width * height);
    let fine = &*fine;
    out.par_chunks_mut(width.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let mut best = EMPTY;
                for fy in y * s..(y + 1) * s {
                    let base = fy * projector.fine_width + x * s;
                    for &k in &fine[base..base + s] {
                        best = front_most(k, best, confidences);
                    }
                }
                *out = best;
            }
        });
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

    /// Random points with everything the first pass must cull or tie: coarse depths (many
    /// equal), a few confidence values (ties there too, and NaN), points behind the camera,
    /// beyond z-far, off the grid and with NaN coordinates.
    fn awkward_points(count: usize, seed: u64) -> (Vec<[f32; 3]>, Vec<f32>) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut positions = Vec::with_capacity(count);
        let mut confidences = Vec::with_capacity(count);
        for _ in 0..count {
            let z = match rng.gen_range(0..20) {
                0 => -1.0,
                1 => 150.0,
                _ => 1.0 + rng.gen_range(0..12) as f32 * 0.25,
            };
            let (x, y) = (rng.gen_range(-0.9..0.9f32), rng.gen_range(-0.4..0.4f32));
            let mut p = [x * z, y * z, z];
            if rng.gen_range(0..100) == 0 {
                p[rng.gen_range(0..3)] = f32::NAN;
            }
            positions.push(p);
            confidences.push(match rng.gen_range(0..10) {
                0 => f32::NAN,
                1 => 0.5,
                k => (k % 3) as f32 + 1.0,
            });
        }
        (positions, confidences)
    }

    /// The first pass stated point by point: every point offered to its fine pixel in turn,
    /// the pixel keeping the front-most under [`precedes`].
    fn reference_z_buffer(
        projector: &Projector,
        positions: &[[f32; 3]],
        confidence: Option<ConfidenceRule<'_>>,
    ) -> (Vec<u64>, Vec<[f32; 2]>, Vec<f32>, Vec<u32>) {
        let mut slots = vec![EMPTY; projector.fine_width * projector.fine_height];
        let count = positions.len();
        let (mut uv, mut z, mut pixel) = (
            vec![[f32::NAN; 2]; count],
            vec![f32::NAN; count],
            vec![crate::association::NO_POINT; count],
        );
        for (i, p) in positions.iter().enumerate() {
            let Some([pu, pv, pz]) = projector.project(p) else {
                continue;
            };
            (uv[i], z[i]) = ([pu, pv], pz);
            if let Some(rule) = confidence {
                // NaN confidences are culled too.
                let kept = rule.confidences[i] >= rule.minimum;
                if !kept {
                    continue;
                }
            }
            let Some((x, y)) = projector.fine_cell(pu, pv) else {
                continue;
            };
            let slot = y * projector.fine_width + x;
            pixel[i] = slot as u32;
            let candidate = key(pz, i as u32);
            if precedes(
                candidate,
                slots[slot],
                confidence.map(|rule| rule.confidences),
            ) {
                slots[slot] = candidate;
            }
        }
        (slots, uv, z, pixel)
    }

    #[test]
    fn z_buffer_matches_the_point_by_point_reference() {
        // 90 000 points make several groups; a 600-pixel fine row makes bands of 16 rows, so
        // the 140 fine rows span nine bands, the last one partial.
        let (positions, confidences) = awkward_points(90_000, 11);
        let k = Intrinsics::new(160.0, 160.0, 149.5, 34.5).unwrap();
        let pose = Pose::from_rotation_translation(
            nalgebra::Rotation3::from_euler_angles(0.02, -0.03, 0.01).into_inner(),
            nalgebra::Vector3::new(0.05, -0.02, 0.1),
        );
        // Without rotation, equal world depths stay equal camera depths: exact ties.
        let shifted = Pose::from_rotation_translation(
            nalgebra::Matrix3::identity(),
            nalgebra::Vector3::new(0.05, -0.02, 0.5),
        );
        let cases = [
            (&pose, 1, 1.0),
            (&pose, 2, 0.0),
            (&shifted, 1, 1.0),
            (&shifted, 2, 1.0),
        ];
        for (pose, supersampling, minimum) in cases {
            let projector = Projector::new(&k, pose, 300, 70, supersampling, 0.1, 100.0);
            let rule = ConfidenceRule {
                confidences: &confidences,
                minimum,
            };
            let (expected, ..) = reference_z_buffer(&projector, &positions, Some(rule));
            let mut scratch = Scratch::default();
            rasterise(&projector, &positions, Some(rule), None, &mut scratch);
            assert!(scratch.slots == expected, "s={supersampling} min={minimum}");
            let filled = expected.iter().filter(|&&k| k != EMPTY).count();
            assert!(
                filled > expected.len() / 3,
                "the test must cover pixels: {filled}"
            );
            // With the index order alone (no confidences) the shifted pose's ties come out
            // differently: proof that the test has ties to decide.
            if std::ptr::eq(pose, &shifted) {
                let by_index = reference_z_buffer(&projector, &positions, None).0;
                let differ = by_index
                    .iter()
                    .zip(&expected)
                    .filter(|(a, b)| a != b)
                    .count();
                assert!(differ > 100, "only {differ} pixels decided by confidence");
            }
        }
        // The association's pass: no confidences, per-point records.
        let projector = Projector::new(&k, &pose, 300, 70, 2, 0.1, 100.0);
        let (expected, uv, z, pixel) = reference_z_buffer(&projector, &positions, None);
        let count = positions.len();
        let (mut got_uv, mut got_z, mut got_pixel) =
            (vec![[0.0; 2]; count], vec![0.0; count], vec![0; count]);
        let records = PointRecords {
            uv: &mut got_uv,
            z: &mut got_z,
            fine_pixel: &mut got_pixel,
        };
        let mut scratch = Scratch::default();
        rasterise(&projector, &positions, None, Some(records), &mut scratch);
        assert!(scratch.slots == expected);
        let bits = |values: &[f32]| values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got_z), bits(&z));
        assert_eq!(bits(got_uv.as_flattened()), bits(uv.as_flattened()));
        assert_eq!(got_pixel, pixel);
    }

    #[test]
    fn projection_rounds_to_the_nearest_fine_pixel_and_culls_by_z() {
        let k = Intrinsics::new(10.0, 10.0, 3.5, 1.5).unwrap();
        let projector = Projector::new(&k, &Pose::identity(), 8, 4, 2, 0.1, 100.0);
        // The principal point (3.5, 1.5) is fine (7.5, 3.5), a pixel corner; an offset of
        // 0.1 fine pixel (fine focal length 20) to the right and down rounds to (8, 4).
        let [u, v, z] = projector.project(&[0.01, 0.01, 2.0]).unwrap();
        assert!((u - 7.6).abs() < 1e-5 && (v - 3.6).abs() < 1e-5 && z == 2.0);
        assert_eq!(projector.fine_cell(u, v), Some((8, 4)));
        assert_eq!(projector.fine_cell(-0.51, 0.0), None);
        assert_eq!(projector.fine_cell(15.49, 7.49), Some((15, 7)));
        assert_eq!(projector.fine_cell(15.5, 0.0), None);
        assert_eq!(projector.fine_cell(f32::NAN, 0.0), None);
        assert!(projector.project(&[0.0, 0.0, 0.05]).is_none());
        assert!(projector.project(&[0.0, 0.0, -1.0]).is_none());
        assert!(projector.project(&[0.0, 0.0, 101.0]).is_none());
        // A NaN coordinate makes z NaN (0·NaN is NaN), which the z test culls.
        assert!(projector.project(&[f32::NAN, 0.0, 1.0]).is_none());
    }
}
