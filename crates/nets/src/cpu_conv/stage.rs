//! One band of output rows: its padded input staged into a flat per-thread buffer, the tiles
//! run over it, and the valid columns copied into the output.

use std::ops::Range;

use super::kernel::{Kernel, Tile};
use super::{ConvShape, Padding};

/// Output rows `first_row .. first_row + rows` of one image.
#[derive(Debug, Clone, Copy)]
pub(super) struct Band {
    pub first_row: usize,
    pub rows: usize,
}

/// Per-thread buffers, reused from band to band.
#[derive(Default)]
pub(super) struct Scratch {
    /// `[in][staged rows · padded width + slack]`.
    input: Vec<f32>,
    channel_stride: usize,
    /// `[out rounded up to the block][tiles · tile_len]`: flat outputs, garbage columns too.
    output: Vec<f32>,
    output_stride: usize,
    /// Output channels per block of the last `compute`.
    channel_block: usize,
}

/// How the borders are filled for one image.
#[derive(Clone, Copy)]
enum Border {
    Zero,
    Reflect,
    /// Repetition of the edge pixel, on both axes.
    Edge,
}

impl Border {
    fn new(padding: Padding, height: usize, width: usize) -> Self {
        match padding {
            Padding::Zero(_) => Border::Zero,
            // A one-pixel side has nothing to reflect; like `layers::reflect_pad1`, the
            // whole image is then extended by repetition.
            Padding::Reflect1 if height < 2 || width < 2 => Border::Edge,
            Padding::Reflect1 => Border::Reflect,
        }
    }

    /// Where row or column `index` of a padded axis (`-pad ..< size + pad`) comes from;
    /// `None` for a zero.
    #[inline]
    fn source(self, index: isize, size: usize) -> Option<usize> {
        let last = size as isize - 1;
        if (0..=last).contains(&index) {
            return Some(index as usize);
        }
        match self {
            Border::Zero => None,
            Border::Edge => Some(index.clamp(0, last) as usize),
            Border::Reflect => Some(if index < 0 { -index } else { 2 * last - index } as usize),
        }
    }
}

impl Scratch {
    /// Copies the padded input rows band `band` reads into `self.input`.
    pub(super) fn stage(&mut self, shape: &ConvShape, image: &[f32], band: Band, tile_len: usize) {
        let pad = shape.padding.pixels();
        let (height, width) = (shape.height, shape.width);
        let border = Border::new(shape.padding, height, width);
        let padded_width = width + 2 * pad;
        let staged_rows = band.rows + shape.kernel - 1;
        // The last tile of the band may run `tile_len` positions past its end, and its taps
        // `kernel` further: that slack is zeros.
        let channel_stride = staged_rows * padded_width + tile_len + shape.kernel;
        self.channel_stride = channel_stride;
        let needed = shape.channels_in * channel_stride;
        if self.input.len() < needed {
            self.input.resize(needed, 0.0);
        }
        for (channel, staged) in self.input[..needed]
            .chunks_exact_mut(channel_stride)
            .enumerate()
        {
            let plane = &image[channel * height * width..(channel + 1) * height * width];
            let (rows, slack) = staged.split_at_mut(staged_rows * padded_width);
            slack.fill(0.0);
            for (r, row) in rows.chunks_exact_mut(padded_width).enumerate() {
                let y = (band.first_row + r) as isize - pad as isize;
                let Some(y) = border.source(y, height) else {
                    row.fill(0.0);
                    continue;
                };
                let src = &plane[y * width..(y + 1) * width];
                row[pad..pad + width].copy_from_slice(src);
                for x in (0..pad).chain(pad + width..padded_width) {
                    row[x] = border
                        .source(x as isize - pad as isize, width)
                        .map_or(0.0, |x| src[x]);
                }
            }
        }
    }

    /// Runs every tile of the band for the output channel blocks `blocks`.
    pub(super) fn compute(
        &mut self,
        shape: &ConvShape,
        band: Band,
        blocks: Range<usize>,
        packed: &[f32],
        bias: &[f32],
        kernel: Kernel,
    ) {
        let padded_width = shape.width + 2 * shape.padding.pixels();
        let tile_len = kernel.tile_len;
        let flat = band.rows * padded_width;
        let tiles = flat.div_ceil(tile_len);
        let output_stride = tiles * tile_len;
        self.output_stride = output_stride;
        let channel_block = kernel.block;
        self.channel_block = channel_block;
        let needed = blocks.len() * channel_block * output_stride;
        if self.output.len() < needed {
            self.output.resize(needed, 0.0);
        }
        let block_weights = shape.channels_in * shape.kernel * shape.kernel * channel_block;
        assert!(
            packed.len() >= blocks.end * block_weights && bias.len() >= blocks.end * channel_block
        );
        assert!(self.input.len() >= shape.channels_in * self.channel_stride);
        for (local, block) in blocks.enumerate() {
            for t in 0..tiles {
                let start = t * tile_len;
                let tile = Tile {
                    // SAFETY (all four): within the buffers sized above; `stage` left
                    // `tile_len + kernel` values of slack after each staged channel, which
                    // covers the taps of the last tile.
                    input: unsafe { self.input.as_ptr().add(start) },
                    channel_stride: self.channel_stride,
                    row_stride: padded_width,
                    channels_in: shape.channels_in,
                    kernel: shape.kernel,
                    weights: unsafe { packed.as_ptr().add(block * block_weights) },
                    bias: unsafe { bias.as_ptr().add(block * channel_block) },
                    output: unsafe {
                        self.output
                            .as_mut_ptr()
                            .add(local * channel_block * output_stride + start)
                    },
                    output_stride,
                };
                // SAFETY: the ISA was checked available by the caller; bounds as above.
                unsafe { kernel.run_tile(&tile) };
            }
        }
    }

    /// Copies the band's valid columns of the channels of `blocks` into `output`, the image's
    /// `[out][height'][width']`.
    ///
    /// # Safety
    /// `output` must point at the image's output, and no other thread may access rows `band`
    /// of its channel planes meanwhile.
    pub(super) unsafe fn write_out(
        &self,
        shape: &ConvShape,
        band: Band,
        blocks: Range<usize>,
        output: *mut f32,
    ) {
        let padded_width = shape.width + 2 * shape.padding.pixels();
        let [out_height, out_width] = shape.output_size();
        let channels = blocks.start * self.channel_block
            ..(blocks.end * self.channel_block).min(shape.channels_out);
        for (local, channel) in channels.enumerate() {
            let flat = &self.output[local * self.output_stride..];
            for r in 0..band.rows {
                let src = &flat[r * padded_width..r * padded_width + out_width];
                let offset = (channel * out_height + band.first_row + r) * out_width;
                // SAFETY: in the image's output by the caller's contract; rows of this band.
                unsafe {
                    std::ptr::copy_nonoverlapping(src.as_ptr(), output.add(offset), out_width)
                };
            }
        }
    }
}
