//! A direct 2-D convolution for the CPU inference path: NCHW in, NCHW out, stride 1, with the
//! padding (zero or one-pixel reflection) folded into the pass that stages the input.
//!
//! burn-flex runs every convolution as im2col + gemm behind an NCHW→NHWC conversion; with the
//! 24–96 channels of Θ and Φ that leaves most FMA units idle. Here each image is cut into bands
//! of output rows; a band's padded input rows are staged once into a per-thread buffer whose
//! rows are `W + 2p` wide, so that output pixel `(y, x)` sits at flat index `y·(W+2p) + x` and
//! every kernel tap is one constant offset away: the whole band is one 1-D problem, vectorised
//! along the flat index, register-blocked over four output channels (a few columns per row are
//! computed and thrown away). The micro-kernel is chosen at run time: AVX-512 or AVX2+FMA
//! where the CPU has them, a portable one otherwise.
//!
//! Exactness and determinism: every output element is `bias`, then one fused multiply-add per
//! input channel and tap in the fixed order (channel, row, column), whatever the vector width,
//! the band or the thread that computes it. The three micro-kernels therefore give the same
//! bits, and so do 1, 2 or 4 threads. Against burn's im2col + gemm (another summation order)
//! the results agree to f32 rounding.
//!
//! Narrow planes waste the most: at 8×8 with one pixel of padding a tile computes 10 positions
//! per row of 8 (42 GMAC/s there against 55–65 on large planes). Staging `k` column-shifted copies
//! of each channel, so that rows are exactly `W` wide, was tried and measured slower everywhere
//! (576→192 at 16×16, batch 4: 17.7 → 26 ms forward): the staged band is `k` times larger and no
//! longer fits in L2 for the deep layers. A panel layout for the ≤ 16² levels needs a K-blocked
//! GEMM micro-kernel instead; the plain kernel as a 1×1 convolution over an im2col panel (3456
//! or 5184 input rows) ran at a third of the direct kernel's speed in the same minutes.
//!
//! [`flex`] is the seam to burn: it reads a flex tensor's storage in place and wraps the result
//! without a copy; tensors on other backends or under autodiff are left to the callers. The
//! training gradients are here too: [`input_grad`] (this kernel on the turned filters) and
//! [`weight_grad`]; `crate::ops::train_conv` makes them autodiff operations.

pub mod allocator;
pub mod flex;
pub mod group_norm;
pub mod input_grad;
mod kernel;
pub mod resample;
mod stage;
pub mod weight_grad;

pub use input_grad::{input_gradient, input_gradient_with};
pub use kernel::Isa;
use kernel::Kernel;
pub use weight_grad::{parameter_gradients, parameter_gradients_with, ParameterGradients};

use rayon::prelude::*;

/// How the input is extended beyond its borders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Padding {
    /// `p` zeros on every side (`Zero(0)` is a valid convolution).
    Zero(usize),
    /// One pixel of reflection on every side (PyTorch's `ReflectionPad2d(1)`); an image with
    /// a side of one pixel is extended by repetition instead, as
    /// [`crate::layers::reflect_pad1`] does.
    Reflect1,
}

impl Padding {
    /// Pixels added on each side.
    pub fn pixels(self) -> usize {
        match self {
            Padding::Zero(pixels) => pixels,
            Padding::Reflect1 => 1,
        }
    }
}

/// The shape of one convolution: input `[batch, channels_in, height, width]`, a square kernel,
/// stride 1, no dilation, one group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Images in the batch.
    pub batch: usize,
    /// Input channels.
    pub channels_in: usize,
    /// Input height in pixels, before padding.
    pub height: usize,
    /// Input width in pixels, before padding.
    pub width: usize,
    /// Output channels.
    pub channels_out: usize,
    /// Kernel size `k` (the kernel is `k × k`).
    pub kernel: usize,
    /// How the input is extended beyond its borders.
    pub padding: Padding,
}

/// Why a convolution cannot run here (the caller then uses burn's).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvError {
    /// A dimension of the shape is 0.
    #[error("an empty dimension in {0:?}")]
    Empty(ConvShape),
    /// The kernel does not fit inside the padded input.
    #[error("kernel {kernel} is larger than the padded input {width}x{height}")]
    KernelTooLarge {
        /// Kernel size `k`.
        kernel: usize,
        /// Height of the padded input.
        height: usize,
        /// Width of the padded input.
        width: usize,
    },
    /// The padding reaches past the kernel: some outputs read padding only (no network does).
    #[error(
        "padding {padding} is not smaller than the kernel {kernel}: no gradient kernel for it"
    )]
    PaddingBeyondKernel {
        /// Pixels of padding on each side.
        padding: usize,
        /// Kernel size `k`.
        kernel: usize,
    },
    /// A buffer's length does not match the shape.
    #[error("{what} holds {got} values, the shape needs {expected}")]
    Length {
        /// Which buffer: the input, the weights or the bias.
        what: &'static str,
        /// Values it holds.
        got: usize,
        /// Values the shape needs.
        expected: usize,
    },
}

impl ConvShape {
    /// Rows and columns of the input once padded.
    fn padded(&self) -> (usize, usize) {
        let pad = 2 * self.padding.pixels();
        (self.height + pad, self.width + pad)
    }

    /// `[height, width]` of the output.
    pub fn output_size(&self) -> [usize; 2] {
        let (height, width) = self.padded();
        [height + 1 - self.kernel, width + 1 - self.kernel]
    }

    /// Elements of the input, the weights and the output.
    fn lengths(&self) -> (usize, usize, usize) {
        let [out_height, out_width] = self.output_size();
        (
            self.batch * self.channels_in * self.height * self.width,
            self.channels_out * self.channels_in * self.kernel * self.kernel,
            self.batch * self.channels_out * out_height * out_width,
        )
    }

    /// Whether every kernel of this module (forward and gradients) runs this shape.
    pub fn is_supported(&self) -> bool {
        let (input, weight, _) = self.lengths();
        self.check(input, weight, None).is_ok() && self.padding.pixels() < self.kernel
    }

    fn check(&self, input: usize, weight: usize, bias: Option<usize>) -> Result<(), ConvError> {
        if [
            self.batch,
            self.channels_in,
            self.height,
            self.width,
            self.channels_out,
            self.kernel,
        ]
        .contains(&0)
        {
            return Err(ConvError::Empty(*self));
        }
        let (height, width) = self.padded();
        if self.kernel > height || self.kernel > width {
            return Err(ConvError::KernelTooLarge {
                kernel: self.kernel,
                height,
                width,
            });
        }
        let (expected_input, expected_weight, _) = self.lengths();
        let checks = [
            ("the input", input, expected_input),
            ("the weights", weight, expected_weight),
            (
                "the bias",
                bias.unwrap_or(self.channels_out),
                self.channels_out,
            ),
        ];
        for (what, got, expected) in checks {
            if got != expected {
                return Err(ConvError::Length {
                    what,
                    got,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// Weights `[out, in, k, k]` repacked as `[out / b][in][k][k][b]` for a channel block of `b`
/// (zeros past the last output channel), so that a micro-kernel reads the `b` weights of one
/// tap from one place.
fn pack_weights(shape: &ConvShape, weight: &[f32], block: usize) -> Vec<f32> {
    let taps = shape.kernel * shape.kernel;
    let per_out = shape.channels_in * taps;
    let blocks = shape.channels_out.div_ceil(block);
    let mut packed = vec![0.0; blocks * per_out * block];
    for (out, filter) in weight.chunks_exact(per_out).enumerate() {
        let packed_block = &mut packed[(out / block) * per_out * block..];
        let lane = out % block;
        for (index, &value) in filter.iter().enumerate() {
            packed_block[index * block + lane] = value;
        }
    }
    packed
}

/// How the output is cut into tasks: bands of `rows` output rows (the last may be shorter)
/// and groups of `blocks_per_group` channel blocks. Results do not depend on it: every output
/// element is computed the same way whichever task computes it.
#[derive(Debug, Clone, Copy)]
struct Split {
    rows: usize,
    bands: usize,
    blocks_per_group: usize,
    groups: usize,
}

impl Split {
    fn new(shape: &ConvShape, tile_len: usize, channel_block: usize) -> Self {
        // A band long enough that the tile past its end wastes little (≤ 1/8)…
        const MIN_TILES: usize = 8;
        // …and that staging the `k − 1` rows it shares with the next is a small overhead,
        // while its staged input stays within a core's L2…
        const STAGED_BYTES: usize = 1 << 20;
        // …and enough tasks to keep a few threads busy on small images.
        const MIN_TASKS: usize = 8;
        let [out_height, _] = shape.output_size();
        let (_, padded_width) = shape.padded();
        let row_bytes = shape.channels_in * padded_width * std::mem::size_of::<f32>();
        let rows = (MIN_TILES * tile_len)
            .div_ceil(padded_width)
            .max((STAGED_BYTES / row_bytes).saturating_sub(shape.kernel - 1))
            .clamp(1, out_height);
        let bands = out_height.div_ceil(rows);
        let rows = out_height.div_ceil(bands);
        let blocks = shape.channels_out.div_ceil(channel_block);
        let groups = MIN_TASKS
            .div_ceil(shape.batch * bands)
            .clamp(1, (blocks * channel_block).div_ceil(16).max(1));
        let blocks_per_group = blocks.div_ceil(groups);
        Self {
            rows,
            bands,
            blocks_per_group,
            groups: blocks.div_ceil(blocks_per_group),
        }
    }
}

/// The convolution of `input` (`[batch, in, height, width]`, row-major) with `weight`
/// (`[out, in, k, k]`) and `bias`, on the best micro-kernel this CPU has. Returns the output,
/// `[batch, out, height', width']` with `[height', width'] = shape.output_size()`.
pub fn conv2d(
    shape: &ConvShape,
    input: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Result<Vec<f32>, ConvError> {
    conv2d_with(Isa::detect(), shape, input, weight, bias)
}

/// [`conv2d`] on a chosen micro-kernel; one the CPU lacks falls back to the best it has.
pub fn conv2d_with(
    isa: Isa,
    shape: &ConvShape,
    input: &[f32],
    weight: &[f32],
    bias: Option<&[f32]>,
) -> Result<Vec<f32>, ConvError> {
    shape.check(input.len(), weight.len(), bias.map(<[f32]>::len))?;
    let isa = if isa.is_available() {
        isa
    } else {
        Isa::detect()
    };
    let kernel = Kernel::new(isa, shape.channels_out);
    let channel_block = kernel.block;
    let packed = pack_weights(shape, weight, channel_block);
    let blocks = shape.channels_out.div_ceil(channel_block);
    let mut bias_padded = vec![0.0; blocks * channel_block];
    if let Some(bias) = bias {
        bias_padded[..shape.channels_out].copy_from_slice(bias);
    }
    let [out_height, out_width] = shape.output_size();
    let (_, _, output_len) = shape.lengths();
    // Every element is written by exactly one task below (no zero fill needed).
    let mut output: Vec<f32> = Vec::with_capacity(output_len);
    let split = Split::new(shape, kernel.tile_len, channel_block);
    let image_in = shape.channels_in * shape.height * shape.width;
    let image_out = shape.channels_out * out_height * out_width;
    let output_base = SharedOutput(output.as_mut_ptr());
    let tasks_per_image = split.bands * split.groups;
    (0..shape.batch * tasks_per_image)
        .into_par_iter()
        .for_each_init(stage::Scratch::default, |scratch, task| {
            let image = task / tasks_per_image;
            let band = (task % tasks_per_image) / split.groups;
            let group = task % split.groups;
            let first_row = band * split.rows;
            let band = stage::Band {
                first_row,
                rows: split.rows.min(out_height - first_row),
            };
            let first_block = group * split.blocks_per_group;
            let blocks = first_block..(first_block + split.blocks_per_group).min(blocks);
            let input = &input[image * image_in..(image + 1) * image_in];
            scratch.stage(shape, input, band, kernel.tile_len);
            // SAFETY: this task writes rows `band` of the channel planes of `blocks` of image
            // `image` and nothing else; tasks cover disjoint (image, band, group) triples, so
            // no two touch the same element, and `output` outlives the parallel loop.
            unsafe {
                scratch.compute(
                    shape,
                    band,
                    blocks,
                    (&packed, &bias_padded),
                    kernel,
                    output_base.get().add(image * image_out),
                )
            };
        });
    // SAFETY: the tasks cover every (image, band, group), and each writes every output row of
    // its band for every channel of its group: all `output_len` values are initialised.
    unsafe { output.set_len(output_len) };
    Ok(output)
}

/// The output buffer, shared by tasks that write disjoint parts of it.
#[derive(Clone, Copy)]
struct SharedOutput(*mut f32);

// SAFETY: only used for disjoint writes, see `conv2d_with`.
unsafe impl Send for SharedOutput {}
unsafe impl Sync for SharedOutput {}

impl SharedOutput {
    fn get(self) -> *mut f32 {
        self.0
    }
}
