//! Hole filling and background-point removal (stage 4 of the splat renderer; the rule is
//! stated in the `splat` module documentation): the decisions are made on f32 depth planes
//! in vectorised rows, then only the replaced pixels look up their front-most neighbour.

use crate::association::NO_POINT;
use crate::raster::{self, Scratch, EMPTY};
use rayon::prelude::*;

/// Runs `iterations` passes of hole filling on `scratch.keys` (`width × height`, the
/// reduced Z-buffer), leaving the result there; stops early once a pass changes nothing (a
/// fixed point: every later pass would change nothing either). `confidences` break ties of
/// equal depth.
///
/// Passes go [`PASSES_PER_SWEEP`] at a time: one parallel sweep over blocks of rows, each
/// block running the passes on a window of its rows plus one halo row per remaining pass on
/// either side (rows a neighbouring block computes too). The intermediate states then stay
/// in the core's cache instead of travelling through whole-image planes.
pub(crate) fn fill_holes(
    scratch: &mut Scratch,
    width: usize,
    height: usize,
    iterations: usize,
    background_ratio: f32,
    confidences: &[f32],
) {
    if iterations == 0 || width == 0 || height == 0 {
        return;
    }
    let Scratch { keys, next, .. } = scratch;
    let shrink = 1.0 / (1.0 + background_ratio);
    let mut remaining = iterations;
    while remaining > 0 {
        let passes = remaining.min(PASSES_PER_SWEEP);
        // Every sweep overwrites all of `next`.
        raster::resize_uninitialised(next, keys.len());
        let rule = Rule {
            width,
            height,
            shrink,
            confidences,
        };
        let last_pass_changed = sweep(keys, next, passes, rule);
        std::mem::swap(keys, next);
        remaining -= passes;
        if !last_pass_changed {
            break;
        }
    }
}

/// Passes run per sweep: each one more needs one more halo row on both sides of a block.
const PASSES_PER_SWEEP: usize = 2;

/// Output rows per task of a sweep: enough work to amortise a task and its halo rows, enough
/// tasks to balance.
const BLOCK_ROWS: usize = 16;

/// What a pass needs besides the state.
#[derive(Clone, Copy)]
struct Rule<'a> {
    width: usize,
    height: usize,
    /// `1 / (1 + background_ratio)`.
    shrink: f32,
    confidences: &'a [f32],
}

/// Runs `passes` passes from `keys` into `out`; returns whether the last one changed any
/// pixel.
fn sweep(keys: &[u64], out: &mut [u64], passes: usize, rule: Rule<'_>) -> bool {
    let Rule { width, height, .. } = rule;
    out.par_chunks_mut(width * BLOCK_ROWS)
        .enumerate()
        .map(|(block, out_keys)| {
            let first = block * BLOCK_ROWS;
            let end = (first + BLOCK_ROWS).min(height);
            // The rows pass `p` computes (pass 0: the rows loaded), the block widened by one
            // row on either side for every pass after it.
            let rows_of_pass = |p: usize| {
                let halo = passes - p;
                first.saturating_sub(halo)..(end + halo).min(height)
            };
            BUFFERS.with(|buffers| {
                let SweepBuffers { state, next, rows } = &mut *buffers.borrow_mut();
                rows.fit(width);
                state.load(keys, width, rows_of_pass(0));
                for p in 1..passes {
                    state.pass_into(next, rows_of_pass(p), rows, rule);
                    std::mem::swap(state, next);
                }
                state.last_pass(out_keys, first..end, rows, rule)
            })
        })
        .reduce(|| false, |a, b| a | b)
}

/// The memory of a sweep task: two windows (the state and the next) and the row decisions.
#[derive(Default)]
struct SweepBuffers {
    state: Window,
    next: Window,
    rows: RowScratch,
}

thread_local! {
    /// Kept per thread between calls: allocating the windows per task would fault in fresh
    /// pages every time.
    static BUFFERS: std::cell::RefCell<SweepBuffers> = Default::default();
}

/// A band of image rows of the hole-filling state: their keys, and their depths and point
/// indices padded by one pixel on every side (+∞ depth, `NO_POINT` index). A padding row is
/// read only where the band's edge is the image's edge: the rows a pass computes have their
/// neighbours inside the band or outside the image.
#[derive(Default)]
struct Window {
    /// The image rows held.
    rows: std::ops::Range<usize>,
    keys: Vec<u64>,
    depth: Vec<f32>,
    index: Vec<u32>,
}

impl Window {
    /// Sizes the window for `rows` of `width` pixels and writes its padding rows; the other
    /// rows keep stale values for the caller to overwrite.
    fn resize(&mut self, width: usize, rows: std::ops::Range<usize>) {
        let (padded_width, count) = (width + 2, rows.len());
        self.rows = rows;
        self.keys.resize(count * width, EMPTY);
        self.depth.resize((count + 2) * padded_width, f32::INFINITY);
        self.index.resize((count + 2) * padded_width, NO_POINT);
        let last = (count + 1) * padded_width;
        self.depth[..padded_width].fill(f32::INFINITY);
        self.depth[last..].fill(f32::INFINITY);
        self.index[..padded_width].fill(NO_POINT);
        self.index[last..].fill(NO_POINT);
    }

    /// Image rows `rows` of `keys`, with their depths and indices.
    fn load(&mut self, keys: &[u64], width: usize, rows: std::ops::Range<usize>) {
        let padded_width = width + 2;
        self.resize(width, rows.clone());
        self.keys
            .copy_from_slice(&keys[rows.start * width..rows.end * width]);
        let interior = padded_width..self.depth.len() - padded_width;
        let planes = self.depth[interior.clone()]
            .chunks_mut(padded_width)
            .zip(self.index[interior].chunks_mut(padded_width))
            .zip(self.keys.chunks(width));
        for ((depth, index), keys) in planes {
            depth[0] = f32::INFINITY;
            depth[padded_width - 1] = f32::INFINITY;
            index[0] = NO_POINT;
            index[padded_width - 1] = NO_POINT;
            for (depth, &k) in depth[1..=width].iter_mut().zip(keys) {
                *depth = key_to_depth(k);
            }
            for (index, &k) in index[1..=width].iter_mut().zip(keys) {
                *index = raster::key_index(k);
            }
        }
    }

    /// One pass over image rows `rows` (inside this window but for rows whose neighbours
    /// are outside the image) into `next`.
    fn pass_into(
        &self,
        next: &mut Window,
        rows: std::ops::Range<usize>,
        scratch: &mut RowScratch,
        rule: Rule<'_>,
    ) {
        let padded_width = rule.width + 2;
        next.resize(rule.width, rows.clone());
        let interior = padded_width..next.depth.len() - padded_width;
        let outputs = next
            .keys
            .chunks_mut(rule.width)
            .zip(next.depth[interior.clone()].chunks_mut(padded_width))
            .zip(next.index[interior].chunks_mut(padded_width));
        for (y, ((keys, depth), index)) in rows.zip(outputs) {
            self.pass_row(y, keys, Some((depth, index)), scratch, rule);
        }
    }

    /// The last pass of a sweep: image rows `rows` into `out` (keys only). Returns whether
    /// any pixel changed.
    fn last_pass(
        &self,
        out: &mut [u64],
        rows: std::ops::Range<usize>,
        scratch: &mut RowScratch,
        rule: Rule<'_>,
    ) -> bool {
        let mut changed = false;
        for (y, keys) in rows.zip(out.chunks_mut(rule.width)) {
            changed |= self.pass_row(y, keys, None, scratch, rule);
        }
        changed
    }

    /// One pass over image row `y`: its keys into `out_keys` and, when given, its padded
    /// depth and index rows into `out_planes`. Returns whether any pixel changed.
    ///
    /// The decision is made on depths, +∞ for empty pixels and outside the image: a mask
    /// "holds a counted neighbour" when its nearest depth is below `limit`, so a pixel is
    /// replaced when the farthest of the eight masks' nearest depths is below `limit`. `limit`
    /// is `z · shrink` for an occupied centre (only clearly nearer neighbours count) and +∞
    /// for an empty one (`∞ · shrink = ∞`: any occupied neighbour counts). That is sixteen
    /// minima, seven maxima and a comparison per pixel on f32 lanes, which vectorise; only the
    /// replaced pixels then look for their front-most neighbour among the keys.
    fn pass_row(
        &self,
        y: usize,
        out_keys: &mut [u64],
        out_planes: Option<(&mut [f32], &mut [u32])>,
        scratch: &mut RowScratch,
        rule: Rule<'_>,
    ) -> bool {
        let (width, padded_width) = (rule.width, rule.width + 2);
        // Window row `local` is padded row `local + 1`; rows above and below are padded too.
        let local = y - self.rows.start;
        let depth_row = |r: usize| &self.depth[r * padded_width..][..padded_width];
        let index_row = |r: usize| &self.index[r * padded_width..][..padded_width];
        let depth_rows = [depth_row(local), depth_row(local + 1), depth_row(local + 2)];
        let index_rows = [index_row(local), index_row(local + 1), index_row(local + 2)];
        let RowScratch { replace, choice } = scratch;
        decide_row(
            depth_rows,
            index_rows,
            rule.shrink,
            &mut replace[..width],
            choice,
        );
        let keys = &self.keys;
        let row_keys = &keys[local * width..][..width];
        out_keys.copy_from_slice(row_keys);
        let mut out_planes = out_planes.map(|(depth, index)| {
            depth.copy_from_slice(depth_rows[1]);
            index.copy_from_slice(index_rows[1]);
            (depth, index)
        });
        let mut changed = false;
        // Eight decisions (0 or 1 each) per word: skip words with none, visit the rest bit by
        // bit (a branch per pixel would be mispredicted on noisy input).
        for (word_index, word) in replace.chunks_exact(8).enumerate() {
            let mut word = u64::from_le_bytes(word.try_into().expect("8 bytes"));
            while word != 0 {
                let x = word_index * 8 + (word.trailing_zeros() / 8) as usize;
                word &= word - 1;
                let nearest = match NEIGHBOURS.get(choice[x] as usize) {
                    // Every neighbour at the nearest depth holds this one point.
                    Some(&(dx, dy)) => {
                        let (nx, ny) = (x as isize + dx, local as isize + dy);
                        keys[ny as usize * width + nx as usize]
                    }
                    // Rows outside the window are outside the image here (see `Window`).
                    None => {
                        nearest_neighbour(keys, width, self.rows.len(), x, local, rule.confidences)
                    }
                };
                changed |= nearest != row_keys[x];
                out_keys[x] = nearest;
                if let Some((depth, index)) = out_planes.as_mut() {
                    depth[x + 1] = raster::key_depth(nearest);
                    index[x + 1] = raster::key_index(nearest);
                }
            }
        }
        changed
    }
}

/// Per-row decisions of [`decide_row`], reused across rows, tasks and calls.
#[derive(Default)]
struct RowScratch {
    /// One byte per pixel, padded to whole words of eight.
    replace: Vec<u8>,
    choice: Vec<u8>,
}

impl RowScratch {
    /// Sizes the buffers for rows of `width` pixels. The padding of `replace` past `width`
    /// must read "keep": the bit scan visits whole words.
    fn fit(&mut self, width: usize) {
        self.replace.clear();
        self.replace.resize(width.next_multiple_of(8), 0);
        self.choice.resize(width, 0);
    }
}

/// Neighbour offsets, numbered 0..8 in reading order (the centre left out).
const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// The keys of the eight neighbours of `(x, y)`, [`EMPTY`] outside the image.
#[inline]
fn neighbourhood(keys: &[u64], width: usize, height: usize, x: usize, y: usize) -> [u64; 8] {
    if x >= 1 && y >= 1 && x + 1 < width && y + 1 < height {
        let i = y * width + x;
        let (up, down) = (i - width, i + width);
        return [
            keys[up - 1],
            keys[up],
            keys[up + 1],
            keys[i - 1],
            keys[i + 1],
            keys[down - 1],
            keys[down],
            keys[down + 1],
        ];
    }
    NEIGHBOURS.map(|(dx, dy)| {
        let (nx, ny) = (x as isize + dx, y as isize + dy);
        if nx < 0 || ny < 0 || nx >= width as isize || ny >= height as isize {
            EMPTY
        } else {
            keys[ny as usize * width + nx as usize]
        }
    })
}

/// The depth of a key, +∞ for [`EMPTY`].
#[inline]
fn key_to_depth(k: u64) -> f32 {
    if k == EMPTY {
        f32::INFINITY
    } else {
        raster::key_depth(k)
    }
}

/// The smaller of two depths (no NaN here), written so that it compiles to one `minps`.
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// `replace[x]` = 1 when pixel `x` of the centre row is a hole or a background point, else 0;
/// `choice[x]` = the number (in [`NEIGHBOURS`]) of the first neighbour at the nearest depth
/// when every neighbour at that depth holds the same point (so the same key: the front-most
/// one), or 8 when different points share the nearest depth or all neighbours are empty,
/// which leaves the choice to the keys and confidences. Copies of one point are common after
/// a first pass (a filled pixel repeats its neighbour), so comparing indices here spares
/// most pixels that search. The rows are padded by one pixel on each side (+∞ depth,
/// `NO_POINT` index); `replace` and `choice` are the image width.
fn decide_row(
    depth: [&[f32]; 3],
    index: [&[u32]; 3],
    shrink: f32,
    replace: &mut [u8],
    choice: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        unsafe { decide_row_avx2(depth, index, shrink, replace, choice) };
        return;
    }
    decide_row_body(depth, index, shrink, replace, choice);
}

/// [`decide_row_body`] compiled for AVX2: eight lanes instead of four, the same operations
/// and so the same decisions.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn decide_row_avx2(
    depth: [&[f32]; 3],
    index: [&[u32]; 3],
    shrink: f32,
    replace: &mut [u8],
    choice: &mut [u8],
) {
    decide_row_body(depth, index, shrink, replace, choice);
}

#[inline(always)]
fn decide_row_body(
    depth: [&[f32]; 3],
    index: [&[u32]; 3],
    shrink: f32,
    replace: &mut [u8],
    choice: &mut [u8],
) {
    let width = replace.len();
    let [above, centre, below] = depth;
    let [index_above, index_centre, index_below] = index;
    let (ia, ib, ic) = (
        &index_above[..width],
        &index_above[1..=width],
        &index_above[2..width + 2],
    );
    let (id, ie) = (&index_centre[..width], &index_centre[2..width + 2]);
    let (i_f, ig, ih) = (
        &index_below[..width],
        &index_below[1..=width],
        &index_below[2..width + 2],
    );
    let (a, b, c) = (&above[..width], &above[1..=width], &above[2..width + 2]);
    let (d, m, e) = (&centre[..width], &centre[1..=width], &centre[2..width + 2]);
    let (f, g, h) = (&below[..width], &below[1..=width], &below[2..width + 2]);
    let choice = &mut choice[..width];
    for x in 0..width {
        // Neighbours in reading order: a b c / d · e / f g h.
        let (ab, bc, fg, gh) = (
            min(a[x], b[x]),
            min(b[x], c[x]),
            min(f[x], g[x]),
            min(g[x], h[x]),
        );
        let left = min(min(a[x], d[x]), f[x]);
        let right = min(min(c[x], e[x]), h[x]);
        let top = min(ab, c[x]);
        let bottom = min(fg, h[x]);
        let top_left = min(ab, d[x]);
        let top_right = min(bc, e[x]);
        let bottom_left = min(fg, d[x]);
        let bottom_right = min(gh, e[x]);
        let sides = max(max(left, right), max(top, bottom));
        let corners = max(max(top_left, top_right), max(bottom_left, bottom_right));
        replace[x] = (max(sides, corners) < m[x] * shrink) as u8;
        let nearest = min(min(top, bottom), min(d[x], e[x]));
        let neighbours = [a[x], b[x], c[x], d[x], e[x], f[x], g[x], h[x]];
        let indices = [ia[x], ib[x], ic[x], id[x], ie[x], i_f[x], ig[x], ih[x]];
        let (mut first, mut first_index) = (8u8, NO_POINT);
        for i in (0..8).rev() {
            let here = neighbours[i] == nearest;
            first = if here { i as u8 } else { first };
            first_index = if here { indices[i] } else { first_index };
        }
        let mut one_point = true;
        for i in 0..8 {
            one_point &= (neighbours[i] != nearest) | (indices[i] == first_index);
        }
        // An empty neighbourhood has eight neighbours "at" +∞, all `NO_POINT`.
        choice[x] = if one_point & (nearest < f32::INFINITY) {
            first
        } else {
            8
        };
    }
}

/// The front-most occupied neighbour of `(x, y)` in the renderer's order (at least one must
/// be occupied).
#[inline]
fn nearest_neighbour(
    keys: &[u64],
    width: usize,
    height: usize,
    x: usize,
    y: usize,
    confidences: &[f32],
) -> u64 {
    let neighbours = neighbourhood(keys, width, height, x, y);
    // Keys order by depth, then index; only equal depths need the confidences.
    let nearest = neighbours.iter().copied().fold(EMPTY, u64::min);
    let tied = neighbours.iter().fold(false, |tied, &k| {
        tied | ((k >> 32 == nearest >> 32) & (k != nearest))
    });
    if !tied {
        return nearest;
    }
    neighbours.iter().copied().fold(EMPTY, |best, k| {
        if raster::precedes(k, best, Some(confidences)) {
            k
        } else {
            best
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The eight one-sided masks as bit sets over [`NEIGHBOURS`] (the module documentation's
    /// rule, spelled out literally for the reference below).
    const MASKS: [u8; 8] = [
        0b0010_1001, // left column: 0, 3, 5
        0b1001_0100, // right column: 2, 4, 7
        0b0000_0111, // top row: 0, 1, 2
        0b1110_0000, // bottom row: 5, 6, 7
        0b0000_1011, // top-left L: 0, 1, 3
        0b0001_0110, // top-right L: 1, 2, 4
        0b0110_1000, // bottom-left L: 3, 5, 6
        0b1101_0000, // bottom-right L: 4, 6, 7
    ];

    /// One pass of hole filling written pixel by pixel from the documented rule, with
    /// neighbours counted per mask: the oracle of the vectorised pass.
    fn fill_holes_reference(
        keys: &[u64],
        width: usize,
        height: usize,
        background_ratio: f32,
        confidences: &[f32],
    ) -> (Vec<u64>, bool) {
        let shrink = 1.0 / (1.0 + background_ratio);
        let mut next = keys.to_vec();
        for y in 0..height {
            for x in 0..width {
                let centre = keys[y * width + x];
                let neighbours = neighbourhood(keys, width, height, x, y);
                let counts = |k: u64| {
                    k != EMPTY
                        && (centre == EMPTY
                            || raster::key_depth(k) < raster::key_depth(centre) * shrink)
                };
                let set = neighbours
                    .iter()
                    .enumerate()
                    .fold(0u8, |set, (bit, &k)| set | ((counts(k) as u8) << bit));
                if MASKS.iter().all(|&mask| set & mask != 0) {
                    next[y * width + x] = neighbours.iter().copied().fold(EMPTY, |best, k| {
                        if raster::precedes(k, best, Some(confidences)) {
                            k
                        } else {
                            best
                        }
                    });
                }
            }
        }
        let changed = next != keys;
        (next, changed)
    }

    #[test]
    fn vectorised_hole_filling_matches_the_rule_pixel_by_pixel() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let points = 200;
        let confidences: Vec<f32> = (0..points).map(|_| rng.gen_range(0..3) as f32).collect();
        // Heights around the block size and its halo rows: a last block of one row, of a
        // whole block, a single block, a single row.
        let sizes = [
            (1, 1),
            (1, 9),
            (9, 1),
            (2, 3),
            (13, 7),
            (40, 37),
            (64, 20),
            (7, 33),
            (5, 48),
            (11, 17),
        ];
        let mut passes_compared = 0;
        for (width, height) in sizes {
            for empty_share in [0.05, 0.3, 0.7] {
                // Coarse depths and few points make exact ties of both kinds (copies of one
                // point, different points at one depth); some ratios sit on depth ratios.
                let keys: Vec<u64> = (0..width * height)
                    .map(|_| {
                        if rng.gen_bool(empty_share) {
                            EMPTY
                        } else {
                            let z = 1.0 + rng.gen_range(0..12) as f32 * 0.25;
                            raster::key(z, rng.gen_range(0..points as u32))
                        }
                    })
                    .collect();
                for ratio in [0.0, 0.1, 0.25, 1.0] {
                    for iterations in 1..=5 {
                        let mut scratch = Scratch::default();
                        scratch.keys = keys.clone();
                        // Stale values where a sweep must overwrite them.
                        scratch.next = vec![7; keys.len()];
                        fill_holes(&mut scratch, width, height, iterations, ratio, &confidences);
                        let mut expected = keys.clone();
                        for _ in 0..iterations {
                            let (next, changed) =
                                fill_holes_reference(&expected, width, height, ratio, &confidences);
                            expected = next;
                            passes_compared += 1;
                            if !changed {
                                break;
                            }
                        }
                        assert!(
                            scratch.keys == expected,
                            "{width}x{height} ratio {ratio}, {iterations} passes"
                        );
                    }
                }
            }
        }
        assert!(passes_compared > 1000, "{passes_compared}");
    }

    #[test]
    fn reused_row_decisions_keep_no_stale_replacements() {
        // The buffers live per thread across calls: after rows of 16 pixels all replaced,
        // rows of 5 must not see decisions past pixel 5 (the bit scan reads whole words).
        let mut rows = RowScratch::default();
        rows.fit(16);
        rows.replace.fill(1);
        rows.fit(5);
        assert_eq!(rows.replace.len(), 8);
        assert_eq!(rows.replace[5..], [0, 0, 0]);
        assert_eq!(rows.choice.len(), 5);
    }

    #[test]
    fn every_code_path_of_the_decision_rows_agrees() {
        // The test above runs the path this CPU picks (AVX2 on CI); this one holds the
        // baseline build to the same decisions. Coarse depths, few point indices and empty
        // (+inf) pixels make exact ties of both kinds; 203 is not a multiple of any vector
        // width.
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let width = 203;
        let row = |rng: &mut rand_chacha::ChaCha8Rng| -> (Vec<f32>, Vec<u32>) {
            (0..width + 2)
                .map(|_| {
                    if rng.gen_bool(0.3) {
                        (f32::INFINITY, NO_POINT)
                    } else {
                        (1.0 + rng.gen_range(0..6) as f32 * 0.5, rng.gen_range(0..3))
                    }
                })
                .unzip()
        };
        let (mut replaced, mut by_one_point, mut by_keys) = (0, 0, 0);
        for shrink in [1.0, 1.0 / 1.1, 0.5] {
            let rows = [row(&mut rng), row(&mut rng), row(&mut rng)];
            let depth = [&rows[0].0[..], &rows[1].0[..], &rows[2].0[..]];
            let index = [&rows[0].1[..], &rows[1].1[..], &rows[2].1[..]];
            let (mut replace, mut choice) = (vec![9; width], vec![9; width]);
            decide_row(depth, index, shrink, &mut replace, &mut choice);
            let (mut baseline_replace, mut baseline_choice) = (vec![9; width], vec![9; width]);
            decide_row_body(
                depth,
                index,
                shrink,
                &mut baseline_replace,
                &mut baseline_choice,
            );
            assert_eq!(replace, baseline_replace, "shrink {shrink}");
            assert_eq!(choice, baseline_choice, "shrink {shrink}");
            replaced += replace.iter().filter(|&&r| r == 1).count();
            by_one_point += choice.iter().filter(|&&c| c < 8).count();
            by_keys += choice.iter().filter(|&&c| c == 8).count();
        }
        assert!(
            replaced > 20 && by_one_point > 20 && by_keys > 20,
            "the rows must hold holes or background ({replaced}) and both kinds of choice \
             ({by_one_point}, {by_keys})"
        );
    }
}
