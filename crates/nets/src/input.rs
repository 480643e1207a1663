//! What the networks see (docs/method.md §1): inverse depth, planar colour, and sizes padded to a
//! multiple of 16 by edge replication (split evenly, the odd pixel right/bottom), cropped back
//! after the forward pass.

use burn::tensor::ops::PadMode;
use burn::tensor::{Device, Tensor, TensorData};
use tcod_geometry::is_valid_depth;

use crate::error::NetError;

/// Both U-Nets pool four times: sizes must be multiples of 2⁴.
pub const SIZE_MULTIPLE: usize = 16;

/// Depths below this are clamped before inversion (docs/method.md §1).
pub const MIN_DEPTH: f32 = 1e-4;

/// Inverse depths above this are treated as invalid and become 0 (docs/method.md §1, release).
pub const MAX_INVERSE_DEPTH: f32 = 1e3;

/// `1/max(d, 1e-4)`, and 0 where `d` is invalid (not finite, ≤ 0) or `1/d > 1e3`.
#[inline]
pub fn inverse_depth(depth: f32) -> f32 {
    if !is_valid_depth(depth) {
        return 0.0;
    }
    let inverse = 1.0 / depth.max(MIN_DEPTH);
    if inverse > MAX_INVERSE_DEPTH {
        0.0
    } else {
        inverse
    }
}

/// [`inverse_depth`] of every sample.
pub fn inverse_depth_map(depth: &[f32]) -> Vec<f32> {
    depth.iter().map(|&d| inverse_depth(d)).collect()
}

/// Interleaved H×W×C to planar C×H×W.
pub fn hwc_to_chw(data: &[f32], width: usize, height: usize, channels: usize) -> Vec<f32> {
    let pixels = width * height;
    let mut planar = vec![0.0; data.len()];
    for (pixel, values) in data.chunks_exact(channels).enumerate() {
        for (channel, &value) in values.iter().enumerate() {
            planar[channel * pixels + pixel] = value;
        }
    }
    planar
}

/// Pixels added on each side of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Padding {
    /// Rows added above.
    pub top: usize,
    /// Rows added below.
    pub bottom: usize,
    /// Columns added on the left.
    pub left: usize,
    /// Columns added on the right.
    pub right: usize,
}

impl Padding {
    /// The padding that brings `height × width` to the next multiples of `multiple`, split as
    /// evenly as possible with the odd pixel at the bottom/right.
    pub fn to_multiple(height: usize, width: usize, multiple: usize) -> Self {
        let split = |size: usize| {
            let total = size.div_ceil(multiple) * multiple - size;
            (total / 2, total - total / 2)
        };
        let (top, bottom) = split(height);
        let (left, right) = split(width);
        Self {
            top,
            bottom,
            left,
            right,
        }
    }

    /// Whether nothing is added.
    pub fn is_zero(&self) -> bool {
        *self == Self::default()
    }
}

/// Replicates the edge pixels of `[N,C,H,W]` outwards by `padding`.
pub fn pad_edge(x: Tensor<4>, padding: Padding) -> Tensor<4> {
    if padding.is_zero() {
        return x;
    }
    x.pad(
        (padding.left, padding.right, padding.top, padding.bottom),
        PadMode::Edge,
    )
}

/// Undoes [`pad_edge`]: the `height × width` window of the original image.
pub fn crop(x: Tensor<4>, padding: Padding, height: usize, width: usize) -> Tensor<4> {
    if padding.is_zero() {
        return x;
    }
    let [batch, channels, _, _] = x.dims();
    x.slice([
        0..batch,
        0..channels,
        padding.top..padding.top + height,
        padding.left..padding.left + width,
    ])
}

/// One frame's size and its padding: turns host images into padded network inputs and the
/// network's output back into an H×W host image.
#[derive(Debug, Clone, Copy)]
pub struct PaddedFrame {
    /// The frame's width in pixels, before padding.
    pub width: usize,
    /// The frame's height in pixels, before padding.
    pub height: usize,
    /// The padding to multiples of [`SIZE_MULTIPLE`].
    pub padding: Padding,
}

impl PaddedFrame {
    /// The frame of size `width × height`; fails if either is 0.
    pub fn new(width: usize, height: usize) -> Result<Self, NetError> {
        if width == 0 || height == 0 {
            return Err(NetError::InvalidInput(format!(
                "image size {width}×{height} is empty"
            )));
        }
        Ok(Self {
            width,
            height,
            padding: Padding::to_multiple(height, width, SIZE_MULTIPLE),
        })
    }

    fn check_len(&self, data: &[f32], channels: usize, what: &str) -> Result<(), NetError> {
        let expected = self.width * self.height * channels;
        if data.len() != expected {
            return Err(NetError::InvalidInput(format!(
                "{what}: {} values, but a {}×{} image with {channels} channel(s) has {expected}",
                data.len(),
                self.width,
                self.height
            )));
        }
        Ok(())
    }

    fn padded_tensor(&self, planar: Vec<f32>, channels: usize, device: &Device) -> Tensor<4> {
        let data = TensorData::new(planar, [1, channels, self.height, self.width]);
        pad_edge(Tensor::from_data(data, device), self.padding)
    }

    /// Depth in metres (H×W) → padded inverse depth `[1,1,H',W']`.
    pub fn inverse_depth_tensor(
        &self,
        depth_m: &[f32],
        what: &str,
        device: &Device,
    ) -> Result<Tensor<4>, NetError> {
        self.check_len(depth_m, 1, what)?;
        Ok(self.padded_tensor(inverse_depth_map(depth_m), 1, device))
    }

    /// Colour H×W×3 in [0, 1] → padded `[1,3,H',W']`.
    pub fn rgb_tensor(
        &self,
        rgb_hwc: &[f32],
        what: &str,
        device: &Device,
    ) -> Result<Tensor<4>, NetError> {
        self.check_len(rgb_hwc, 3, what)?;
        Ok(self.padded_tensor(hwc_to_chw(rgb_hwc, self.width, self.height, 3), 3, device))
    }

    /// A padded one-channel output `[1,1,H',W']` → its H×W values, row-major.
    pub fn read_back(&self, output: Tensor<4>) -> Result<Vec<f32>, NetError> {
        tensor_to_vec(crop(output, self.padding, self.height, self.width))
    }
}

/// Checks that `x` is `[batch, channels, H, W]` with the given batch and channel counts and
/// returns its `[H, W]`.
pub fn check_input(
    x: &Tensor<4>,
    name: &str,
    batch: usize,
    channels: usize,
) -> Result<[usize; 2], NetError> {
    let [n, c, height, width] = x.dims();
    if n != batch || c != channels {
        return Err(NetError::InvalidInput(format!(
            "`{name}` is {n}×{c}×{height}×{width}, expected {batch}×{channels}×H×W"
        )));
    }
    if height == 0 || width == 0 {
        return Err(NetError::InvalidInput(format!("`{name}` is empty")));
    }
    Ok([height, width])
}

/// Edge-pads `x` to multiples of 16 and returns it with the padding used.
pub fn pad_to_multiple(x: Tensor<4>) -> (Tensor<4>, Padding) {
    let [_, _, height, width] = x.dims();
    let padding = Padding::to_multiple(height, width, SIZE_MULTIPLE);
    (pad_edge(x, padding), padding)
}

/// The values of a float tensor, row-major, on the host.
pub fn tensor_to_vec<const D: usize>(tensor: Tensor<D>) -> Result<Vec<f32>, NetError> {
    tensor
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .map_err(|error| NetError::Backend(format!("{error:?}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_depth_follows_the_spec() {
        assert_eq!(inverse_depth(2.0), 0.5);
        assert_eq!(inverse_depth(0.0), 0.0);
        assert_eq!(inverse_depth(-1.0), 0.0);
        assert_eq!(inverse_depth(f32::NAN), 0.0);
        assert_eq!(inverse_depth(f32::INFINITY), 0.0);
        // 1/d above 1e3 is invalid; below it is kept.
        assert_eq!(inverse_depth(5e-4), 0.0);
        assert_eq!(inverse_depth(0.0025), 400.0);
    }

    #[test]
    fn padding_splits_evenly_with_the_odd_pixel_last() {
        let padding = Padding::to_multiple(70, 100, 16);
        // 70 → 80 (10 = 5 + 5), 100 → 112 (12 = 6 + 6).
        assert_eq!((padding.top, padding.bottom), (5, 5));
        assert_eq!((padding.left, padding.right), (6, 6));
        let padding = Padding::to_multiple(33, 17, 16);
        // 33 → 48 (15 = 7 + 8), 17 → 32 (15 = 7 + 8).
        assert_eq!((padding.top, padding.bottom), (7, 8));
        assert_eq!((padding.left, padding.right), (7, 8));
        assert!(Padding::to_multiple(64, 96, 16).is_zero());
    }

    #[test]
    fn edge_padding_replicates_and_crop_restores() {
        let device = Device::flex();
        let (height, width) = (3, 2);
        let values: Vec<f32> = (0..6).map(|v| v as f32).collect();
        let x = Tensor::<4>::from_data(
            TensorData::new(values.clone(), [1, 1, height, width]),
            &device,
        );
        let padding = Padding {
            top: 1,
            bottom: 2,
            left: 1,
            right: 0,
        };
        let padded = pad_edge(x, padding);
        assert_eq!(padded.dims(), [1, 1, 6, 3]);
        let data = tensor_to_vec(padded.clone()).unwrap();
        // First padded row replicates the first image row, its first column the first column.
        assert_eq!(&data[0..3], &[0.0, 0.0, 1.0]);
        assert_eq!(&data[15..18], &[4.0, 4.0, 5.0]);
        assert_eq!(
            tensor_to_vec(crop(padded, padding, height, width)).unwrap(),
            values
        );
    }

    #[test]
    fn hwc_becomes_planar() {
        let hwc = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        assert_eq!(
            hwc_to_chw(&hwc, 2, 1, 3),
            vec![1.0, 4.0, 2.0, 5.0, 3.0, 6.0]
        );
    }

    #[test]
    fn wrong_lengths_are_reported() {
        let frame = PaddedFrame::new(4, 3).unwrap();
        let error = frame
            .rgb_tensor(&[0.0; 12], "rgb", &Device::flex())
            .unwrap_err();
        assert!(error.to_string().contains("rgb: 12 values"), "{error}");
    }
}
