//! Hole filling and background-point removal (stage 4 of the splat renderer; the rule is
//! stated in the `splat` module documentation): the decisions are made on f32 depth planes
//! in vectorised rows, then only the replaced pixels look up their front-most neighbour.

use crate::association::NO_POINT;
use crate::raster::{self, Scratch, EMPTY};
use rayon::prelude::*;

/// Runs `iterations` passes of hole filling on `scratch.keys` (`width × height`, the
/// reduced Z-buffer), leaving the result there; stops early after a pass that changes
/// nothing. `confidences` break ties of equal depth.
pub(crate) fn fill_holes(
    scratch: &mut Scratch,
    width: usize,
    height: usize,
    iterations: usize,
    background_ratio: f32,
    confidences: &[f32],
) {
    if iterations == 0 {
        return;
    }
    let Scratch {
        keys,
        next,
        depth,
        next_depth,
        index,
        next_index,
        ..
    } = scratch;
    let shrink = 1.0 / (1.0 + background_ratio);
    // Every pass overwrites all of `next` and the interior rows of the next planes.
    raster::resize_uninitialised(next, keys.len());
    padded_planes(keys, width, height, depth, index);
    resize_with_border(next_depth, width, height, f32::INFINITY);
    resize_with_border(next_index, width, height, NO_POINT);
    for _ in 0..iterations {
        let changed = fill_holes_once(
            Plane { keys, depth, index },
            PlaneMut {
                keys: next,
                depth: next_depth,
                index: next_index,
            },
            width,
            height,
            shrink,
            confidences,
        );
        std::mem::swap(keys, next);
        std::mem::swap(depth, next_depth);
        std::mem::swap(index, next_index);
        if !changed {
            break;
        }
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

/// Rows of hole filling per task: enough work to amortise a task, enough tasks to balance.
const HOLE_FILLING_ROWS: usize = 16;

/// Resizes `plane` to `(width + 2) × (height + 2)` values with `border` in the top and
/// bottom rows; the other rows keep stale values (every pass overwrites them whole, padding
/// included).
fn resize_with_border<T: Copy>(plane: &mut Vec<T>, width: usize, height: usize, border: T) {
    let padded_width = width + 2;
    plane.resize(padded_width * (height + 2), border);
    plane[..padded_width].fill(border);
    plane[padded_width * (height + 1)..].fill(border);
}

/// Writes into `depth` and `index` the depths and point indices of the `width × height`
/// keys, padded by one pixel on every side (+∞ and `NO_POINT` there and at empty pixels).
fn padded_planes(
    keys: &[u64],
    width: usize,
    height: usize,
    depth: &mut Vec<f32>,
    index: &mut Vec<u32>,
) {
    let padded_width = width + 2;
    resize_with_border(depth, width, height, f32::INFINITY);
    resize_with_border(index, width, height, NO_POINT);
    let interior = padded_width..padded_width * (height + 1);
    depth[interior.clone()]
        .par_chunks_mut(padded_width)
        .zip(index[interior].par_chunks_mut(padded_width))
        .zip(keys.par_chunks(width.max(1)))
        .with_min_len(HOLE_FILLING_ROWS)
        .for_each(|((depth_row, index_row), keys)| {
            depth_row[0] = f32::INFINITY;
            depth_row[padded_width - 1] = f32::INFINITY;
            index_row[0] = NO_POINT;
            index_row[padded_width - 1] = NO_POINT;
            for (depth, &k) in depth_row[1..=width].iter_mut().zip(keys) {
                *depth = key_to_depth(k);
            }
            for (index, &k) in index_row[1..=width].iter_mut().zip(keys) {
                *index = raster::key_index(k);
            }
        });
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

/// The state of hole filling: `W×H` keys and their padded depths and point indices (see
/// [`padded_planes`]).
struct Plane<'a> {
    keys: &'a [u64],
    depth: &'a [f32],
    index: &'a [u32],
}

/// The next state, laid out like [`Plane`]; the padding must already be +∞ and `NO_POINT`.
struct PlaneMut<'a> {
    keys: &'a mut [u64],
    depth: &'a mut [f32],
    index: &'a mut [u32],
}

/// One pass of hole filling and background removal from `state` into `next`. Returns
/// whether any pixel changed.
///
/// The decision is made on depths, +∞ for empty pixels and outside the image: a mask "holds
/// a counted neighbour" when its nearest depth is below `limit`, so a pixel is replaced when
/// the farthest of the eight masks' nearest depths is below `limit`. `limit` is `z ·
/// shrink` for an occupied centre (only clearly nearer neighbours count) and +∞ for an empty
/// one (`∞ · shrink = ∞`: any occupied neighbour counts). That is sixteen minima, seven
/// maxima and a comparison per pixel on f32 lanes, which vectorise; only the replaced pixels
/// then look for their front-most neighbour among the keys (ties by the full order).
fn fill_holes_once(
    state: Plane<'_>,
    next: PlaneMut<'_>,
    width: usize,
    height: usize,
    shrink: f32,
    confidences: &[f32],
) -> bool {
    let padded_width = width + 2;
    let Plane { keys, depth, index } = state;
    let interior = padded_width..padded_width * (height + 1);
    let block_samples = padded_width * HOLE_FILLING_ROWS;
    next.keys
        .par_chunks_mut((width * HOLE_FILLING_ROWS).max(1))
        .zip(next.depth[interior.clone()].par_chunks_mut(block_samples))
        .zip(next.index[interior].par_chunks_mut(block_samples))
        .enumerate()
        .map(|(block, ((out_keys, out_depth), out_index))| {
            let mut changed = false;
            let mut replace = vec![0u8; width.next_multiple_of(8)];
            let mut choice = vec![0u8; width];
            let rows = out_keys
                .chunks_mut(width.max(1))
                .zip(out_depth.chunks_mut(padded_width))
                .zip(out_index.chunks_mut(padded_width));
            for (row, ((out_keys, out_depth), out_index)) in rows.enumerate() {
                let y = block * HOLE_FILLING_ROWS + row;
                let depth_rows = [
                    &depth[y * padded_width..][..padded_width],
                    &depth[(y + 1) * padded_width..][..padded_width],
                    &depth[(y + 2) * padded_width..][..padded_width],
                ];
                let index_rows = [
                    &index[y * padded_width..][..padded_width],
                    &index[(y + 1) * padded_width..][..padded_width],
                    &index[(y + 2) * padded_width..][..padded_width],
                ];
                decide_row(
                    depth_rows,
                    index_rows,
                    shrink,
                    &mut replace[..width],
                    &mut choice,
                );
                let row_keys = &keys[y * width..][..width];
                out_keys.copy_from_slice(row_keys);
                out_depth.copy_from_slice(depth_rows[1]);
                out_index.copy_from_slice(index_rows[1]);
                // Eight decisions (0 or 1 each) per word: skip words with none, visit the rest
                // bit by bit (a branch per pixel would be mispredicted on noisy input).
                for (word_index, word) in replace.chunks_exact(8).enumerate() {
                    let mut word = u64::from_le_bytes(word.try_into().expect("8 bytes"));
                    while word != 0 {
                        let x = word_index * 8 + (word.trailing_zeros() / 8) as usize;
                        word &= word - 1;
                        let nearest = match NEIGHBOURS.get(choice[x] as usize) {
                            // Every neighbour at the nearest depth holds this one point.
                            Some(&(dx, dy)) => {
                                let (nx, ny) = (x as isize + dx, y as isize + dy);
                                keys[ny as usize * width + nx as usize]
                            }
                            None => nearest_neighbour(keys, width, height, x, y, confidences),
                        };
                        changed |= nearest != row_keys[x];
                        out_keys[x] = nearest;
                        out_depth[x + 1] = raster::key_depth(nearest);
                        out_index[x + 1] = raster::key_index(nearest);
                    }
                }
            }
            changed
        })
        .reduce(|| false, |a, b| a | b)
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
        for (width, height) in [(1, 1), (1, 9), (9, 1), (2, 3), (13, 7), (40, 37), (64, 20)] {
            for empty_share in [0.05, 0.3, 0.7] {
                // Coarse depths make exact ties; some ratios sit exactly on depth ratios.
                let mut keys: Vec<u64> = (0..width * height)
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
                    let shrink = 1.0 / (1.0 + ratio);
                    let (mut depth, mut index) = (Vec::new(), Vec::new());
                    padded_planes(&keys, width, height, &mut depth, &mut index);
                    let mut next = vec![7; keys.len()];
                    // Stale values where a pass must overwrite them.
                    let padded = (width + 2) * (height + 2);
                    let (mut next_depth, mut next_index) = (vec![-1.0; padded], vec![3; padded]);
                    resize_with_border(&mut next_depth, width, height, f32::INFINITY);
                    resize_with_border(&mut next_index, width, height, NO_POINT);
                    let changed = fill_holes_once(
                        Plane {
                            keys: &keys,
                            depth: &depth,
                            index: &index,
                        },
                        PlaneMut {
                            keys: &mut next,
                            depth: &mut next_depth,
                            index: &mut next_index,
                        },
                        width,
                        height,
                        shrink,
                        &confidences,
                    );
                    let (expected, expected_changed) =
                        fill_holes_reference(&keys, width, height, ratio, &confidences);
                    assert_eq!(next, expected, "{width}x{height} ratio {ratio}");
                    assert_eq!(changed, expected_changed);
                    let (mut expected_depth, mut expected_index) = (Vec::new(), Vec::new());
                    padded_planes(
                        &expected,
                        width,
                        height,
                        &mut expected_depth,
                        &mut expected_index,
                    );
                    assert_eq!(
                        next_depth.iter().map(|z| z.to_bits()).collect::<Vec<_>>(),
                        expected_depth
                            .iter()
                            .map(|z| z.to_bits())
                            .collect::<Vec<_>>()
                    );
                    assert_eq!(next_index, expected_index);
                    if ratio == 0.1 {
                        keys = next;
                    }
                }
            }
        }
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
