//! One band of output rows: its padded input staged into a flat per-thread buffer, the tiles
//! run over it, and the valid columns copied into the output.

use std::ops::Range;

use super::kernel::{Kernel, Tile};
use super::{ConvShape, Padding};

/// Output rows `first_row .. first_row + rows` of one image.
#[derive(Debug, Clone, Copy)]
pub(super) struct Band {
    /// The band's first output row.
    pub first_row: usize,
    /// Output rows in the band.
    pub rows: usize,
}

/// Per-thread buffers, reused from band to band.
#[derive(Default)]
pub(super) struct Scratch {
    /// `[in][staged rows · padded width + slack]`.
    input: Vec<f32>,
    channel_stride: usize,
    /// `[block][tile_len]`: a tile whose outputs do not all go straight to the output.
    tile: Vec<f32>,
}

/// How the borders are filled for one image.
#[derive(Clone, Copy)]
pub(super) enum Border {
    Zero,
    Reflect,
    /// Repetition of the edge pixel, on both axes.
    Edge,
}

impl Border {
    pub(super) fn new(padding: Padding, height: usize, width: usize) -> Self {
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
    pub(super) fn source(self, index: isize, size: usize) -> Option<usize> {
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

/// Fills `rows` (whole rows of the padded width) with the padded rows of `plane` (one channel
/// of one image) from padded row `first_row` on: the band's staging, one plane at a time.
pub(super) fn stage_rows(
    shape: &ConvShape,
    border: Border,
    plane: &[f32],
    first_row: usize,
    rows: &mut [f32],
) {
    let pad = shape.padding.pixels();
    let (height, width) = (shape.height, shape.width);
    let padded_width = width + 2 * pad;
    for (r, row) in rows.chunks_exact_mut(padded_width).enumerate() {
        let y = (first_row + r) as isize - pad as isize;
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
            stage_rows(shape, border, plane, band.first_row, rows);
        }
    }

    /// Runs every tile of the band for the output channel blocks `blocks` and writes the
    /// results into `output`, the image's `[out][height'][width']`. A tile of full channels
    /// that lies within one row's valid columns is stored there directly; the others (the
    /// tiles across a row end, the block past the last channel) go through a small buffer
    /// and only their valid values are copied.
    ///
    /// # Safety
    /// `output` must point at the image's output, and no other thread may access rows `band`
    /// of the channel planes of `blocks` meanwhile.
    pub(super) unsafe fn compute(
        &mut self,
        shape: &ConvShape,
        band: Band,
        blocks: Range<usize>,
        (packed, bias): (&[f32], &[f32]),
        kernel: Kernel,
        output: *mut f32,
    ) {
        let padded_width = shape.width + 2 * shape.padding.pixels();
        let [out_height, out_width] = shape.output_size();
        let plane = out_height * out_width;
        let tile_len = kernel.tile_len;
        let flat = band.rows * padded_width;
        let block = kernel.block;
        self.tile.resize(block * tile_len, 0.0);
        let block_weights = shape.channels_in * shape.kernel * shape.kernel * block;
        assert!(packed.len() >= blocks.end * block_weights && bias.len() >= blocks.end * block);
        assert!(self.input.len() >= shape.channels_in * self.channel_stride);
        for block_index in blocks {
            let first_channel = block_index * block;
            let channels = block.min(shape.channels_out - first_channel);
            for start in (0..flat).step_by(tile_len) {
                let (row, column) = (start / padded_width, start % padded_width);
                let direct = channels == block && column + tile_len <= out_width;
                let (destination, output_stride) = if direct {
                    let offset = first_channel * plane + (band.first_row + row) * out_width;
                    // SAFETY: rows of this band, channels of this block, in the image's output.
                    (unsafe { output.add(offset + column) }, plane)
                } else {
                    (self.tile.as_mut_ptr(), tile_len)
                };
                let tile = Tile {
                    // SAFETY (all three): within the buffers checked above; `stage` left
                    // `tile_len + kernel` values of slack after each staged channel, which
                    // covers the taps of the last tile.
                    input: unsafe { self.input.as_ptr().add(start) },
                    channel_stride: self.channel_stride,
                    row_stride: padded_width,
                    channels_in: shape.channels_in,
                    kernel: shape.kernel,
                    weights: unsafe { packed.as_ptr().add(block_index * block_weights) },
                    bias: unsafe { bias.as_ptr().add(first_channel) },
                    output: destination,
                    output_stride,
                };
                // SAFETY: the ISA was checked available by the caller; a direct tile writes
                // `block` channels × `tile_len` values of one row's valid columns, the others
                // the tile buffer.
                unsafe { kernel.run_tile(&tile) };
                if !direct {
                    // SAFETY: as for `compute`.
                    unsafe {
                        self.scatter(
                            start..(start + tile_len).min(flat),
                            channels,
                            [padded_width, out_width, plane, tile_len],
                            output.add(first_channel * plane + band.first_row * out_width),
                        )
                    };
                }
            }
        }
    }

    /// Copies the valid columns of the tile buffer (flat positions `positions`, the first
    /// `channels` channels, `tile_len` apart) to `output`, the band's first row of its first
    /// channel in planes of `plane` values and rows of `out_width`.
    ///
    /// # Safety
    /// As for [`compute`](Self::compute).
    unsafe fn scatter(
        &self,
        positions: Range<usize>,
        channels: usize,
        [padded_width, out_width, plane, tile_len]: [usize; 4],
        output: *mut f32,
    ) {
        let start = positions.start;
        let mut position = start;
        while position < positions.end {
            let (row, column) = (position / padded_width, position % padded_width);
            let run_end = (position - column + padded_width).min(positions.end);
            let valid = out_width.saturating_sub(column).min(run_end - position);
            for channel in 0..channels {
                let src = &self.tile[channel * tile_len + (position - start)..][..valid];
                // SAFETY: row `row` of the band, valid columns, a channel of this block.
                unsafe {
                    std::ptr::copy_nonoverlapping(
                        src.as_ptr(),
                        output.add(channel * plane + row * out_width + column),
                        valid,
                    )
                };
            }
            position = run_end;
        }
    }
}
