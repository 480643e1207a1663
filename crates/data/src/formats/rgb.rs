//! 8-bit colour images (PNG or JPEG) and 8-bit grayscale masks (PNG).
//!
//! Colour comes in two shapes: [`read_rgb`] gives `Image<f32>` with 3 channels in [0, 1]
//! (`value / 255`, what the networks eat) and [`read_rgb8`] the raw `Image<u8>`. Any PNG/JPEG
//! colour type is converted to RGB (alpha dropped, gray replicated, 16-bit scaled to 8).
//! Writing rounds `value · 255` after clamping to [0, 1], so `k / 255` round-trips bit-exactly
//! through PNG (JPEG is lossy). The encoder follows the extension: `.png`, `.jpg` or `.jpeg`.
//!
//! Masks ([`read_mask`], [`write_mask`]) are one-channel `Image<u8>` written as 8-bit gray PNG;
//! reading converts other colour types to 8-bit luma. In native sequences a dynamic mask marks
//! moving pixels with any non-zero value (written as 255).

use super::raster;
use crate::error::DataError;
use image::{DynamicImage, GrayImage, RgbImage};
use std::path::Path;
use tcod_geometry::Image;

/// Width and height of a PNG or JPEG from its header (the pixels are not decoded).
pub fn image_dimensions(path: impl AsRef<Path>) -> Result<(usize, usize), DataError> {
    raster::dimensions(path.as_ref())
}

/// Reads a colour image as 3 channels in [0, 1].
pub fn read_rgb(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    Ok(read_rgb8(path)?.map(|&v| v as f32 / 255.0))
}

/// Reads a colour image as 3 channels of 8 bits.
pub fn read_rgb8(path: impl AsRef<Path>) -> Result<Image<u8>, DataError> {
    let path = path.as_ref();
    let rgb = raster::decode(path)?.into_rgb8();
    let (width, height) = (rgb.width() as usize, rgb.height() as usize);
    Image::from_vec(width, height, 3, rgb.into_raw())
        .map_err(|e| DataError::invalid(path, e.to_string()))
}

/// Writes 3 channels in [0, 1] as 8-bit colour (values outside are clamped; NaN → 0).
pub fn write_rgb(path: impl AsRef<Path>, image: &Image<f32>) -> Result<(), DataError> {
    write_rgb8(path, &to_rgb8(image))
}

/// The 8-bit image [`write_rgb`] writes: `round(clamp(v, 0, 1) · 255)`, NaN → 0.
pub fn to_rgb8(image: &Image<f32>) -> Image<u8> {
    image.map(|&v| {
        if v.is_nan() {
            0
        } else {
            (v.clamp(0.0, 1.0) * 255.0).round() as u8
        }
    })
}

/// Writes a 3-channel 8-bit image as PNG or JPEG (from the extension).
pub fn write_rgb8(path: impl AsRef<Path>, image: &Image<u8>) -> Result<(), DataError> {
    let path = path.as_ref();
    if image.channels() != 3 {
        return Err(DataError::unsupported(
            path,
            format!("colour images have 3 channels, got {}", image.channels()),
        ));
    }
    let format = raster::format_for(path)?;
    let buffer = RgbImage::from_raw(
        image.width() as u32,
        image.height() as u32,
        image.data().to_vec(),
    )
    .ok_or_else(|| DataError::invalid(path, "image too large"))?;
    raster::save(path, &DynamicImage::ImageRgb8(buffer), format)
}

/// Reads an 8-bit mask (one channel).
pub fn read_mask(path: impl AsRef<Path>) -> Result<Image<u8>, DataError> {
    let path = path.as_ref();
    let gray = raster::decode(path)?.into_luma8();
    let (width, height) = (gray.width() as usize, gray.height() as usize);
    Image::from_vec(width, height, 1, gray.into_raw())
        .map_err(|e| DataError::invalid(path, e.to_string()))
}

/// Writes a one-channel 8-bit mask as a gray PNG.
pub fn write_mask(path: impl AsRef<Path>, mask: &Image<u8>) -> Result<(), DataError> {
    let path = path.as_ref();
    if mask.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("masks have one channel, got {}", mask.channels()),
        ));
    }
    let buffer = GrayImage::from_raw(
        mask.width() as u32,
        mask.height() as u32,
        mask.data().to_vec(),
    )
    .ok_or_else(|| DataError::invalid(path, "image too large"))?;
    raster::save(
        path,
        &DynamicImage::ImageLuma8(buffer),
        image::ImageFormat::Png,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Image<f32> {
        Image::from_fn(9, 6, 3, |x, y, c| {
            ((x * 29 + y * 41 + c * 97) % 256) as f32 / 255.0
        })
    }

    #[test]
    fn png_colour_round_trips_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.png");
        let image = ramp();
        write_rgb(&path, &image).unwrap();
        let back = read_rgb(&path).unwrap();
        assert_eq!(back.size(), (9, 6));
        assert_eq!(back.channels(), 3);
        let bits = |i: &Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&image));
        assert_eq!(read_rgb8(&path).unwrap(), to_rgb8(&image));
    }

    #[test]
    fn jpeg_is_close_and_clamping_is_applied() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.JPG");
        let flat = Image::from_fn(16, 16, 3, |_, _, c| [0.2f32, 0.5, 0.8][c]);
        write_rgb(&path, &flat).unwrap();
        let back = read_rgb(&path).unwrap();
        assert!(back
            .data()
            .iter()
            .zip(flat.data())
            .all(|(a, b)| (a - b).abs() < 3.0 / 255.0));
        let wild = Image::from_vec(1, 1, 3, vec![-1.0, 2.0, f32::NAN]).unwrap();
        assert_eq!(to_rgb8(&wild).data(), &[0, 255, 0]);
        let err = write_rgb(dir.path().join("c.bmp"), &flat).unwrap_err();
        assert!(matches!(err, DataError::Unsupported { .. }));
    }

    #[test]
    fn masks_round_trip_and_wrong_channel_counts_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.png");
        let mask = Image::from_fn(11, 4, 1, |x, y, _| {
            if (x + y) % 3 == 0 {
                255u8
            } else {
                (x * 7) as u8
            }
        });
        write_mask(&path, &mask).unwrap();
        assert_eq!(read_mask(&path).unwrap(), mask);
        let err = write_mask(&path, &Image::<u8>::new(2, 2, 3)).unwrap_err();
        assert!(matches!(err, DataError::Unsupported { .. }));
        let err = read_rgb(dir.path().join("missing.png")).unwrap_err();
        assert!(matches!(err, DataError::Io { .. }));
        assert!(err.to_string().contains("missing.png"));
    }
}
