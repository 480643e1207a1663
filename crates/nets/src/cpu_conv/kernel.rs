//! The micro-kernels: one tile of `CHANNEL_BLOCK` output channels × a run of consecutive flat
//! output positions, accumulated in registers over every input channel and tap.
//!
//! All three compute, for each output element, `bias` followed by one fused multiply-add per
//! (input channel, kernel row, kernel column) in that order, so they agree bit for bit; they
//! differ only in how many elements share an instruction.

use super::CHANNEL_BLOCK;

/// The instruction set a convolution runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// Plain Rust, `f32::mul_add` (a hardware FMA where the target has one, e.g. aarch64).
    Portable,
    /// x86-64 AVX2 with FMA: 8 lanes.
    Avx2,
    /// x86-64 AVX-512F: 16 lanes.
    Avx512,
}

impl Isa {
    /// Every instruction set, portable first.
    pub const ALL: [Isa; 3] = [Isa::Portable, Isa::Avx2, Isa::Avx512];

    /// The widest instruction set this CPU has.
    pub fn detect() -> Self {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find(|isa| isa.is_available())
            .unwrap_or(Isa::Portable)
    }

    /// Whether this CPU can run it.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx2 | Isa::Avx512 => false,
        }
    }

    /// Flat output positions one micro-kernel call computes.
    pub(crate) fn tile_len(self) -> usize {
        match self {
            Isa::Portable => PORTABLE_LANES,
            Isa::Avx2 => 8 * AVX2_VECTORS,
            Isa::Avx512 => 16 * AVX512_VECTORS,
        }
    }

    /// The name `--help` texts and reports use.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

/// Vectors per output channel in an AVX-512 tile: 4 × 6 accumulators of the 32 registers.
const AVX512_VECTORS: usize = 6;
/// Vectors per output channel in an AVX2 tile: 4 × 3 accumulators of the 16 registers.
const AVX2_VECTORS: usize = 3;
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
    pub channels_in: usize,
    pub kernel: usize,
    /// This block's packed weights, `[in][k][k][CHANNEL_BLOCK]`.
    pub weights: *const f32,
    /// This block's `CHANNEL_BLOCK` biases.
    pub bias: *const f32,
    /// The tile's first output position of the block's first channel.
    pub output: *mut f32,
    /// Distance between output channels.
    pub output_stride: usize,
}

/// Runs one tile on `isa`.
///
/// # Safety
/// `isa` must be available, and every address the tile reads (`input` plus up to
/// `(channels_in − 1)·channel_stride + (kernel − 1)·(row_stride + 1) + tile_len` values,
/// `weights` and `bias` for the whole block) and writes (`CHANNEL_BLOCK` rows of `tile_len`
/// values `output_stride` apart) must be in bounds.
pub(crate) unsafe fn run_tile(isa: Isa, tile: &Tile) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the caller checked that the CPU has AVX-512F; bounds as documented above.
        Isa::Avx512 => unsafe {
            match tile.kernel {
                1 => x86::tile_avx512::<1>(tile),
                3 => x86::tile_avx512::<3>(tile),
                5 => x86::tile_avx512::<5>(tile),
                _ => x86::tile_avx512::<0>(tile),
            }
        },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the caller checked that the CPU has AVX2 and FMA; bounds as above.
        Isa::Avx2 => unsafe {
            match tile.kernel {
                1 => x86::tile_avx2::<1>(tile),
                3 => x86::tile_avx2::<3>(tile),
                5 => x86::tile_avx2::<5>(tile),
                _ => x86::tile_avx2::<0>(tile),
            }
        },
        // SAFETY: bounds as documented above.
        _ => unsafe { tile_portable(tile) },
    }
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

/// The portable tile: `PORTABLE_LANES` positions × `CHANNEL_BLOCK` channels.
unsafe fn tile_portable(tile: &Tile) {
    let k = tile.kernel;
    let mut acc = [[0.0f32; PORTABLE_LANES]; CHANNEL_BLOCK];
    for (channel, row) in acc.iter_mut().enumerate() {
        // SAFETY: the block has CHANNEL_BLOCK biases.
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
                        std::slice::from_raw_parts(
                            tile.weights.add(tap * CHANNEL_BLOCK),
                            CHANNEL_BLOCK,
                        ),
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

    use super::{kernel_size, Tile, AVX2_VECTORS, AVX512_VECTORS, CHANNEL_BLOCK};

    /// The AVX-512 tile: 4 channels × 6 vectors of 16 positions in 24 accumulators.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn tile_avx512<const K: usize>(tile: &Tile) {
        const V: usize = AVX512_VECTORS;
        let k = kernel_size::<K>(tile);
        let mut acc = [[_mm512_setzero_ps(); V]; CHANNEL_BLOCK];
        for (channel, vectors) in acc.iter_mut().enumerate() {
            // SAFETY: the block has CHANNEL_BLOCK biases.
            let bias = _mm512_set1_ps(unsafe { *tile.bias.add(channel) });
            vectors.fill(bias);
        }
        for ci in 0..tile.channels_in {
            // SAFETY: in bounds by the contract of `run_tile`.
            let channel = unsafe { tile.input.add(ci * tile.channel_stride) };
            let weights = unsafe { tile.weights.add(ci * k * k * CHANNEL_BLOCK) };
            for ky in 0..k {
                for kx in 0..k {
                    // SAFETY: in bounds by the contract of `run_tile`.
                    unsafe {
                        let start = channel.add(ky * tile.row_stride + kx);
                        let w = weights.add((ky * k + kx) * CHANNEL_BLOCK);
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

    /// The AVX2 tile: 4 channels × 3 vectors of 8 positions in 12 accumulators.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile_avx2<const K: usize>(tile: &Tile) {
        const V: usize = AVX2_VECTORS;
        let k = kernel_size::<K>(tile);
        let mut acc = [[_mm256_setzero_ps(); V]; CHANNEL_BLOCK];
        for (channel, vectors) in acc.iter_mut().enumerate() {
            // SAFETY: the block has CHANNEL_BLOCK biases.
            let bias = _mm256_set1_ps(unsafe { *tile.bias.add(channel) });
            vectors.fill(bias);
        }
        for ci in 0..tile.channels_in {
            // SAFETY: in bounds by the contract of `run_tile`.
            let channel = unsafe { tile.input.add(ci * tile.channel_stride) };
            let weights = unsafe { tile.weights.add(ci * k * k * CHANNEL_BLOCK) };
            for ky in 0..k {
                for kx in 0..k {
                    // SAFETY: in bounds by the contract of `run_tile`.
                    unsafe {
                        let start = channel.add(ky * tile.row_stride + kx);
                        let w = weights.add((ky * k + kx) * CHANNEL_BLOCK);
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
