//! Clean-up of a disparity map (0 = invalid): speckle removal — connected regions of similar
//! disparity too small to be real surfaces are mismatches, so they are invalidated — and a
//! median over each valid pixel's valid neighbours, which removes isolated outliers without
//! growing into the holes.

use rayon::prelude::*;

/// Invalidates 4-connected regions (neighbours within `max_diff` px) of fewer than `min_size`
/// valid pixels.
///
/// One scan in image order labels runs of connected pixels along each row and joins a run with
/// the runs above it that it touches (union–find over runs, whose count is far below the
/// pixels'); a second scan invalidates the pixels of small regions. The regions are those of a
/// flood fill, found without its random access to the whole image.
pub fn remove_speckles(disparity: &mut [f32], width: usize, min_size: usize, max_diff: f32) {
    remove_speckles_with(
        &mut SpeckleScratch::default(),
        disparity,
        width,
        min_size,
        max_diff,
    );
}

/// The buffers of [`remove_speckles`], which a matcher keeps from pair to pair.
#[derive(Default)]
pub(crate) struct SpeckleScratch {
    run_of: Vec<u32>,
    parent: Vec<u32>,
    size: Vec<u32>,
    small: Vec<bool>,
}

/// [`remove_speckles`] with the buffers of `scratch`.
pub(crate) fn remove_speckles_with(
    scratch: &mut SpeckleScratch,
    disparity: &mut [f32],
    width: usize,
    min_size: usize,
    max_diff: f32,
) {
    if min_size <= 1 || width == 0 {
        return;
    }
    let height = disparity.len() / width;
    let joined = |a: f32, b: f32| b > 0.0 && (a - b).abs() <= max_diff;
    // Each valid pixel's run (NONE: invalid); a run's parent and, at roots, the region's size.
    const NONE: u32 = u32::MAX;
    let SpeckleScratch {
        run_of,
        parent,
        size,
        small,
    } = scratch;
    run_of.clear();
    run_of.resize(disparity.len(), NONE);
    parent.clear();
    size.clear();
    for y in 0..height {
        let row = y * width..(y + 1) * width;
        // The last pair of runs joined, which the next pixels of the same runs repeat.
        let mut last_joined = (NONE, NONE);
        for i in row {
            let value = disparity[i];
            if value.is_nan() || value <= 0.0 {
                continue;
            }
            let run = if i % width > 0 && run_of[i - 1] != NONE && joined(value, disparity[i - 1]) {
                run_of[i - 1]
            } else {
                parent.push(parent.len() as u32);
                size.push(0);
                (parent.len() - 1) as u32
            };
            run_of[i] = run;
            size[run as usize] += 1;
            if y > 0 {
                let above = run_of[i - width];
                if above != NONE
                    && (run, above) != last_joined
                    && joined(value, disparity[i - width])
                {
                    last_joined = (run, above);
                    union(parent, run, above);
                }
            }
        }
    }
    // A run's size entry is only its own pixels until its root has collected them.
    for run in 0..parent.len() as u32 {
        let root = find(parent, run);
        if root != run {
            size[root as usize] += std::mem::take(&mut size[run as usize]);
        }
    }
    small.clear();
    for run in 0..parent.len() as u32 {
        small.push((size[find(parent, run) as usize] as usize) < min_size);
    }
    for (value, &run) in disparity.iter_mut().zip(run_of.iter()) {
        if run != NONE && small[run as usize] {
            *value = 0.0;
        }
    }
}

/// The root of `run`'s tree, halving the path on the way.
fn find(parent: &mut [u32], mut run: u32) -> u32 {
    while parent[run as usize] != run {
        let grand = parent[parent[run as usize] as usize];
        parent[run as usize] = grand;
        run = grand;
    }
    run
}

/// Joins the trees of `a` and `b` (the smaller run index becomes the root, so the result does
/// not depend on the order of joins). Sizes are gathered at the roots afterwards.
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (a, b) = (find(parent, a), find(parent, b));
    if a != b {
        let (root, child) = (a.min(b), a.max(b));
        parent[child as usize] = root;
    }
}

/// The smallest difference, px, between the two sides of a hole that [`erode_raised_sides`]
/// takes for a depth edge: the speckle filter joins neighbours within 1 px
/// ([`crate::Config::speckle_max_diff`]), so a larger step is a separate surface.
pub const EROSION_MIN_STEP: f32 = 1.0;

/// Invalidates `depth` pixels on the raised side of each hole at a depth edge: along every row,
/// then along every column of the rows' result, wherever the valid pixels just before and just
/// after a run of invalid ones differ by more than [`EROSION_MIN_STEP`], the `depth` pixels
/// next to the run on the side with the larger disparity (or as many as that side has) become
/// invalid. Runs that touch the border have only one side and are left alone. Why, and the
/// measurement that set the default depth: [`crate::Config::smoothed_edge_erosion`].
pub fn erode_raised_sides(disparity: &mut [f32], width: usize, depth: usize) {
    if depth == 0 || width == 0 {
        return;
    }
    let height = disparity.len() / width;
    let mut source = vec![0f32; width.max(height)];
    for row in disparity.chunks_exact_mut(width) {
        source[..width].copy_from_slice(row);
        erode_line(&source[..width], depth, |i| row[i] = 0.0);
    }
    for x in 0..width {
        for (y, value) in source[..height].iter_mut().enumerate() {
            *value = disparity[y * width + x];
        }
        erode_line(&source[..height], depth, |y| disparity[y * width + x] = 0.0);
    }
}

/// [`erode_raised_sides`] along one line: `invalidate(i)` for each index of `line` it takes.
fn erode_line(line: &[f32], depth: usize, mut invalidate: impl FnMut(usize)) {
    let valid = |value: f32| value > 0.0;
    let mut i = 0;
    while i < line.len() {
        if valid(line[i]) {
            i += 1;
            continue;
        }
        let start = i;
        while i < line.len() && !valid(line[i]) {
            i += 1;
        }
        if start == 0 || i == line.len() {
            continue;
        }
        let (before, after) = (line[start - 1], line[i]);
        if after > before + EROSION_MIN_STEP {
            (i..(i + depth).min(line.len())).for_each(&mut invalidate);
        } else if before > after + EROSION_MIN_STEP {
            (start.saturating_sub(depth)..start).for_each(&mut invalidate);
        }
    }
}

/// The median of each valid pixel's valid neighbours within `radius` (itself included);
/// invalid pixels stay invalid. Of an even count, the upper middle value.
pub fn median_filter(disparity: &[f32], width: usize, radius: usize) -> Vec<f32> {
    if radius == 0 || width == 0 {
        return disparity.to_vec();
    }
    let height = disparity.len() / width;
    let side = 2 * radius + 1;
    let mut out = vec![0f32; disparity.len()];
    out.par_chunks_mut(width).enumerate().for_each_init(
        || Vec::with_capacity(side * side),
        |window: &mut Vec<u32>, (y, row)| {
            for (x, value) in row.iter_mut().enumerate() {
                let centre = disparity[y * width + x];
                if centre <= 0.0 {
                    continue;
                }
                // Positive floats order like their bit patterns, which compare faster.
                if radius == 1 && x > 0 && x + 1 < width && y > 0 && y + 1 < height {
                    let at = |dx: usize, dy: usize| disparity[(y + dy - 1) * width + x + dx - 1];
                    let nine = [
                        at(0, 0),
                        at(1, 0),
                        at(2, 0),
                        at(0, 1),
                        at(1, 1),
                        at(2, 1),
                        at(0, 2),
                        at(1, 2),
                        at(2, 2),
                    ];
                    if nine.iter().all(|&d| d > 0.0) {
                        *value = f32::from_bits(median_of_nine(nine.map(f32::to_bits)));
                        continue;
                    }
                }
                window.clear();
                for ny in y.saturating_sub(radius)..(y + radius + 1).min(height) {
                    for nx in x.saturating_sub(radius)..(x + radius + 1).min(width) {
                        let other = disparity[ny * width + nx];
                        if other > 0.0 {
                            window.push(other.to_bits());
                        }
                    }
                }
                let middle = if window.len() == 9 {
                    median_of_nine(window.as_slice().try_into().expect("nine values"))
                } else {
                    let half = window.len() / 2;
                    *window.select_nth_unstable(half).1
                };
                *value = f32::from_bits(middle);
            }
        },
    );
    out
}

/// The median of nine values by Paeth's 19-exchange network: straight-line min/max, no
/// branches.
#[allow(unused_assignments)] // the network leaves values it no longer needs
fn median_of_nine(v: [u32; 9]) -> u32 {
    let [mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7, mut a8] = v;
    macro_rules! exchange {
        ($($a:ident $b:ident),*) => {$(
            let low = $a.min($b);
            $b = $a.max($b);
            $a = low;
        )*};
    }
    exchange!(a1 a2, a4 a5, a7 a8, a0 a1, a3 a4, a6 a7, a1 a2, a4 a5, a7 a8, a0 a3, a5 a8,
        a4 a7, a3 a6, a1 a4, a2 a5, a4 a7, a4 a2, a6 a4, a4 a2);
    let _ = (a0, a1, a3, a5, a6, a7, a8);
    a4
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn erosion_takes_the_raised_side_of_a_hole_at_a_depth_edge_only() {
        // One row: background 10, a hole, a nearer surface 20 (raised side right), then a hole
        // and 19.5 (a step within 1 px: not an edge), then the border.
        let mut row = vec![10.0; 6];
        row.extend([0.0; 3]);
        row.extend([20.0; 8]);
        row.extend([0.0; 2]);
        row.extend([19.5; 5]);
        let mut map = row.clone();
        erode_raised_sides(&mut map, row.len(), 3);
        let mut expected = row.clone();
        expected[9..12].fill(0.0);
        assert_eq!(map, expected);
        // Mirrored, the raised side is on the left of the hole.
        let mut mirrored: Vec<f32> = row.iter().rev().copied().collect();
        erode_raised_sides(&mut mirrored, row.len(), 3);
        let expected: Vec<f32> = expected.iter().rev().copied().collect();
        assert_eq!(mirrored, expected);
        // Along columns the same, and depth 0 leaves the map alone.
        let mut column = row.clone();
        erode_raised_sides(&mut column, 1, 3);
        assert_eq!(column, map);
        let mut untouched = row.clone();
        erode_raised_sides(&mut untouched, row.len(), 0);
        assert_eq!(untouched, row);
        // A hole at the border has one side only.
        let mut border = vec![0.0, 0.0, 20.0, 20.0, 20.0];
        erode_raised_sides(&mut border, 5, 2);
        assert_eq!(border, vec![0.0, 0.0, 20.0, 20.0, 20.0]);
    }

    #[test]
    fn the_network_finds_the_median_of_every_order() {
        // Every arrangement of a few value patterns (ties included) against a sort.
        let patterns = [
            [1, 2, 3, 4, 5, 6, 7, 8, 9],
            [3, 3, 1, 1, 9, 9, 5, 5, 5],
            [7, 7, 7, 7, 7, 1, 2, 3, 4],
        ];
        let mut state = 12345u32;
        for pattern in patterns {
            for _ in 0..2000 {
                let mut values = pattern;
                for i in (1..9).rev() {
                    state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
                    values.swap(i, (state >> 8) as usize % (i + 1));
                }
                let mut sorted = values;
                sorted.sort();
                assert_eq!(median_of_nine(values), sorted[4], "{values:?}");
            }
        }
    }

    /// The regions of a flood fill, the definition the union–find must reproduce.
    fn flood_fill_speckles(disparity: &mut [f32], width: usize, min_size: usize, max_diff: f32) {
        let height = disparity.len() / width;
        let mut seen = vec![false; disparity.len()];
        for start in 0..disparity.len() {
            if seen[start] || disparity[start] <= 0.0 {
                continue;
            }
            seen[start] = true;
            let (mut stack, mut region) = (vec![start], Vec::new());
            while let Some(i) = stack.pop() {
                region.push(i);
                let (x, y) = (i % width, i / width);
                let mut neighbours = Vec::new();
                if x > 0 {
                    neighbours.push(i - 1);
                }
                if x + 1 < width {
                    neighbours.push(i + 1);
                }
                if y > 0 {
                    neighbours.push(i - width);
                }
                if y + 1 < height {
                    neighbours.push(i + width);
                }
                for n in neighbours {
                    let other = disparity[n];
                    if !seen[n] && other > 0.0 && (other - disparity[i]).abs() <= max_diff {
                        seen[n] = true;
                        stack.push(n);
                    }
                }
            }
            if region.len() < min_size {
                for i in region {
                    disparity[i] = 0.0;
                }
            }
        }
    }

    #[test]
    fn the_regions_are_those_of_a_flood_fill() {
        let mut state = 777u32;
        let mut next = move || {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (state >> 8) % 1000
        };
        for (width, height) in [(1, 1), (1, 40), (40, 1), (37, 23), (64, 64)] {
            for (min_size, max_diff) in [(2, 0.5), (10, 1.0), (40, 2.0), (200, 1.0)] {
                // Patches of few levels (so regions join and split in U shapes and spirals),
                // holes, and noise.
                let map: Vec<f32> = (0..width * height)
                    .map(|i| {
                        let r = next();
                        if r < 150 {
                            0.0
                        } else if r < 250 {
                            (r % 7) as f32 * 3.0 + 1.0
                        } else {
                            1.0 + ((i % width) / 5 + (i / width) / 4) as f32 % 3.0 * 0.8
                        }
                    })
                    .collect();
                let (mut fast, mut expected) = (map.clone(), map);
                remove_speckles(&mut fast, width, min_size, max_diff);
                flood_fill_speckles(&mut expected, width, min_size, max_diff);
                assert_eq!(fast, expected, "{width}x{height}, {min_size}, {max_diff}");
            }
        }
    }

    #[test]
    fn small_speckles_go_and_large_regions_stay() {
        let width = 20;
        let mut map = vec![5.0f32; width * 20];
        map[3 * width + 3] = 15.0; // a one-pixel speckle
        remove_speckles(&mut map, width, 10, 1.0);
        assert_eq!(map[3 * width + 3], 0.0);
        assert_eq!(map.iter().filter(|&&d| d == 5.0).count(), width * 20 - 1);
    }
}
