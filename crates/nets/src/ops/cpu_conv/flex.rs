//! The seam between burn on burn-flex and this module's kernels ([`conv2d`],
//! the max-pool and bilinear resizing): the inputs and weights are read in place from the flex
//! tensors' storage, and each output vector becomes a flex tensor without a copy.
//!
//! Anything else is handed back: a tensor on another backend or tracked by autodiff (training on
//! flex takes [`crate::ops::train_conv`] and [`crate::ops::train_resize`], which wrap these
//! kernels and their gradients as autodiff operations), a dtype other than f32, a stride,
//! dilation, group count, kernel or padding the kernel does not cover.

// `Err` hands the caller's tensor back untouched for burn to run; boxing it would cost an
// allocation per layer for nothing.
#![allow(clippy::result_large_err)]

use std::sync::atomic::{AtomicU8, Ordering};

use burn::nn::conv::Conv2d;
use burn::tensor::{Bytes, DType, Shape, Tensor};
use burn_flex::{Flex, FlexTensor, Layout};

use super::{conv2d, resample, ConvShape, Padding};
use crate::ops::conv::own_padding;

/// 0: not decided yet (read `TCOD_CPU_CONV`), 1: on, 2: off.
static STATE: AtomicU8 = AtomicU8::new(0);

/// The environment variable that turns these kernels off (`off`, `0`, `burn`): every
/// convolution, pool and resize then runs burn's, for comparisons within one build.
pub const SWITCH_VARIABLE: &str = "TCOD_CPU_CONV";

/// Whether convolutions, pools and resizes on burn-flex use this module's kernels (default:
/// yes, unless `TCOD_CPU_CONV` says `off`, `0` or `burn`).
pub fn is_enabled() -> bool {
    match STATE.load(Ordering::Relaxed) {
        1 => true,
        2 => false,
        _ => {
            let off = std::env::var(SWITCH_VARIABLE).is_ok_and(|value| {
                matches!(
                    value.trim().to_ascii_lowercase().as_str(),
                    "off" | "0" | "burn"
                )
            });
            STATE.store(if off { 2 } else { 1 }, Ordering::Relaxed);
            if !off {
                super::allocator::retain_freed_memory();
            }
            !off
        }
    }
}

/// Turns the kernel on or off for the whole process (benchmarks, tests of the burn path).
pub fn set_enabled(enabled: bool) {
    if enabled {
        super::allocator::retain_freed_memory();
    }
    STATE.store(if enabled { 1 } else { 2 }, Ordering::Relaxed);
}

/// The f32 storage of a flex tensor, contiguous (a view is copied), or `None` when the
/// tensor is not an untracked f32 flex tensor.
fn flex_f32<const D: usize>(tensor: Tensor<D>) -> Option<FlexTensor> {
    let primitive = tensor.try_into_primitive::<Flex>().ok()?;
    if primitive.dtype() != DType::F32 {
        return None;
    }
    Some(contiguous(primitive))
}

/// `tensor` with contiguous storage (a view is copied, anything else passed through).
pub(crate) fn contiguous(tensor: FlexTensor) -> FlexTensor {
    if tensor.as_slice::<f32>().is_some() {
        tensor
    } else {
        tensor.to_contiguous()
    }
}

/// The values of a contiguous f32 flex tensor, as [`contiguous`] leaves it.
pub(crate) fn values(tensor: &FlexTensor) -> &[f32] {
    tensor
        .as_slice::<f32>()
        .expect("contiguous() leaves an f32 tensor contiguous")
}

/// A flex tensor of `dims` owning `values` (no copy).
pub(crate) fn owned(values: Vec<f32>, dims: &[usize]) -> FlexTensor {
    FlexTensor::new(
        Bytes::from_elems(values),
        Layout::contiguous(Shape::from(dims.to_vec())),
        DType::F32,
    )
}

/// `conv` applied to `x`, after one pixel of reflection padding when `reflect` (then the conv
/// must have no padding of its own) or with the conv's own zero padding otherwise, through
/// [`conv2d`] when the kernel is enabled, `x` and the weights are untracked f32 tensors on
/// burn-flex and the layer is one it covers; otherwise `Err(x)`, untouched, for burn to run.
pub fn try_conv2d(conv: &Conv2d, x: Tensor<4>, reflect: bool) -> Result<Tensor<4>, Tensor<4>> {
    let [batch, channels_in, height, width] = x.dims();
    let [kernel_h, kernel_w] = conv.kernel_size;
    let supported = is_enabled()
        && conv.stride == [1, 1]
        && conv.dilation == [1, 1]
        && conv.groups == 1
        && kernel_h == kernel_w;
    if !supported {
        return Err(x);
    }
    let padding = match (reflect, own_padding(conv)) {
        (true, Some(0)) => Padding::Reflect1,
        (false, Some(pixels)) => Padding::Zero(pixels),
        _ => return Err(x),
    };
    let [channels_out, weight_in, _, _] = conv.weight.dims();
    if weight_in != channels_in {
        return Err(x);
    }
    let Some(input) = flex_f32(x.clone()) else {
        return Err(x);
    };
    let Some(weight) = flex_f32(conv.weight.val()) else {
        return Err(x);
    };
    let bias = match &conv.bias {
        Some(bias) => match flex_f32(bias.val()) {
            Some(bias) => Some(bias),
            None => return Err(x),
        },
        None => None,
    };
    let shape = ConvShape {
        batch,
        channels_in,
        height,
        width,
        channels_out,
        kernel: kernel_h,
        padding,
    };
    fn slice(tensor: &FlexTensor) -> &[f32] {
        tensor
            .as_slice::<f32>()
            .expect("flex_f32 returns contiguous f32 tensors")
    }
    let Ok(output) = conv2d(
        &shape,
        slice(&input),
        slice(&weight),
        bias.as_ref().map(slice),
    ) else {
        return Err(x);
    };
    let [out_height, out_width] = shape.output_size();
    Ok(from_vec(
        output,
        [batch, channels_out, out_height, out_width],
    ))
}

/// A flex tensor of `dims` owning `values` (no copy).
fn from_vec(values: Vec<f32>, dims: [usize; 4]) -> Tensor<4> {
    Tensor::from_primitive::<Flex>(owned(values, &dims))
}

/// Runs `op` on the planes of `x` (`op(values, planes, height, width)`) when the CPU kernels
/// are enabled and `x` is an untracked f32 flex tensor; `Err(x)` otherwise.
fn on_planes(
    x: Tensor<4>,
    out_size: [usize; 2],
    op: impl FnOnce(&[f32], usize, usize, usize) -> Vec<f32>,
) -> Result<Tensor<4>, Tensor<4>> {
    let [batch, channels, height, width] = x.dims();
    if !is_enabled() || batch * channels * height * width == 0 {
        return Err(x);
    }
    let Some(input) = flex_f32(x.clone()) else {
        return Err(x);
    };
    let values = input
        .as_slice::<f32>()
        .expect("flex_f32 returns contiguous f32 tensors");
    let output = op(values, batch * channels, height, width);
    Ok(from_vec(
        output,
        [batch, channels, out_size[0], out_size[1]],
    ))
}

/// [`resample::max_pool3_stride2`] on an untracked flex tensor, `Err(x)` for burn otherwise.
pub fn try_max_pool(x: Tensor<4>) -> Result<Tensor<4>, Tensor<4>> {
    let [_, _, height, width] = x.dims();
    let size = [
        resample::pool_size(height.max(1)),
        resample::pool_size(width.max(1)),
    ];
    on_planes(x, size, resample::max_pool3_stride2)
}

/// [`resample::resize_bilinear`] to `size` on an untracked flex tensor, `Err(x)` otherwise.
pub fn try_resize_bilinear(
    x: Tensor<4>,
    size: [usize; 2],
    align_corners: bool,
) -> Result<Tensor<4>, Tensor<4>> {
    on_planes(x, size, |values, planes, height, width| {
        resample::resize_bilinear(values, planes, height, width, size, align_corners)
    })
}
