//! The input gradient of a convolution, for training on the CPU: the forward kernel run on the
//! output gradient.
//!
//! For a stride-1 convolution, `dX̃ = dY ⋆ W̃` with `W̃[c][o][ky][kx] = W[o][c][k−1−ky][k−1−kx]` (the
//! filters transposed and turned by 180°) and `k − 1` zeros around `dY`: a forward convolution
//! with `out` input and `in` output channels. With zero padding `p` the `p` outer rows and
//! columns of `dX̃` are never needed, so the padding becomes `k − 1 − p` and the result is `dX`
//! itself. With one pixel of reflection, `dX̃` is the gradient of the padded input; each padded
//! pixel's gradient is then added to the pixel it was copied from (`fold_reflection`).
//!
//! Being [`conv2d`](super::conv2d) on other operands, it inherits its exactness: the same bits on
//! every instruction set and thread count.

use rayon::prelude::*;

use super::stage::Border;
use super::{conv2d_with, ConvError, ConvShape, Isa, Padding};

/// `dX` of the convolution `shape` with `weight` (`[out][in][k][k]`) for the output gradient
/// `grad_output` (`[batch, out, height', width']`), on the best code this CPU runs.
pub fn input_gradient(
    shape: &ConvShape,
    weight: &[f32],
    grad_output: &[f32],
) -> Result<Vec<f32>, ConvError> {
    input_gradient_with(Isa::detect(), shape, weight, grad_output)
}

/// [`input_gradient`] on a chosen instruction set (the same bits whichever runs).
pub fn input_gradient_with(
    isa: Isa,
    shape: &ConvShape,
    weight: &[f32],
    grad_output: &[f32],
) -> Result<Vec<f32>, ConvError> {
    let (input_len, _, output_len) = shape.lengths();
    shape.check(input_len, weight.len(), None)?;
    if grad_output.len() != output_len {
        return Err(ConvError::Length {
            what: "the output gradient",
            got: grad_output.len(),
            expected: output_len,
        });
    }
    let k = shape.kernel;
    let pad = shape.padding.pixels();
    if pad >= k {
        // Every output then reads padding only at some border; the networks have none.
        return Err(ConvError::PaddingBeyondKernel {
            padding: pad,
            kernel: k,
        });
    }
    let [out_height, out_width] = shape.output_size();
    let transposed = turned_transpose(shape, weight);
    let backward = |padding| ConvShape {
        batch: shape.batch,
        channels_in: shape.channels_out,
        height: out_height,
        width: out_width,
        channels_out: shape.channels_in,
        kernel: k,
        padding,
    };
    match shape.padding {
        Padding::Zero(pixels) => conv2d_with(
            isa,
            &backward(Padding::Zero(k - 1 - pixels)),
            grad_output,
            &transposed,
            None,
        ),
        Padding::Reflect1 => {
            let padded = conv2d_with(
                isa,
                &backward(Padding::Zero(k - 1)),
                grad_output,
                &transposed,
                None,
            )?;
            Ok(fold_reflection(shape, &padded))
        }
    }
}

/// `W̃[c][o][ky][kx] = W[o][c][k−1−ky][k−1−kx]`.
fn turned_transpose(shape: &ConvShape, weight: &[f32]) -> Vec<f32> {
    let k = shape.kernel;
    let taps = k * k;
    let mut turned = vec![0.0; weight.len()];
    for o in 0..shape.channels_out {
        for c in 0..shape.channels_in {
            let source = &weight[(o * shape.channels_in + c) * taps..][..taps];
            let target = &mut turned[(c * shape.channels_out + o) * taps..][..taps];
            for (tap, value) in target.iter_mut().enumerate() {
                *value = source[taps - 1 - tap];
            }
        }
    }
    turned
}

/// The gradient of the unpadded input from that of the one-pixel reflection-padded input
/// (`[batch, in, height + 2, width + 2]`): every padded pixel adds to its source, row by row
/// of the padded image (a fixed order within each plane, so the result does not depend on
/// threads). Planes are split over threads: on one, the fold of Θ's 72-channel layer at batch
/// 4, 128² was a tenth of its input gradient's time.
fn fold_reflection(shape: &ConvShape, padded: &[f32]) -> Vec<f32> {
    let (height, width) = (shape.height, shape.width);
    let (padded_height, padded_width) = (height + 2, width + 2);
    let border = Border::new(Padding::Reflect1, height, width);
    let source = |index: usize, size: usize| {
        border
            .source(index as isize - 1, size)
            .expect("reflection has a source for every padded index")
    };
    let rows: Vec<usize> = (0..padded_height).map(|y| source(y, height)).collect();
    let columns: Vec<usize> = (0..padded_width).map(|x| source(x, width)).collect();
    let planes = shape.batch * shape.channels_in;
    let plane = height * width;
    let padded_plane = padded_height * padded_width;
    debug_assert_eq!(planes * padded_plane, padded.len());
    let mut folded = vec![0.0f32; planes * plane];
    let planes_per_task = (1usize << 15).div_ceil(padded_plane);
    folded
        .par_chunks_mut(planes_per_task * plane)
        .zip(padded.par_chunks(planes_per_task * padded_plane))
        .for_each(|(targets, sources)| {
            for (target, plane_in) in targets
                .chunks_exact_mut(plane)
                .zip(sources.chunks_exact(padded_plane))
            {
                fold_plane(plane_in, (&rows, &columns), width, target);
            }
        });
    folded
}

/// One plane of [`fold_reflection`]: `rows` and `columns` give each padded row's and column's
/// source. A plain function: loops written inside the parallel iterator's closure can compile
/// to far slower code (`train_activation` measured it).
fn fold_plane(
    plane_in: &[f32],
    (rows, columns): (&[usize], &[usize]),
    width: usize,
    target: &mut [f32],
) {
    let padded_width = width + 2;
    for (row, &y) in plane_in.chunks_exact(padded_width).zip(rows) {
        let target_row = &mut target[y * width..(y + 1) * width];
        // Interior columns map to themselves: a shifted add; then the two borders.
        for (sum, value) in target_row.iter_mut().zip(&row[1..=width]) {
            *sum += value;
        }
        target_row[columns[0]] += row[0];
        target_row[columns[padded_width - 1]] += row[padded_width - 1];
    }
}
