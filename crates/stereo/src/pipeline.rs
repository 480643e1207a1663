//! The order of work. Rows go in blocks of [`BLOCK_ROWS`], and each block through three stages:
//! (A) its cost rows and horizontal paths, in parallel over its rows; (B) the vertical and
//! diagonal paths, which need each row's previous one, in parallel over column pieces;
//! (C) the winner-take-all of its rows, in parallel. While block k is in stage B, block k+1 is
//! in A and block k−1 in C, all as tasks of one fork–join per block, so every thread has work.
//!
//! Stage B's pieces: within a row the vertical paths' columns are independent, but a diagonal
//! path's pixel reads its neighbour's column in the row before, so a piece of columns
//! `[a, b)` depends on the pieces beside it one column per row. Rather than join the threads
//! after every row, each piece also computes, privately, the `r` columns beside it that row
//! `r` rows before the block's end depends on (`BLOCK_ROWS − 1` columns in its first row, none
//! in its last), from the block's shared starting row. Those extra columns are exactly what
//! their owner computes, and only the owner adds its columns to the sums and writes the
//! block's last row for the next block. The cost: a few columns per row and piece. Pieces of
//! [`PIECE_COLUMNS`] also keep a piece's path states in the core's cache.
//!
//! With 4 paths (left→right, right→left and the two downward diagonals) one top-down pass does
//! everything, and only the three blocks in flight have volumes, which stay in cache.
//!
//! With 8 paths two lanes of passes run at once and meet in the middle row `m` (see [`run`]):
//! the downward lane's first pass goes through the top half storing its three paths' sums and
//! the costs of every row, while the upward lane's does the same through the bottom half; then
//! each lane goes on through the other half, reads the costs the other stored instead of
//! computing them again, adds the other's stored sums to its own paths and the horizontal pair,
//! and selects. So each thread of two runs one lane, from one end of the image to the other,
//! without waiting on the other but once in the middle, and every row's costs are computed
//! once. The whole-image volumes (u8 costs and u16 sums, three bytes per pixel and disparity)
//! are written once and read once.
//!
//! Which pixels each stage computes, and from which values, depends on the image alone, never
//! on the threads or the pieces, and all sums are integer, so the output is the same whatever
//! the thread count.

use crate::aggregate::{fresh_path_state, PathCost, PathRow, PathRowMut, Penalties, Sums};
use crate::config::Paths;
use crate::cost::cost_row;
use crate::isa::Isa;
use crate::select::{select_row, Selection};
use rayon::prelude::*;

/// Rows per block: enough work per parallel stage, small enough to stay in cache.
pub(crate) const BLOCK_ROWS: usize = 8;

/// Blocks whose cost and sum volumes are in use at once (stages A, B, C).
pub(crate) const RING: usize = 3;

/// Columns a stage-B piece has at least (fewer pieces on narrow images).
const MIN_PIECE_COLUMNS: usize = 48;

/// Columns a stage-B piece has at most: its path states (two rows of `3 × (D + 2)` costs per
/// column) stay in a core's cache.
const PIECE_COLUMNS: usize = 128;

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
    /// Bytes of a census code that carry bits (3 for 5×5, 6 for 7×7).
    pub code_bytes: usize,
    pub max_cost: u8,
    pub penalties: Penalties<'a>,
    pub selection: Selection,
    /// Whether the vertical paths' costs fit bytes ([`PathCost`]).
    pub byte_paths: bool,
}

/// Vertical paths' costs of one row over some columns: `paths × columns × (D + 2)` costs (a
/// sentinel either side of each column's `D`) and `paths × columns` minima.
struct States<T> {
    costs: Vec<T>,
    mins: Vec<T>,
}

impl<T> Default for States<T> {
    fn default() -> Self {
        Self {
            costs: Vec::new(),
            mins: Vec::new(),
        }
    }
}

impl<T: PathCost> States<T> {
    /// Sized for `paths × columns`, every column's sentinels set (the kernels write only the
    /// `D` values between them).
    fn prepare(&mut self, paths: usize, columns: usize, stride: usize) {
        self.costs.resize(paths * columns * stride, T::SENTINEL);
        self.mins.resize(paths * columns, T::SENTINEL);
        for column in self.costs.chunks_exact_mut(stride) {
            column[0] = T::SENTINEL;
            column[stride - 1] = T::SENTINEL;
        }
    }

    /// Path `k`'s costs, the first column being `origin`.
    fn path(&self, k: usize, columns: usize, stride: usize, origin: usize) -> PathRow<'_, T> {
        PathRow {
            origin,
            costs: &self.costs[k * columns * stride..(k + 1) * columns * stride],
            mins: &self.mins[k * columns..(k + 1) * columns],
        }
    }

    /// Every path's costs for writing, the first column being `origin`.
    fn paths_mut(
        &mut self,
        columns: usize,
        stride: usize,
        origin: usize,
    ) -> impl Iterator<Item = PathRowMut<'_, T>> {
        self.costs
            .chunks_mut(columns * stride)
            .zip(self.mins.chunks_mut(columns))
            .map(move |(costs, mins)| PathRowMut {
                origin,
                costs,
                mins,
            })
    }
}

/// One sequence of passes' volumes and path states (two such lanes run at once with 8 paths).
#[derive(Default)]
struct Lane {
    /// Cost rows of the blocks in flight, `RING × BLOCK_ROWS × W × D`.
    costs: Vec<u8>,
    /// Path sums of the blocks in flight, the same shape.
    sums: Vec<u16>,
    /// Which of the path states' `shared` holds the paths' costs in the last row done (`None`:
    /// no row yet).
    current: Option<usize>,
    /// The vertical paths' states, in u16 or in bytes (the type the costs fit).
    wide: PathStates<u16>,
    narrow: PathStates<u8>,
}

/// One lane's vertical path states.
struct PathStates<T> {
    /// The row before the block in stage B and the block's last row, all columns.
    shared: [States<T>; 2],
    /// Each piece's own rows (two, alternating) over its columns and those beside it.
    private: Vec<[States<T>; 2]>,
}

impl<T> Default for PathStates<T> {
    fn default() -> Self {
        Self {
            shared: [States::default(), States::default()],
            private: Vec::new(),
        }
    }
}

/// A lane's path states of one cost type.
trait LaneStates: PathCost {
    fn states(lane: &mut Lane) -> &mut PathStates<Self>;
}

impl LaneStates for u16 {
    fn states(lane: &mut Lane) -> &mut PathStates<u16> {
        &mut lane.wide
    }
}

impl LaneStates for u8 {
    fn states(lane: &mut Lane) -> &mut PathStates<u8> {
        &mut lane.narrow
    }
}

/// The volumes and path states, kept between pairs so a sequence does not fault in fresh pages
/// per frame. Every stage overwrites what it reads later, so stale contents never matter.
#[derive(Default)]
pub(crate) struct Buffers {
    lanes: [Lane; 2],
    /// Eight paths: the three vertical paths' sum of every row that one lane stores for the
    /// other, `H × W × D`.
    partial: Vec<u16>,
    /// Eight paths: every row's costs, computed by the lane that goes through the row first
    /// and read by the other (instead of computing them again).
    costs: Vec<u8>,
    /// The disparity map.
    out: Vec<f32>,
}

/// What one pass does besides its vertical paths.
#[derive(Clone, Copy, PartialEq)]
enum Pass {
    /// Four paths: costs, horizontal pair, the two downward diagonals, selection.
    Only,
    /// Eight paths, a lane's first half: costs and three vertical paths, stored in `partial`.
    Store,
    /// Eight paths, a lane's second half: costs, horizontal pair, three vertical paths plus
    /// the other lane's stored ones, selection.
    Finish,
}

/// The disparity map `[y][x]` of the pair.
///
/// Eight paths run as two lanes at once, which meet in the middle row `m`: the downward lane
/// goes through rows `[0, m)` storing its three paths' sums while the upward lane goes through
/// `[H − 1, m]` storing its own; then each carries on through the other's half, where it adds
/// the other's stored sums to its own and the horizontal pair's and selects. Both lanes do the
/// same work, one after the other on one thread or side by side on two.
pub(crate) fn run<'b>(
    inputs: &Inputs<'_>,
    paths: Paths,
    buffers: &'b mut Buffers,
) -> &'b mut [f32] {
    if inputs.byte_paths {
        run_on::<u8>(inputs, paths, buffers);
    } else {
        run_on::<u16>(inputs, paths, buffers);
    }
    &mut buffers.out
}

/// [`run`] with vertical path costs in `T`.
fn run_on<T: LaneStates>(inputs: &Inputs<'_>, paths: Paths, buffers: &mut Buffers) {
    let (width, height) = (inputs.width, inputs.height);
    let row_len = width * inputs.disparities;
    let Buffers {
        lanes,
        partial,
        costs,
        out,
    } = buffers;
    // Selection writes every pixel, so what the buffer held before does not matter.
    out.resize(width * height, 0.0);
    let [down, up] = lanes;
    down.current = None;
    up.current = None;
    match paths {
        Paths::Four => {
            let all = Span {
                rows: 0..height,
                down: true,
            };
            pass::<T>(inputs, down, None, Some(out), all, Pass::Only, &[-1, 1]);
        }
        Paths::Eight => {
            let middle = height.div_ceil(BLOCK_ROWS) / 2 * BLOCK_ROWS;
            partial.resize(height * row_len, 0);
            costs.resize(height * row_len, 0);
            let (top, bottom) = partial.split_at_mut(middle * row_len);
            let (costs_top, costs_bottom) = costs.split_at_mut(middle * row_len);
            let dxs = [-1, 0, 1];
            rayon::join(
                || {
                    let span = Span {
                        rows: 0..middle,
                        down: true,
                    };
                    let volumes = Volumes {
                        partial: &mut *top,
                        costs: &mut *costs_top,
                    };
                    pass::<T>(inputs, down, Some(volumes), None, span, Pass::Store, &dxs)
                },
                || {
                    let span = Span {
                        rows: middle..height,
                        down: false,
                    };
                    let volumes = Volumes {
                        partial: &mut *bottom,
                        costs: &mut *costs_bottom,
                    };
                    pass::<T>(inputs, up, Some(volumes), None, span, Pass::Store, &dxs)
                },
            );
            let (out_top, out_bottom) = out.split_at_mut(middle * width);
            rayon::join(
                || {
                    let span = Span {
                        rows: middle..height,
                        down: true,
                    };
                    let volumes = Volumes {
                        partial: bottom,
                        costs: costs_bottom,
                    };
                    pass::<T>(
                        inputs,
                        down,
                        Some(volumes),
                        Some(out_bottom),
                        span,
                        Pass::Finish,
                        &dxs,
                    )
                },
                || {
                    let span = Span {
                        rows: 0..middle,
                        down: false,
                    };
                    let volumes = Volumes {
                        partial: top,
                        costs: costs_top,
                    };
                    pass::<T>(
                        inputs,
                        up,
                        Some(volumes),
                        Some(out_top),
                        span,
                        Pass::Finish,
                        &dxs,
                    )
                },
            );
        }
    }
}

/// The whole-image volumes of eight paths, the rows of one pass.
struct Volumes<'a> {
    partial: &'a mut [u16],
    costs: &'a mut [u8],
}

/// The rows one pass goes through (starting at a multiple of [`BLOCK_ROWS`]) and which way.
struct Span {
    rows: std::ops::Range<usize>,
    down: bool,
}

/// Stage B's column pieces: about twice as many as threads (so a thread that finishes early
/// takes another) and at most [`PIECE_COLUMNS`] wide, each at least [`MIN_PIECE_COLUMNS`]
/// wide.
fn piece_ranges(width: usize) -> Vec<std::ops::Range<usize>> {
    let count = (2 * rayon::current_num_threads())
        .min(width / MIN_PIECE_COLUMNS)
        .max(width / PIECE_COLUMNS)
        .max(1);
    (0..count)
        .map(|i| i * width / count..(i + 1) * width / count)
        .collect()
}

/// One pass of `lane` over the blocks of `span`, with vertical paths of the given `dx` (pixel
/// x follows pixel x − dx of the row before in the pass), continuing from the lane's last row.
/// `partial` and `out` hold the span's rows.
#[allow(clippy::too_many_arguments)]
fn pass<T: LaneStates>(
    inputs: &Inputs<'_>,
    lane: &mut Lane,
    mut volumes: Option<Volumes<'_>>,
    mut out: Option<&mut [f32]>,
    span: Span,
    kind: Pass,
    dxs: &[isize],
) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    let stride = disparities + 2;
    let row_len = width * disparities;
    let block_len = BLOCK_ROWS * row_len;
    let start = span.rows.start;
    let span_rows = span.rows.len();
    let blocks = span_rows.div_ceil(BLOCK_ROWS);
    let down = span.down;
    let paths = dxs.len();
    let ranges = piece_ranges(width);
    let ring = blocks.min(RING);
    // Eight paths keep every row's costs in the volume instead of the ring.
    lane.costs.resize(
        if volumes.is_some() {
            0
        } else {
            ring * block_len
        },
        0,
    );
    lane.sums.resize(ring * block_len, 0);
    let states = T::states(lane);
    for shared in states.shared.iter_mut() {
        shared.prepare(paths, width, stride);
    }
    states.private.resize_with(ranges.len(), Default::default);
    for (range, private) in ranges.iter().zip(states.private.iter_mut()) {
        let columns = extended(range, BLOCK_ROWS, width).len();
        for states in private.iter_mut() {
            states.prepare(paths, columns, stride);
        }
    }
    let mut current = lane.current;
    let (mut costs, mut sums) = (
        std::mem::take(&mut lane.costs),
        std::mem::take(&mut lane.sums),
    );
    let PathStates { shared, private } = T::states(lane);
    let volumes_present = volumes.is_some();
    let block_of = |position: usize| {
        if down {
            position
        } else {
            blocks - 1 - position
        }
    };
    let block_rows = |block: usize| BLOCK_ROWS.min(span_rows - block * BLOCK_ROWS);
    // Step s: the block at position s of the pass in stage A, s − 1 in B, s − 2 in C; a block
    // at position p uses ring slot p mod RING.
    for step in 0..blocks + 2 {
        let at = |offset: usize| step.checked_sub(offset).filter(|&p| p < blocks);
        let (a, b, c) = (at(0), at(1), at(2));
        let (partial, stored_costs) = match volumes.as_mut() {
            Some(v) => (Some(&mut *v.partial), Some(&mut *v.costs)),
            None => (None, None),
        };
        // A block's costs: its ring slot, or its rows of the volume (by block, not position).
        let mut cost_slots: Vec<Option<&mut [u8]>> = match stored_costs {
            Some(volume) => volume.chunks_mut(block_len).map(Some).collect(),
            None => costs.chunks_mut(block_len).map(Some).collect(),
        };
        let in_volume = volumes_present;
        let mut sum_slots: Vec<Option<&mut [u16]>> = sums.chunks_mut(block_len).map(Some).collect();
        let mut take_costs = |p: Option<usize>| {
            p.and_then(|p| {
                let slot = if in_volume { block_of(p) } else { p % RING };
                cost_slots[slot].take()
            })
        };
        let (costs_a, costs_b) = (take_costs(a), take_costs(b));
        let mut take_sums = |p: Option<usize>| p.and_then(|p| sum_slots[p % RING].take());
        let (sums_a, sums_b, sums_c) = (take_sums(a), take_sums(b), take_sums(c));
        // Stage B reads the lane's last row and writes the other buffer.
        let written = 1 - current.unwrap_or(1);
        let (shared_before, shared_after) = {
            let (first, second) = shared.split_at_mut(1);
            let (first, second) = (&mut first[0], &mut second[0]);
            match current {
                Some(0) => (Some(&*first), second),
                Some(_) => (Some(&*second), first),
                None => (None, first),
            }
        };
        let out = out.as_deref_mut();
        rayon::join(
            || {
                if let (Some(p), Some(costs), Some(sums)) = (b, costs_b, sums_b) {
                    let block = block_of(p);
                    let rows = block_rows(block);
                    let stored_rows =
                        partial.map(|stored| &mut stored[block * block_len..][..rows * row_len]);
                    let job = Vertical {
                        inputs,
                        dxs,
                        first_row: start + block * BLOCK_ROWS,
                        rows,
                        down,
                        costs: &costs[..rows * row_len],
                        before: shared_before,
                    };
                    let sums = &mut sums[..rows * row_len];
                    let target = match kind {
                        Pass::Only => Target::Add(sums),
                        Pass::Store => Target::Assign(stored_rows.expect("eight paths store")),
                        Pass::Finish => {
                            Target::AddBase(sums, stored_rows.expect("eight paths store"))
                        }
                    };
                    job.run(&ranges, private, shared_after, target);
                }
            },
            || {
                rayon::join(
                    || {
                        if let (Some(p), Some(costs), Some(sums)) = (a, costs_a, sums_a) {
                            let block = block_of(p);
                            let rows = block_rows(block);
                            stage_costs_and_rows::<T>(
                                inputs,
                                start + block * BLOCK_ROWS,
                                &mut costs[..rows * row_len],
                                kind != Pass::Finish,
                                (kind != Pass::Store).then_some(&mut sums[..rows * row_len]),
                            );
                        }
                    },
                    || {
                        if let (Some(p), Some(sums), Some(out)) = (c, sums_c, out) {
                            let block = block_of(p);
                            let rows = block_rows(block);
                            let first = block * BLOCK_ROWS * width;
                            stage_select(
                                inputs,
                                &sums[..rows * row_len],
                                &mut out[first..first + rows * width],
                            );
                        }
                    },
                )
            },
        );
        if b.is_some() {
            current = Some(written);
        }
    }
    lane.costs = costs;
    lane.sums = sums;
    lane.current = current;
}

/// The columns a piece computes in its block's first row: its own and `rows − 1` either side.
fn extended(range: &std::ops::Range<usize>, rows: usize, width: usize) -> std::ops::Range<usize> {
    range.start.saturating_sub(rows - 1)..(range.end + rows - 1).min(width)
}

/// Where stage B puts its path sums.
enum Target<'a> {
    /// Added to the block's sums.
    Add(&'a mut [u16]),
    /// Stored (the first of two passes).
    Assign(&'a mut [u16]),
    /// Added to the block's sums with the stored ones.
    AddBase(&'a mut [u16], &'a mut [u16]),
}

/// Each row of `volume` split at the pieces' edges: `[t][j]` is row j's columns of piece t.
fn split_rows<'v>(
    volume: &'v mut [u16],
    ranges: &[std::ops::Range<usize>],
    row_len: usize,
    disparities: usize,
) -> Vec<Vec<&'v mut [u16]>> {
    let mut pieces: Vec<Vec<&mut [u16]>> = ranges.iter().map(|_| Vec::new()).collect();
    for row in volume.chunks_mut(row_len) {
        let mut rest = row;
        for (range, piece) in ranges.iter().zip(&mut pieces) {
            let (head, tail) = rest.split_at_mut(range.len() * disparities);
            piece.push(head);
            rest = tail;
        }
    }
    pieces
}

/// Stage B of one block.
struct Vertical<'a, 'i, T> {
    inputs: &'a Inputs<'i>,
    dxs: &'a [isize],
    first_row: usize,
    rows: usize,
    down: bool,
    /// The block's cost rows (in image order).
    costs: &'a [u8],
    /// The paths' costs in the row before the block (`None`: the pass's first block).
    before: Option<&'a States<T>>,
}

impl<T: PathCost> Vertical<'_, '_, T> {
    /// The block's pieces in parallel; `after` receives the paths' costs in its last row.
    fn run(
        self,
        ranges: &[std::ops::Range<usize>],
        private: &mut [[States<T>; 2]],
        after: &mut States<T>,
        target: Target<'_>,
    ) {
        let (width, disparities) = (self.inputs.width, self.inputs.disparities);
        let row_len = width * disparities;
        let rows = self.rows;
        // Each row's slice of the sums split at the pieces' edges: pieces[t][j] is row j's
        // columns of piece t (rows in image order).
        let split_rows = |volume| split_rows(volume, ranges, row_len, disparities);
        let (sums, bases, mode) = match target {
            Target::Add(sums) => (split_rows(sums), None, Mode::Add),
            Target::Assign(sums) => (split_rows(sums), None, Mode::Assign),
            Target::AddBase(sums, bases) => {
                (split_rows(sums), Some(split_rows(bases)), Mode::AddBase)
            }
        };
        let mut bases = bases.map(|b| b.into_iter().map(Some).collect::<Vec<_>>());
        // The last row's states, split at the pieces' edges, per path.
        let stride = disparities + 2;
        let mut last: Vec<Vec<PathRowMut<'_, T>>> = ranges.iter().map(|_| Vec::new()).collect();
        for path in after.paths_mut(width, stride, 0) {
            let (mut costs, mut mins) = (path.costs, path.mins);
            for (range, piece) in ranges.iter().zip(&mut last) {
                let (head_costs, tail_costs) = costs.split_at_mut(range.len() * stride);
                let (head_mins, tail_mins) = mins.split_at_mut(range.len());
                piece.push(PathRowMut {
                    origin: range.start,
                    costs: head_costs,
                    mins: head_mins,
                });
                costs = tail_costs;
                mins = tail_mins;
            }
        }
        let mut jobs = Vec::with_capacity(ranges.len());
        for (t, (((range, private), sums), after)) in ranges
            .iter()
            .zip(private.iter_mut())
            .zip(sums)
            .zip(last)
            .enumerate()
        {
            let bases = bases.as_mut().and_then(|b| b[t].take());
            jobs.push((range.clone(), private, sums, bases, after));
        }
        let job = &self;
        jobs.into_par_iter()
            .for_each(|(range, private, sums, bases, after)| {
                job.piece(range, private, sums, bases, mode, after, rows);
            });
    }

    /// One piece's columns `range` over the block's rows.
    #[allow(clippy::too_many_arguments)]
    fn piece(
        &self,
        range: std::ops::Range<usize>,
        private: &mut [States<T>; 2],
        mut sums: Vec<&mut [u16]>,
        mut bases: Option<Vec<&mut [u16]>>,
        mode: Mode,
        mut after: Vec<PathRowMut<'_, T>>,
        rows: usize,
    ) {
        let inputs = self.inputs;
        let (width, disparities) = (inputs.width, inputs.disparities);
        let stride = disparities + 2;
        let row_len = width * disparities;
        let paths = self.dxs.len();
        let fresh = fresh_path_state::<T>(disparities);
        let own = extended(&range, BLOCK_ROWS, width);
        let columns = own.len();
        let (even, odd) = private.split_at_mut(1);
        let (even, odd) = (&mut even[0], &mut odd[0]);
        for step in 0..rows {
            let offset = if self.down { step } else { rows - 1 - step };
            let y = self.first_row + offset;
            let halo = rows - 1 - step;
            let span = range.start.saturating_sub(halo)..(range.end + halo).min(width);
            let intensity = &inputs.intensity[y * width..(y + 1) * width];
            let before_y = if self.down { y.wrapping_sub(1) } else { y + 1 };
            let (read, write) = if step % 2 == 0 {
                (&*odd, &mut *even)
            } else {
                (&*even, &mut *odd)
            };
            let before_rows: Vec<PathRow<'_, T>> = match (step, self.before) {
                (0, Some(shared)) => (0..paths)
                    .map(|k| shared.path(k, width, stride, 0))
                    .collect(),
                (0, None) => Vec::new(),
                _ => (0..paths)
                    .map(|k| read.path(k, columns, stride, own.start))
                    .collect(),
            };
            let before = (!before_rows.is_empty()).then(|| {
                (
                    &inputs.intensity[before_y * width..(before_y + 1) * width],
                    before_rows.as_slice(),
                )
            });
            let mut next: Vec<PathRowMut<'_, T>> = if step + 1 == rows {
                after
                    .iter_mut()
                    .map(|p| PathRowMut {
                        origin: p.origin,
                        costs: &mut *p.costs,
                        mins: &mut *p.mins,
                    })
                    .collect()
            } else {
                write.paths_mut(columns, stride, own.start).collect()
            };
            let cost_row = &self.costs[offset * row_len..(offset + 1) * row_len];
            let cells = |span: &std::ops::Range<usize>| {
                &cost_row[span.start * disparities..span.end * disparities]
            };
            let call =
                |span: std::ops::Range<usize>, next: &mut [PathRowMut<'_, T>], sums: Sums<'_>| {
                    T::vertical_span(
                        inputs.isa,
                        cells(&span),
                        intensity,
                        before,
                        self.dxs,
                        span,
                        disparities,
                        inputs.penalties,
                        next,
                        sums,
                        &fresh,
                    );
                };
            call(span.start..range.start, &mut next, Sums::Skip);
            let sum = &mut *sums[offset];
            let owned = match mode {
                Mode::Add => Sums::Add(sum),
                Mode::Assign => Sums::Assign(sum),
                Mode::AddBase => Sums::AddBase(
                    sum,
                    bases.as_mut().map(|b| &*b[offset]).expect("stored sums"),
                ),
            };
            call(range.clone(), &mut next, owned);
            call(range.end..span.end, &mut next, Sums::Skip);
        }
    }
}

#[derive(Clone, Copy)]
enum Mode {
    Add,
    Assign,
    AddBase,
}

/// Stage A: (with `compute`) cost rows and (with `sums`) both horizontal paths, per row in
/// parallel.
fn stage_costs_and_rows<T: PathCost>(
    inputs: &Inputs<'_>,
    first_row: usize,
    costs: &mut [u8],
    compute: bool,
    sums: Option<&mut [u16]>,
) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    let row_len = width * disparities;
    let stride = disparities + 2;
    let fresh = fresh_path_state::<T>(disparities);
    let work = |offset: usize,
                costs: &mut [u8],
                sums: Option<&mut [u16]>,
                scratch: &mut (Vec<T>, Vec<u8>)| {
        let y = first_row + offset;
        let row = y * width..(y + 1) * width;
        let (state, planes) = scratch;
        if compute {
            cost_row(
                inputs.isa,
                &inputs.left_census[row.clone()],
                &inputs.right_census[row.clone()],
                disparities,
                inputs.code_bytes,
                inputs.max_cost,
                costs,
                planes,
            );
        }
        if let Some(sums) = sums {
            T::horizontal_row(
                inputs.isa,
                costs,
                &inputs.intensity[row],
                disparities,
                inputs.penalties,
                sums,
                state,
            );
        }
    };
    let init = || {
        let mut state = vec![T::SENTINEL; 3 * stride];
        state[2 * stride..].copy_from_slice(&fresh);
        (state, vec![0u8; inputs.code_bytes * width])
    };
    match sums {
        Some(sums) => costs
            .par_chunks_mut(row_len)
            .zip(sums.par_chunks_mut(row_len))
            .enumerate()
            .for_each_init(init, |scratch, (offset, (costs, sums))| {
                work(offset, costs, Some(sums), scratch)
            }),
        None => costs
            .par_chunks_mut(row_len)
            .enumerate()
            .for_each_init(init, |scratch, (offset, costs)| {
                work(offset, costs, None, scratch)
            }),
    }
}

/// Stage C: winner-take-all and the checks, per row in parallel.
fn stage_select(inputs: &Inputs<'_>, sums: &[u16], out: &mut [f32]) {
    let (width, disparities) = (inputs.width, inputs.disparities);
    out.par_chunks_mut(width)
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
