//! The weight and bias gradients of a convolution, for training on the CPU.
//!
//! `dW[o][c][ky][kx] = Σ_{n,y,x} dY[n][o][y][x] · X̃[n][c][y+ky][x+kx]` (X̃ the padded input) and
//! `db[o] = Σ dY[n][o]`: a matrix product `dY · im2col(X̃)ᵀ` whose inner dimension is every output
//! position of the batch. No im2col is built. As in the forward kernel, the padded input is
//! staged with rows `W + 2p` wide and the output gradient on the same grid (zeros in the `k − 1`
//! columns past each row and in the rows below), so that every kernel tap is one constant offset
//! into the staged input and each `dW` element is a dot product of two flat runs. A *unit* of
//! that inner dimension is a band of rows of one image or, for small images, several whole
//! images side by side: a run of a few thousand positions. A tile holds `B` output channels ×
//! `T` taps of dot products in registers; the tiles of one input channel's taps run over every
//! output channel of the task while that channel's run is hot.
//!
//! The work is split by output and input channels, not by positions: each task owns some rows
//! and columns of `dW`, and sums every unit of the batch into them in order. Each dot product
//! keeps [`LANES`] partial sums, lane `l` taking the positions `≡ l (mod LANES)` of a unit in
//! increasing order with one fused multiply-add each, added at the unit's end by a fixed tree.
//! None of that depends on the tile shape, the vector width or the thread count, so AVX2,
//! AVX-512 and the portable code give the same bits, and so do 1, 2 or 4 threads.

use std::ops::Range;

use rayon::prelude::*;

use super::stage::{stage_rows, Border};
use super::{ConvError, ConvShape, Isa};

/// Partial sums per dot product (a multiple of every vector width used: 8 and 16).
pub const LANES: usize = 16;

/// Flat positions a unit should hold: enough that the lane sums at its end are a small cost,
/// few enough that a task's output-gradient rows of a unit stay in a core's L2.
const UNIT_POSITIONS: usize = 4096;

/// The most output channels a task holds (its rows of the output gradient, L2-resident).
const TASK_CHANNELS_OUT: usize = 16;

/// Tasks to make at least, so that a few threads share the work whatever the layer's shape.
const MIN_TASKS: usize = 8;

/// The gradients of a convolution's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ParameterGradients {
    /// `[out][in][k][k]`.
    pub weight: Vec<f32>,
    /// `[out]`.
    pub bias: Vec<f32>,
}

/// `dW` and `db` of the convolution `shape` at `input` (`[batch, in, height, width]`) for the
/// output gradient `grad_output` (`[batch, out, height', width']`), on the best code this CPU runs.
pub fn parameter_gradients(
    shape: &ConvShape,
    input: &[f32],
    grad_output: &[f32],
) -> Result<ParameterGradients, ConvError> {
    parameter_gradients_with(Isa::detect(), shape, input, grad_output)
}

/// [`parameter_gradients`] on a chosen instruction set; one the CPU lacks falls back to the best
/// it has. The result is the same bits whichever runs.
pub fn parameter_gradients_with(
    isa: Isa,
    shape: &ConvShape,
    input: &[f32],
    grad_output: &[f32],
) -> Result<ParameterGradients, ConvError> {
    let (_, weight_len, output_len) = shape.lengths();
    shape.check(input.len(), weight_len, None)?;
    if grad_output.len() != output_len {
        return Err(ConvError::Length {
            what: "the output gradient",
            got: grad_output.len(),
            expected: output_len,
        });
    }
    let isa = if isa.is_available() {
        isa
    } else {
        Isa::detect()
    };
    let plan = Plan::new(shape);
    let tasks = plan.tasks(shape);
    let k = shape.kernel;
    let mut sums: Vec<(Vec<f32>, Vec<f32>)> = tasks
        .iter()
        .map(|task| {
            let columns = task.channels_in.len() * k * k;
            (
                vec![0.0f32; task.channels_out.len() * columns],
                vec![0.0f32; task.channels_out.len()],
            )
        })
        .collect();
    // Unit after unit, in the order every dW element sums them: the unit's padded input is
    // staged once for all channels (the tasks split the output channels too, and each used to
    // stage its own copy: 12 copies of 3 MB for Θ's 576-channel layer at batch 4, 128²), then
    // the tasks run in parallel on it, each staging only its rows of the output gradient.
    let mut staged_input = Vec::new();
    for unit in plan.units(shape) {
        let channel_stride = stage_input(shape, unit, input, &mut staged_input);
        let staged_input = &staged_input[..];
        sums.par_iter_mut().zip(&tasks).for_each_init(
            TaskScratch::default,
            |scratch, ((weight, bias), task)| {
                let channels = task.channels_in.clone();
                let input =
                    &staged_input[channels.start * channel_stride..channels.end * channel_stride];
                scratch.stage_grad(isa, shape, task, unit, grad_output);
                scratch.add_unit(isa, shape, task, unit, input, (weight, bias));
            },
        );
    }
    let taps = shape.kernel * shape.kernel;
    let columns = shape.channels_in * taps;
    let mut weight = vec![0.0f32; shape.channels_out * columns];
    let mut bias = vec![0.0f32; shape.channels_out];
    for (task, (task_weight, task_bias)) in tasks.iter().zip(&sums) {
        let task_columns = task.channels_in.len() * taps;
        for (o, row) in task
            .channels_out
            .clone()
            .zip(task_weight.chunks_exact(task_columns))
        {
            let first = o * columns + task.channels_in.start * taps;
            weight[first..first + task_columns].copy_from_slice(row);
        }
        if task.channels_in.start == 0 {
            bias[task.channels_out.clone()].copy_from_slice(task_bias);
        }
    }
    Ok(ParameterGradients { weight, bias })
}

/// How the batch is cut into units and the channels into tasks.
#[derive(Debug, Clone)]
struct Plan {
    /// Output rows per unit (all of them when units hold whole images).
    rows: usize,
    /// Bands per image.
    bands: usize,
    /// Images per unit (1 when units are bands).
    images: usize,
    /// Output channels per task.
    channels_out: usize,
    /// Input channels per task.
    channels_in: usize,
}

/// One task: the `dW` rows of `channels_out` and columns of `channels_in` (and `db` of
/// `channels_out` for the tasks whose `channels_in` starts at 0).
#[derive(Debug, Clone)]
struct Task {
    channels_out: Range<usize>,
    channels_in: Range<usize>,
}

/// Images `first_image ..+ images`, output rows `first_row ..+ rows` of each.
#[derive(Debug, Clone, Copy)]
struct Unit {
    first_image: usize,
    images: usize,
    first_row: usize,
    rows: usize,
}

impl Plan {
    fn new(shape: &ConvShape) -> Self {
        let [out_height, _] = shape.output_size();
        let (_, padded_width) = shape.padded();
        let image_positions = (out_height + shape.kernel - 1) * padded_width;
        let (rows, images) = if image_positions >= UNIT_POSITIONS {
            ((UNIT_POSITIONS / padded_width).clamp(1, out_height), 1)
        } else {
            (
                out_height,
                (UNIT_POSITIONS / image_positions).clamp(1, shape.batch),
            )
        };
        let bands = out_height.div_ceil(rows);
        let out_groups = shape.channels_out.div_ceil(TASK_CHANNELS_OUT);
        let in_groups = MIN_TASKS.div_ceil(out_groups).clamp(1, shape.channels_in);
        Self {
            rows: out_height.div_ceil(bands),
            bands,
            images,
            channels_out: shape.channels_out.div_ceil(out_groups),
            channels_in: shape.channels_in.div_ceil(in_groups),
        }
    }

    fn tasks(&self, shape: &ConvShape) -> Vec<Task> {
        let groups = |total: usize, size: usize| {
            (0..total)
                .step_by(size)
                .map(move |start| start..(start + size).min(total))
        };
        groups(shape.channels_out, self.channels_out)
            .flat_map(|outs| {
                groups(shape.channels_in, self.channels_in).map(move |ins| Task {
                    channels_out: outs.clone(),
                    channels_in: ins,
                })
            })
            .collect()
    }

    /// The units of the batch, in the order every task sums them.
    fn units(&self, shape: &ConvShape) -> impl Iterator<Item = Unit> + '_ {
        let [out_height, _] = shape.output_size();
        let batch = shape.batch;
        (0..batch)
            .step_by(self.images)
            .flat_map(move |first_image| {
                (0..self.bands).map(move |band| {
                    let first_row = band * self.rows;
                    Unit {
                        first_image,
                        images: self.images.min(batch - first_image),
                        first_row,
                        rows: self.rows.min(out_height - first_row),
                    }
                })
            })
    }
}

/// The padded input of `unit` for every input channel, into `staged` (`[in][images × staged
/// rows · padded width + slack]`, the slack zeros); returns the distance between channels.
/// Channels are staged in parallel, each the same way whatever the thread.
fn stage_input(shape: &ConvShape, unit: Unit, input: &[f32], staged: &mut Vec<f32>) -> usize {
    let k = shape.kernel;
    let (_, padded_width) = shape.padded();
    let image_stride = (unit.rows + k - 1) * padded_width;
    let channel_stride = unit.images * image_stride + LANES + k;
    staged.clear();
    staged.resize(shape.channels_in * channel_stride, 0.0);
    staged
        .par_chunks_mut(channel_stride)
        .enumerate()
        .for_each(|(c, staged)| {
            stage_channel(
                shape,
                unit,
                input,
                c,
                &mut staged[..unit.images * image_stride],
            )
        });
    channel_stride
}

/// Channel `c` of every image of `unit` into `rows`, one image's staged rows after another.
fn stage_channel(shape: &ConvShape, unit: Unit, input: &[f32], c: usize, rows: &mut [f32]) {
    let border = Border::new(shape.padding, shape.height, shape.width);
    let plane_in = shape.height * shape.width;
    let image_stride = rows.len() / unit.images;
    for (i, image_rows) in rows.chunks_exact_mut(image_stride).enumerate() {
        let image = unit.first_image + i;
        let plane = &input[(image * shape.channels_in + c) * plane_in..][..plane_in];
        stage_rows(shape, border, plane, unit.first_row, image_rows);
    }
}

/// One task's buffer, reused from unit to unit.
#[derive(Default)]
struct TaskScratch {
    /// `[out of the task, rounded up to the tile][positions]`.
    grad: Vec<f32>,
}

impl TaskScratch {
    /// Stages the unit's output gradient for the task's output channels, on the grid of the
    /// staged input (zeros in the columns past each row and the rows between images).
    fn stage_grad(
        &mut self,
        isa: Isa,
        shape: &ConvShape,
        task: &Task,
        unit: Unit,
        grad_output: &[f32],
    ) {
        let k = shape.kernel;
        let (_, padded_width) = shape.padded();
        let [out_height, out_width] = shape.output_size();
        let image_stride = (unit.rows + k - 1) * padded_width;
        let positions = unit_positions(shape, unit);
        let tile = TileShape::for_isa(isa);
        let channels = task.channels_out.len().next_multiple_of(tile.channels);
        let plane_out = out_height * out_width;
        self.grad.clear();
        self.grad.resize(channels * positions, 0.0);
        for (o, staged) in task
            .channels_out
            .clone()
            .zip(self.grad.chunks_exact_mut(positions))
        {
            for i in 0..unit.images {
                let image = unit.first_image + i;
                let source = &grad_output[(image * shape.channels_out + o) * plane_out..];
                for r in 0..unit.rows {
                    let row = (unit.first_row + r) * out_width;
                    let at = i * image_stride + r * padded_width;
                    staged[at..at + out_width].copy_from_slice(&source[row..row + out_width]);
                }
            }
        }
    }

    /// Adds the staged unit's dot products to the task's `weight` and `bias`.
    fn add_unit(
        &self,
        isa: Isa,
        shape: &ConvShape,
        task: &Task,
        unit: Unit,
        input: &[f32],
        (weight, bias): (&mut [f32], &mut [f32]),
    ) {
        let k = shape.kernel;
        let (_, padded_width) = shape.padded();
        let image_stride = (unit.rows + k - 1) * padded_width;
        let channel_stride = unit.images * image_stride + LANES + k;
        let positions = unit_positions(shape, unit);
        let tile = TileShape::for_isa(isa);
        let outs = task.channels_out.len();
        let columns = task.channels_in.len() * k * k;
        // Column `(c, ky, kx)` of the task reads the staged input this far in. A run of
        // `positions` values from there ends inside the `LANES + k` zeros after the channel:
        // the last unit's image needs `rows · padded_width` positions, `(k − 1)·(padded_width + 1)`
        // beyond its staged rows' start.
        let tap = |column: usize| {
            let (channel, ky, kx) = (column / (k * k), (column / k) % k, column % k);
            channel * channel_stride + ky * padded_width + kx
        };
        debug_assert!(tap(columns - 1) + positions <= input.len());
        for first_column in (0..columns).step_by(tile.taps) {
            let taps: [usize; MAX_TAPS] =
                std::array::from_fn(|t| tap((first_column + t).min(columns - 1)));
            for first_out in (0..outs).step_by(tile.channels) {
                let grads = &self.grad[first_out * positions..];
                let sums = tile.run(isa, grads, positions, input, &taps);
                for b in 0..tile.channels.min(outs - first_out) {
                    let row = &mut weight[(first_out + b) * columns..];
                    for t in 0..tile.taps.min(columns - first_column) {
                        row[first_column + t] += lane_tree(&sums[b][t]);
                    }
                }
            }
        }
        if task.channels_in.start == 0 {
            for (o, sum) in bias.iter_mut().enumerate() {
                *sum += lane_sum(&self.grad[o * positions..(o + 1) * positions]);
            }
        }
    }
}

/// Flat positions of a unit: every image's staged rows but the last's `k − 1`, rounded up to
/// [`LANES`] (the output gradient is zero beyond its rows).
fn unit_positions(shape: &ConvShape, unit: Unit) -> usize {
    let (_, padded_width) = shape.padded();
    let image_stride = (unit.rows + shape.kernel - 1) * padded_width;
    ((unit.images - 1) * image_stride + unit.rows * padded_width).next_multiple_of(LANES)
}

/// The most taps a tile holds.
const MAX_TAPS: usize = 3;
/// The most output channels a tile holds.
const MAX_CHANNELS: usize = 4;

/// A tile's partial sums, `[channel][tap][lane]`. The lanes are added outside the tile: a lane
/// sum inside it stops the compiler from keeping the accumulators in vector registers (the
/// tile then spilled every sum and ran 4–5× slower).
type Sums = [[[f32; LANES]; MAX_TAPS]; MAX_CHANNELS];

/// Output channels × taps of one tile: as many accumulators as the registers hold.
#[derive(Debug, Clone, Copy)]
struct TileShape {
    channels: usize,
    taps: usize,
}

impl TileShape {
    fn for_isa(isa: Isa) -> Self {
        match isa {
            // 4 × 3 sums of one 16-lane register each: 12 of 32 registers.
            Isa::Avx512 => Self {
                channels: 4,
                taps: 3,
            },
            // 2 × 3 sums of two 8-lane registers each: 12 of 16 registers.
            Isa::Avx2 | Isa::Portable => Self {
                channels: 2,
                taps: 3,
            },
        }
    }

    /// The tile's sums over `positions` flat positions of `grads` (one row of `positions`
    /// values per channel) and `staged` at the `taps` offsets.
    fn run(
        self,
        isa: Isa,
        grads: &[f32],
        positions: usize,
        staged: &[f32],
        taps: &[usize; MAX_TAPS],
    ) -> Sums {
        let last_tap = taps.iter().copied().max().unwrap_or(0);
        assert!(grads.len() >= self.channels * positions && positions.is_multiple_of(LANES));
        assert!(last_tap + positions <= staged.len());
        let rows: [*const f32; MAX_CHANNELS] =
            std::array::from_fn(|b| grads[(b.min(self.channels - 1)) * positions..].as_ptr());
        let runs: [*const f32; MAX_TAPS] = std::array::from_fn(|t| staged[taps[t]..].as_ptr());
        let mut sums = [[[0.0; LANES]; MAX_TAPS]; MAX_CHANNELS];
        // SAFETY: the asserts above keep every run of `positions` values in bounds, and the ISA
        // was checked available by the caller.
        unsafe {
            match (isa, self.channels) {
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx512, 4) => x86::tile_avx512(&rows, &runs, positions, &mut sums),
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx2, 2) => x86::tile_avx2(&rows, &runs, positions, &mut sums),
                _ => tile::<2>(&rows, &runs, positions, &mut sums),
            }
        }
        sums
    }
}

/// The tile body: `B` channels × [`MAX_TAPS`] taps, each sum one fused multiply-add per
/// position in lane `position mod LANES`.
///
/// # Safety
/// Every pointer must be valid for `positions` reads, `positions` a multiple of [`LANES`].
#[inline(always)]
unsafe fn tile<const B: usize>(
    rows: &[*const f32; MAX_CHANNELS],
    runs: &[*const f32; MAX_TAPS],
    positions: usize,
    sums: &mut Sums,
) {
    let mut acc = [[[0.0f32; LANES]; MAX_TAPS]; B];
    for start in (0..positions).step_by(LANES) {
        // SAFETY: within the runs by the contract.
        let grads: [[f32; LANES]; B] = std::array::from_fn(|b| unsafe {
            std::ptr::read_unaligned(rows[b].add(start).cast::<[f32; LANES]>())
        });
        for (t, run) in runs.iter().enumerate() {
            // SAFETY: as above.
            let x = unsafe { std::ptr::read_unaligned(run.add(start).cast::<[f32; LANES]>()) };
            for (channel_acc, grad) in acc.iter_mut().zip(&grads) {
                for ((sum, &g), &v) in channel_acc[t].iter_mut().zip(grad).zip(&x) {
                    *sum = g.mul_add(v, *sum);
                }
            }
        }
    }
    sums[..B].copy_from_slice(&acc);
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{tile, Sums, MAX_CHANNELS, MAX_TAPS};

    /// [`tile`] with four channels compiled for AVX-512 (one register per sum).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile_avx512(
        rows: &[*const f32; MAX_CHANNELS],
        runs: &[*const f32; MAX_TAPS],
        positions: usize,
        sums: &mut Sums,
    ) {
        // SAFETY: forwarded contract.
        unsafe { tile::<4>(rows, runs, positions, sums) }
    }

    /// [`tile`] with two channels compiled for AVX2 and FMA (two registers per sum).
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile_avx2(
        rows: &[*const f32; MAX_CHANNELS],
        runs: &[*const f32; MAX_TAPS],
        positions: usize,
        sums: &mut Sums,
    ) {
        // SAFETY: forwarded contract.
        unsafe { tile::<2>(rows, runs, positions, sums) }
    }
}

/// The sum of `values` (a multiple of [`LANES`] long) in [`LANES`] partial sums, added by
/// [`lane_tree`] at the end.
fn lane_sum(values: &[f32]) -> f32 {
    let mut lanes = [0.0f32; LANES];
    for chunk in values.chunks_exact(LANES) {
        for (lane, &value) in lanes.iter_mut().zip(chunk) {
            *lane += value;
        }
    }
    lane_tree(&lanes)
}

/// The sum of one dot product's lanes by a fixed tree (halves added pairwise), the same on
/// every instruction set.
#[inline(always)]
fn lane_tree(lanes: &[f32; LANES]) -> f32 {
    let eight: [f32; 8] = std::array::from_fn(|l| lanes[l] + lanes[l + 8]);
    let four: [f32; 4] = std::array::from_fn(|l| eight[l] + eight[l + 4]);
    (four[0] + four[2]) + (four[1] + four[3])
}
