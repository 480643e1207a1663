//! Clean-up of a disparity map (0 = invalid): speckle removal — connected regions of similar
//! disparity too small to be real surfaces are mismatches, so they are invalidated — and a
//! median over each valid pixel's valid neighbours, which removes isolated outliers without
//! growing into the holes.

use rayon::prelude::*;

/// Invalidates 4-connected regions (neighbours within `max_diff` px) of fewer than `min_size`
/// valid pixels. One flood fill over the image with one reused stack.
pub fn remove_speckles(disparity: &mut [f32], width: usize, min_size: usize, max_diff: f32) {
    if min_size == 0 || width == 0 {
        return;
    }
    let height = disparity.len() / width;
    // 0: not visited; otherwise the region's label.
    let mut label = vec![0u32; disparity.len()];
    let mut stack: Vec<usize> = Vec::new();
    let mut region: Vec<usize> = Vec::new();
    let mut next_label = 1u32;
    for start in 0..disparity.len() {
        if label[start] != 0 || disparity[start] <= 0.0 {
            continue;
        }
        label[start] = next_label;
        stack.push(start);
        region.clear();
        while let Some(index) = stack.pop() {
            region.push(index);
            let (x, y) = (index % width, index / width);
            let value = disparity[index];
            let mut visit = |neighbour: usize| {
                let other = disparity[neighbour];
                if label[neighbour] == 0 && other > 0.0 && (other - value).abs() <= max_diff {
                    label[neighbour] = next_label;
                    stack.push(neighbour);
                }
            };
            if x > 0 {
                visit(index - 1);
            }
            if x + 1 < width {
                visit(index + 1);
            }
            if y > 0 {
                visit(index - width);
            }
            if y + 1 < height {
                visit(index + width);
            }
        }
        if region.len() < min_size {
            for &index in &region {
                disparity[index] = 0.0;
            }
        }
        next_label += 1;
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
