//! A plain row-major H×W×C image buffer, the one image type every crate passes around.

use serde::{Deserialize, Serialize};

/// Row-major, interleaved H×W×C samples: sample `(x, y, c)` is at `(y·W + x)·C + c`.
/// Pixel `(x, y)` has its centre at the continuous coordinate `(x, y)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image<T = f32> {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<T>,
}

/// A one-channel depth map in metres; 0 or a non-finite value means "no depth".
pub type DepthMap = Image<f32>;

/// Errors from building an image out of raw parts.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ImageError {
    #[error(
        "image buffer holds {actual} samples but {width}x{height}x{channels} needs {expected}"
    )]
    SizeMismatch {
        width: usize,
        height: usize,
        channels: usize,
        expected: usize,
        actual: usize,
    },
}

impl<T: Clone + Default> Image<T> {
    /// An image filled with `T::default()` (zero for numbers).
    pub fn new(width: usize, height: usize, channels: usize) -> Self {
        Self::filled(width, height, channels, T::default())
    }
}

impl<T: Clone> Image<T> {
    /// An image with every sample set to `value`.
    pub fn filled(width: usize, height: usize, channels: usize, value: T) -> Self {
        Self {
            width,
            height,
            channels,
            data: vec![value; width * height * channels],
        }
    }
}

impl<T> Image<T> {
    /// Wraps an interleaved buffer; its length must be `width·height·channels`.
    pub fn from_vec(
        width: usize,
        height: usize,
        channels: usize,
        data: Vec<T>,
    ) -> Result<Self, ImageError> {
        let expected = width * height * channels;
        if data.len() != expected {
            return Err(ImageError::SizeMismatch {
                width,
                height,
                channels,
                expected,
                actual: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            channels,
            data,
        })
    }

    /// An image whose sample `(x, y, c)` is `f(x, y, c)`.
    pub fn from_fn(
        width: usize,
        height: usize,
        channels: usize,
        mut f: impl FnMut(usize, usize, usize) -> T,
    ) -> Self {
        let mut data = Vec::with_capacity(width * height * channels);
        for y in 0..height {
            for x in 0..width {
                for c in 0..channels {
                    data.push(f(x, y, c));
                }
            }
        }
        Self {
            width,
            height,
            channels,
            data,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn channels(&self) -> usize {
        self.channels
    }

    /// `(width, height)`.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    pub fn pixel_count(&self) -> usize {
        self.width * self.height
    }

    pub fn data(&self) -> &[T] {
        &self.data
    }

    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    pub fn into_vec(self) -> Vec<T> {
        self.data
    }

    /// Index of sample `(x, y, c)` in [`Image::data`].
    #[inline]
    pub fn index(&self, x: usize, y: usize, c: usize) -> usize {
        debug_assert!(x < self.width && y < self.height && c < self.channels);
        (y * self.width + x) * self.channels + c
    }

    /// All channels of pixel `(x, y)`.
    #[inline]
    pub fn pixel(&self, x: usize, y: usize) -> &[T] {
        let start = self.index(x, y, 0);
        &self.data[start..start + self.channels]
    }

    #[inline]
    pub fn pixel_mut(&mut self, x: usize, y: usize) -> &mut [T] {
        let start = self.index(x, y, 0);
        let channels = self.channels;
        &mut self.data[start..start + channels]
    }

    /// The samples of row `y`, all channels interleaved.
    pub fn row(&self, y: usize) -> &[T] {
        let stride = self.width * self.channels;
        &self.data[y * stride..(y + 1) * stride]
    }

    /// Applies `f` to every sample, giving an image of the same shape.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Image<U> {
        Image {
            width: self.width,
            height: self.height,
            channels: self.channels,
            data: self.data.iter().map(f).collect(),
        }
    }
}

impl<T: Copy> Image<T> {
    /// Sample `(x, y, c)`.
    #[inline]
    pub fn get(&self, x: usize, y: usize, c: usize) -> T {
        self.data[self.index(x, y, c)]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, c: usize, value: T) {
        let i = self.index(x, y, c);
        self.data[i] = value;
    }

    /// Channel `c` alone, as a one-channel image.
    pub fn channel(&self, c: usize) -> Image<T> {
        assert!(
            c < self.channels,
            "channel {c} of a {}-channel image",
            self.channels
        );
        Image {
            width: self.width,
            height: self.height,
            channels: 1,
            data: self
                .data
                .iter()
                .skip(c)
                .step_by(self.channels)
                .copied()
                .collect(),
        }
    }
}

/// True where a depth sample holds a usable depth: finite and positive.
#[inline]
pub fn is_valid_depth(depth: f32) -> bool {
    depth.is_finite() && depth > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indexing_is_row_major_interleaved() {
        let image = Image::from_fn(3, 2, 2, |x, y, c| (100 * y + 10 * x + c) as f32);
        assert_eq!(image.get(2, 1, 1), 121.0);
        assert_eq!(image.pixel(1, 1), &[110.0, 111.0]);
        assert_eq!(
            image.channel(1).data(),
            &[1.0, 11.0, 21.0, 101.0, 111.0, 121.0]
        );
    }

    #[test]
    fn from_vec_rejects_wrong_length() {
        let err = Image::<f32>::from_vec(4, 4, 1, vec![0.0; 15]).unwrap_err();
        assert_eq!(
            err,
            ImageError::SizeMismatch {
                width: 4,
                height: 4,
                channels: 1,
                expected: 16,
                actual: 15
            }
        );
    }

    #[test]
    fn depth_validity() {
        assert!(is_valid_depth(0.5));
        assert!(!is_valid_depth(0.0));
        assert!(!is_valid_depth(f32::NAN));
        assert!(!is_valid_depth(f32::INFINITY));
        assert!(!is_valid_depth(-1.0));
    }
}
