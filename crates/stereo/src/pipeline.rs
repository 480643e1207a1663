//! The order of work: rows in blocks, each block going through three stages — (A) its cost rows
//! and horizontal paths, in parallel over its rows; (B) the vertical and diagonal paths, row
//! after row, since each row needs the previous one; (C) the winner-take-all of its rows, in
//! parallel. While block k is in stage B, block k+1 is in A and block k−1 in C, so the one
//! sequential stage overlaps the parallel ones.
//!
//! With 4 paths (left→right, right→left and the two downward diagonals) one top-down pass does
//! everything, and only the three blocks in flight have volumes, which stay in cache. With 8
//! paths the top-down pass adds the three downward paths and keeps every block's volumes, and a
//! bottom-up pass adds the three upward ones and then selects.
//!
//! Which pixels each stage computes depends on the image alone, never on the threads, and all
//! sums are integer, so the output is the same whatever the thread count.

use crate::aggregate::{fresh_state, horizontal_row, vertical_row, Penalties, SENTINEL};
use crate::config::Paths;
use crate::cost::cost_row;
use crate::isa::Isa;
use crate::select::{select_row, Selection};
use rayon::prelude::*;

/// Rows per block: enough work per parallel stage, small enough to stay in cache.
pub(crate) const BLOCK_ROWS: usize = 4;

/// The inputs every stage reads.
pub(crate) struct Inputs<'a> {
    pub isa: Isa,
    pub left_census: &'a [u64],
    pub right_census: &'a [u64],
    /// Left gray levels (for the adaptive P2).
    pub intensity: &'a [u8],
    pub width: usize,
    pub height: usize,
    pub disparities: usize,
    pub max_cost: u8,
    pub penalties: Penalties<'a>,
    pub selection: Selection,
}

/// The cost and sum volumes of one block's rows (`BLOCK_ROWS` rows, the last block's
/// prefix used).
struct Storage<'a> {
    costs: &'a mut [u8],
    sums: &'a mut [u16],
}

/// One block of rows: where it starts, its volumes while it has them, its output rows.
struct Block<'a> {
    first_row: usize,
    storage: Option<Storage<'a>>,
    out: &'a mut [f32],
}

impl Block<'_> {
    fn rows(&self, width: usize) -> usize {
        self.out.len() / width
    }

    /// The used part of the volumes.
    fn volumes(&mut self, row_len: usize, rows: usize) -> (&mut [u8], &mut [u16]) {
        let storage = self
            .storage
            .as_mut()
            .expect("a block in a stage has its volumes");
        (
            &mut storage.costs[..rows * row_len],
            &mut storage.sums[..rows * row_len],
        )
    }
}

/// The state a vertical or diagonal path carries from row to row.
struct VerticalPath {
    dx: isize,
    costs: Vec<u16>,
    mins: Vec<u16>,
    next_costs: Vec<u16>,
    next_mins: Vec<u16>,
    started: bool,
}

impl VerticalPath {
    fn new(dx: isize, width: usize, disparities: usize) -> Self {
        let costs = vec![SENTINEL; width * (disparities + 2)];
        Self {
            dx,
            next_costs: costs.clone(),
            costs,
            mins: vec![0; width],
            next_mins: vec![0; width],
            started: false,
        }
    }
}

/// The volumes, kept between pairs so a sequence does not fault in fresh pages per frame.
/// Every stage overwrites what it reads later, so stale contents never matter.
#[derive(Default)]
pub(crate) struct Buffers {
    costs: Vec<u8>,
    sums: Vec<u16>,
}

/// Blocks whose volumes are in use at once in a single pass (stages A, B, C).
pub(crate) const RING: usize = 3;

/// The disparity map `[y][x]` of the pair.
pub(crate) fn run(inputs: &Inputs<'_>, paths: Paths, buffers: &mut Buffers) -> Vec<f32> {
    let (width, height, disparities) = (inputs.width, inputs.height, inputs.disparities);
    let row_len = width * disparities;
    let block_len = BLOCK_ROWS * row_len;
    let blocks_count = height.div_ceil(BLOCK_ROWS);
    // One pass keeps only the three blocks in flight (in cache); two passes keep everything.
    let stored_blocks = match paths {
        Paths::Four => blocks_count.min(RING),
        Paths::Eight => blocks_count,
    };
    buffers.costs.resize(stored_blocks * block_len, 0);
    buffers.sums.resize(stored_blocks * block_len, 0);
    let mut out = vec![0f32; width * height];
    let mut free: Vec<Storage<'_>> = buffers
        .costs
        .chunks_mut(block_len)
        .zip(buffers.sums.chunks_mut(block_len))
        .map(|(costs, sums)| Storage { costs, sums })
        .collect();
    let mut blocks: Vec<Option<Block<'_>>> = out
        .chunks_mut(BLOCK_ROWS * width)
        .enumerate()
        .map(|(index, out)| {
            Some(Block {
                first_row: index * BLOCK_ROWS,
                storage: None,
                out,
            })
        })
        .collect();
    match paths {
        Paths::Four => {
            pass(
                inputs,
                &mut blocks,
                &mut free,
                true,
                &FOUR_PATHS,
                Ends::Select,
            );
        }
        Paths::Eight => {
            // The first pass gives every block a volume of its own, which it keeps.
            pass(
                inputs,
                &mut blocks,
                &mut free,
                true,
                &[-1, 0, 1],
                Ends::Keep,
            );
            pass(
                inputs,
                &mut blocks,
                &mut free,
                false,
                &[-1, 0, 1],
                Ends::Select,
            );
        }
    }
    drop(blocks);
    out
}

/// The vertical paths of the single-pass mode, as `dx` (pixel x follows pixel x − dx of the
/// row above): the two downward diagonals, which with the horizontal pair make four.
const FOUR_PATHS: [isize; 2] = [-1, 1];

/// What the last stage of a pass does.
#[derive(Clone, Copy, PartialEq)]
enum Ends {
    /// Leaves the sums for the next pass.
    Keep,
    /// Selects the disparities and frees the block's volume.
    Select,
}

/// One pass over the blocks, top-down (`down`) or bottom-up, with vertical paths of the given
/// `dx`. A block without a volume gets one from `free` (and its cost rows and horizontal paths
/// in stage A); `Ends::Select` returns it there.
fn pass<'a>(
    inputs: &Inputs<'_>,
    blocks: &mut [Option<Block<'a>>],
    free: &mut Vec<Storage<'a>>,
    down: bool,
    dxs: &[isize],
    ends: Ends,
) {
    let mut vertical: Vec<VerticalPath> = dxs
        .iter()
        .map(|&dx| VerticalPath::new(dx, inputs.width, inputs.disparities))
        .collect();
    let count = blocks.len();
    let order: Vec<usize> = if down {
        (0..count).collect()
    } else {
        (0..count).rev().collect()
    };
    // Step i: block order[i] in stage A, order[i − 1] in B, order[i − 2] in C.
    for step in 0..count + 2 {
        let at = |offset: usize| step.checked_sub(offset).and_then(|i| order.get(i).copied());
        let (a, b, c) = (at(0), at(1), at(2));
        let mut take = |index: Option<usize>| index.and_then(|i| blocks[i].take());
        let (mut block_a, mut block_b, mut block_c) = (take(a), take(b), take(c));
        let mut fresh_a = false;
        if let Some(block) = block_a.as_mut() {
            if block.storage.is_none() {
                block.storage = free.pop();
                fresh_a = true;
            }
        }
        rayon::join(
            || {
                if let Some(block) = block_b.as_mut() {
                    stage_vertical(inputs, block, down, &mut vertical);
                }
            },
            || {
                rayon::join(
                    || {
                        if let (Some(block), true) = (block_a.as_mut(), fresh_a) {
                            stage_costs_and_rows(inputs, block);
                        }
                    },
                    || {
                        if let (Some(block), Ends::Select) = (block_c.as_mut(), ends) {
                            stage_select(inputs, block);
                        }
                    },
                )
            },
        );
        if let (Some(block), Ends::Select) = (block_c.as_mut(), ends) {
            free.extend(block.storage.take());
        }
        for (index, block) in [(a, block_a), (b, block_b), (c, block_c)] {
            if let (Some(i), Some(block)) = (index, block) {
                blocks[i] = Some(block);
            }
        }
    }
}

/// Stage A: cost rows and both horizontal paths, per row in parallel.
fn stage_costs_and_rows(inputs: &Inputs<'_>, block: &mut Block<'_>) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    let row_len = width * disparities;
    let fresh = fresh_state(disparities);
    let stride = disparities + 2;
    let first_row = block.first_row;
    let rows = block.rows(width);
    let (costs, sums) = block.volumes(row_len, rows);
    costs
        .par_chunks_mut(row_len)
        .zip(sums.par_chunks_mut(row_len))
        .enumerate()
        .for_each_init(
            || {
                let mut scratch = vec![0u16; 3 * stride];
                scratch[2 * stride..].copy_from_slice(&fresh);
                (scratch, vec![0u64; width])
            },
            |(scratch, reversed), (offset, (costs, sums))| {
                let y = first_row + offset;
                let row = y * width..(y + 1) * width;
                cost_row(
                    inputs.isa,
                    &inputs.left_census[row.clone()],
                    &inputs.right_census[row.clone()],
                    disparities,
                    inputs.max_cost,
                    costs,
                    reversed,
                );
                horizontal_row(
                    inputs.isa,
                    costs,
                    &inputs.intensity[row],
                    disparities,
                    inputs.penalties,
                    sums,
                    scratch,
                );
            },
        );
}

/// Stage B: every vertical or diagonal path, row after row in the pass's direction.
fn stage_vertical(
    inputs: &Inputs<'_>,
    block: &mut Block<'_>,
    down: bool,
    vertical: &mut [VerticalPath],
) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    let row_len = width * disparities;
    let fresh = fresh_state(disparities);
    let first_row = block.first_row;
    let rows = block.rows(width);
    let (all_costs, all_sums) = block.volumes(row_len, rows);
    for step in 0..rows {
        let offset = if down { step } else { rows - 1 - step };
        let y = first_row + offset;
        let costs = &all_costs[offset * row_len..(offset + 1) * row_len];
        let sums = &mut all_sums[offset * row_len..(offset + 1) * row_len];
        let intensity = &inputs.intensity[y * width..(y + 1) * width];
        let before_y = if down { y.wrapping_sub(1) } else { y + 1 };
        for path in vertical.iter_mut() {
            let before = path.started.then(|| {
                (
                    &inputs.intensity[before_y * width..(before_y + 1) * width],
                    path.costs.as_slice(),
                    path.mins.as_slice(),
                )
            });
            vertical_row(
                inputs.isa,
                costs,
                intensity,
                before,
                path.dx,
                disparities,
                inputs.penalties,
                (&mut path.next_costs, &mut path.next_mins),
                sums,
                &fresh,
            );
            std::mem::swap(&mut path.costs, &mut path.next_costs);
            std::mem::swap(&mut path.mins, &mut path.next_mins);
            path.started = true;
        }
    }
}

/// Stage C: winner-take-all and the checks, per row in parallel.
fn stage_select(inputs: &Inputs<'_>, block: &mut Block<'_>) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    let rows = block.rows(width);
    let sums = &block
        .storage
        .as_ref()
        .expect("a block in a stage has its volumes")
        .sums[..rows * width * disparities];
    block
        .out
        .par_chunks_mut(width)
        .zip(sums.par_chunks(width * disparities))
        .for_each_init(
            || (vec![0u32; width], vec![0u16; width]),
            |(right_best, left_winner), (out, sums)| {
                select_row(
                    inputs.isa,
                    sums,
                    inputs.selection,
                    out,
                    right_best,
                    left_winner,
                )
            },
        );
}
