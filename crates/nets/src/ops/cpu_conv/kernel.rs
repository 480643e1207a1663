//! The micro-kernels: one tile of a block of output channels × a run of consecutive flat
//! output positions, accumulated in registers over every input channel and tap.
//!
//! All three compute, for each output element, `bias` followed by one fused multiply-add per
//! (input channel, kernel row, kernel column) in that order, so they agree bit for bit; they
//! differ only in how many elements share an instruction.

/// The instruction set a convolution runs on (Portable: `f32::mul_add`, a hardware FMA where
/// the target has one, e.g. aarch64; AVX2 with FMA: 8 lanes; AVX-512F: 16 lanes).
pub use tcod_geometry::isa::Isa;

/// Calls `x86::$kernel::<K, B, V>` with `K` the compile-time kernel size where it is 1, 3 or 5.
macro_rules! by_kernel {
    ($tile:expr, $kernel:ident, $block:literal, $vectors:literal) => {
        match $tile.kernel {
            1 => x86::$kernel::<1, $block, $vectors>($tile),
            3 => x86::$kernel::<3, $block, $vectors>($tile),
            5 => x86::$kernel::<5, $block, $vectors>($tile),
            _ => x86::$kernel::<0, $block, $vectors>($tile),
        }
    };
}

/// The tile shape of one convolution: `block` output channels × `tile_len` flat positions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Kernel {
    /// The instruction set the micro-kernel runs on.
    pub isa: Isa,
    /// Output channels per tile (the packed weights' block).
    pub block: usize,
    /// Flat output positions per tile.
    pub tile_len: usize,
}

impl Kernel {
    /// The tile for `isa` and a layer of `channels_out` outputs: as many accumulators as the
    /// registers hold, fewer channels and more positions when there is a single output channel
    /// (the networks' last layers), so that no block is mostly padding.
    pub(crate) fn new(isa: Isa, channels_out: usize) -> Self {
        let single = channels_out == 1;
        let (block, tile_len) = match (isa, single) {
            // 8 × 3 vectors of 16, or 1 × 8: 24 or 8 of the 32 registers.
            (Isa::Avx512, false) => (8, 3 * 16),
            (Isa::Avx512, true) => (1, 8 * 16),
            // 4 × 3 vectors of 8, or 1 × 4: 12 or 4 of the 16 registers.
            (Isa::Avx2, false) => (4, 3 * 8),
            (Isa::Avx2, true) => (1, 4 * 8),
            (Isa::Portable, false) => (4, PORTABLE_LANES),
            (Isa::Portable, true) => (1, PORTABLE_LANES),
        };
        Self {
            isa,
            block,
            tile_len,
        }
    }

    /// Runs one tile.
    ///
    /// # Safety
    /// `self.isa` must be available, and every address the tile reads (`input` plus up to
    /// `(channels_in − 1)·channel_stride + (kernel − 1)·(row_stride + 1) + tile_len` values,
    /// `weights` and `bias` for the whole block) and writes (`block` rows of `tile_len`
    /// values `output_stride` apart) must be in bounds.
    pub(crate) unsafe fn run_tile(&self, tile: &Tile) {
        // SAFETY: forwarded contract; `new` pairs each ISA with the block sizes below.
        unsafe {
            match (self.isa, self.block) {
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx512, 8) => by_kernel!(tile, tile_avx512, 8, 3),
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx512, _) => by_kernel!(tile, tile_avx512, 1, 8),
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx2, 4) => by_kernel!(tile, tile_avx2, 4, 3),
                #[cfg(target_arch = "x86_64")]
                (Isa::Avx2, _) => by_kernel!(tile, tile_avx2, 1, 4),
                (_, 4) => tile_portable::<4>(tile),
                _ => tile_portable::<1>(tile),
            }
        }
    }
}

/// Positions of a portable tile.
const PORTABLE_LANES: usize = 16;

/// Where one tile reads and writes.
pub(crate) struct Tile {
    /// The staged input at the tile's first position (channel 0, kernel tap (0, 0)).
    pub input: *const f32,
    /// Distance between staged input channels.
    pub channel_stride: usize,
    /// Distance between staged rows (the padded width).
    pub row_stride: usize,
    /// Input channels accumulated over.
    pub channels_in: usize,
    /// Kernel size `k`.
    pub kernel: usize,
    /// This block's packed weights, `[in][k][k][channel block]`.
    pub weights: *const f32,
    /// This block's biases, one per channel of the block.
    pub bias: *const f32,
    /// The tile's first output position of the block's first channel.
    pub output: *mut f32,
    /// Distance between output channels.
    pub output_stride: usize,
}

/// `K` when it is a compile-time kernel size (1, 3, 5), the run-time one for `K = 0`.
#[inline(always)]
fn kernel_size<const K: usize>(tile: &Tile) -> usize {
    if K == 0 {
        tile.kernel
    } else {
        K
    }
}

/// The portable tile: `B` channels × `PORTABLE_LANES` positions.
unsafe fn tile_portable<const B: usize>(tile: &Tile) {
    let k = tile.kernel;
    let mut acc = [[0.0f32; PORTABLE_LANES]; B];
    for (channel, row) in acc.iter_mut().enumerate() {
        // SAFETY: the block has B biases.
        row.fill(unsafe { *tile.bias.add(channel) });
    }
    for ci in 0..tile.channels_in {
        for ky in 0..k {
            for kx in 0..k {
                let tap = (ci * k + ky) * k + kx;
                // SAFETY: in bounds by the contract of `run_tile`.
                let (x, w) = unsafe {
                    let x = tile
                        .input
                        .add(ci * tile.channel_stride + ky * tile.row_stride + kx);
                    (
                        std::slice::from_raw_parts(x, PORTABLE_LANES),
                        std::slice::from_raw_parts(tile.weights.add(tap * B), B),
                    )
                };
                for (row, &weight) in acc.iter_mut().zip(w) {
                    for (sum, &value) in row.iter_mut().zip(x) {
                        *sum = weight.mul_add(value, *sum);
                    }
                }
            }
        }
    }
    for (channel, row) in acc.iter().enumerate() {
        // SAFETY: in bounds by the contract of `run_tile`.
        unsafe {
            std::ptr::copy_nonoverlapping(
                row.as_ptr(),
                tile.output.add(channel * tile.output_stride),
                PORTABLE_LANES,
            );
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{kernel_size, Tile};

    /// The AVX-512 tile: `B` channels × `V` vectors of 16 positions in `B·V` accumulators.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile_avx512<const K: usize, const B: usize, const V: usize>(tile: &Tile) {
        let k = kernel_size::<K>(tile);
        let mut acc = [[_mm512_setzero_ps(); V]; B];
        for (channel, vectors) in acc.iter_mut().enumerate() {
            // SAFETY: the block has B biases.
            let bias = _mm512_set1_ps(unsafe { *tile.bias.add(channel) });
            vectors.fill(bias);
        }
        for ci in 0..tile.channels_in {
            // SAFETY: in bounds by the contract of `run_tile`.
            let channel = unsafe { tile.input.add(ci * tile.channel_stride) };
            let weights = unsafe { tile.weights.add(ci * k * k * B) };
            for ky in 0..k {
                for kx in 0..k {
                    // SAFETY: in bounds by the contract of `run_tile`.
                    unsafe {
                        let start = channel.add(ky * tile.row_stride + kx);
                        let w = weights.add((ky * k + kx) * B);
                        let mut x = [_mm512_setzero_ps(); V];
                        for (v, lane) in x.iter_mut().enumerate() {
                            *lane = _mm512_loadu_ps(start.add(16 * v));
                        }
                        for (channel, vectors) in acc.iter_mut().enumerate() {
                            let weight = _mm512_set1_ps(*w.add(channel));
                            for (sum, &value) in vectors.iter_mut().zip(&x) {
                                *sum = _mm512_fmadd_ps(weight, value, *sum);
                            }
                        }
                    }
                }
            }
        }
        for (channel, vectors) in acc.iter().enumerate() {
            for (v, &sum) in vectors.iter().enumerate() {
                // SAFETY: in bounds by the contract of `run_tile`.
                unsafe {
                    _mm512_storeu_ps(tile.output.add(channel * tile.output_stride + 16 * v), sum)
                };
            }
        }
    }

    /// The AVX2 tile: `B` channels × `V` vectors of 8 positions in `B·V` accumulators.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile_avx2<const K: usize, const B: usize, const V: usize>(tile: &Tile) {
        let k = kernel_size::<K>(tile);
        let mut acc = [[_mm256_setzero_ps(); V]; B];
        for (channel, vectors) in acc.iter_mut().enumerate() {
            // SAFETY: the block has B biases.
            let bias = _mm256_set1_ps(unsafe { *tile.bias.add(channel) });
            vectors.fill(bias);
        }
        for ci in 0..tile.channels_in {
            // SAFETY: in bounds by the contract of `run_tile`.
            let channel = unsafe { tile.input.add(ci * tile.channel_stride) };
            let weights = unsafe { tile.weights.add(ci * k * k * B) };
            for ky in 0..k {
                for kx in 0..k {
                    // SAFETY: in bounds by the contract of `run_tile`.
                    unsafe {
                        let start = channel.add(ky * tile.row_stride + kx);
                        let w = weights.add((ky * k + kx) * B);
                        let mut x = [_mm256_setzero_ps(); V];
                        for (v, lane) in x.iter_mut().enumerate() {
                            *lane = _mm256_loadu_ps(start.add(8 * v));
                        }
                        for (channel, vectors) in acc.iter_mut().enumerate() {
                            let weight = _mm256_set1_ps(*w.add(channel));
                            for (sum, &value) in vectors.iter_mut().zip(&x) {
                                *sum = _mm256_fmadd_ps(weight, value, *sum);
                            }
                        }
                    }
                }
            }
        }
        for (channel, vectors) in acc.iter().enumerate() {
            for (v, &sum) in vectors.iter().enumerate() {
                // SAFETY: in bounds by the contract of `run_tile`.
                unsafe {
                    _mm256_storeu_ps(tile.output.add(channel * tile.output_stride + 8 * v), sum)
                };
            }
        }
    }
}
