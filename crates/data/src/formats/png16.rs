//! Depth as a 16-bit grayscale PNG in millimetres (ScanNet, most RGB-D sensors).
//!
//! Reading: `metres = mm / 1000` (computed in f32), and 0 stays 0 = invalid. Only 16-bit
//! grayscale PNGs are read; an 8-bit PNG has no millimetre meaning and is `Unsupported`.
//! Writing: `mm = round(metres · 1000)`; invalid depth (0, negative, non-finite) is written as 0.
//! Depth that does not fit (≥ 65.5355 m, or so close to 0 that it rounds to 0 mm) is an error
//! rather than silently clamped: choose EXR or npy for such data.

use super::raster;
use crate::error::DataError;
use image::{DynamicImage, ImageBuffer, ImageFormat, Luma};
use std::path::Path;
use tcod_geometry::{is_valid_depth, Image};

/// Reads a 16-bit millimetre PNG as depth in metres (one channel; 0 = invalid).
pub fn read_png16_depth(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let millimetres = read_png16(path)?;
    Ok(millimetres.map(|&mm| mm as f32 / 1000.0))
}

/// Reads a 16-bit grayscale PNG as raw values.
pub fn read_png16(path: impl AsRef<Path>) -> Result<Image<u16>, DataError> {
    let path = path.as_ref();
    let decoded = raster::decode(path)?;
    let DynamicImage::ImageLuma16(buffer) = decoded else {
        // Say what the file really is: the decoder reads JPEGs whatever the name says.
        let is_jpeg = super::io::read_bytes(path).is_ok_and(|b| b.starts_with(&[0xff, 0xd8]));
        let kind = if is_jpeg { "JPEG" } else { "PNG" };
        return Err(DataError::unsupported(
            path,
            format!(
                "a {:?} {kind} image; millimetre depth must be a 16-bit grayscale PNG",
                decoded.color()
            ),
        ));
    };
    let (width, height) = (buffer.width() as usize, buffer.height() as usize);
    Image::from_vec(width, height, 1, buffer.into_raw())
        .map_err(|e| DataError::invalid(path, e.to_string()))
}

/// Writes depth in metres as a 16-bit millimetre PNG (invalid depth → 0).
pub fn write_png16_depth(path: impl AsRef<Path>, depth: &Image<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    if depth.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("depth has one channel, got {}", depth.channels()),
        ));
    }
    let mut millimetres = Vec::with_capacity(depth.pixel_count());
    for (i, &metres) in depth.data().iter().enumerate() {
        if !is_valid_depth(metres) {
            millimetres.push(0);
            continue;
        }
        let mm = (metres * 1000.0).round();
        if !(1.0..=u16::MAX as f32).contains(&mm) {
            return Err(DataError::unsupported(
                path,
                format!(
                    "depth {metres} m at pixel ({}, {}) does not fit a 16-bit millimetre PNG (1 mm to 65.535 m)",
                    i % depth.width(),
                    i / depth.width()
                ),
            ));
        }
        millimetres.push(mm as u16);
    }
    let image = Image::from_vec(depth.width(), depth.height(), 1, millimetres)
        .expect("one value per pixel");
    write_png16(path, &image)
}

/// Writes raw 16-bit grayscale values as a PNG.
pub fn write_png16(path: impl AsRef<Path>, image: &Image<u16>) -> Result<(), DataError> {
    let path = path.as_ref();
    if image.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("16-bit PNG of one channel, got {}", image.channels()),
        ));
    }
    let buffer: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(
        image.width() as u32,
        image.height() as u32,
        image.data().to_vec(),
    )
    .ok_or_else(|| DataError::invalid(path, "image too large for PNG"))?;
    raster::save(path, &DynamicImage::ImageLuma16(buffer), ImageFormat::Png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn millimetre_depth_round_trips_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        let depth = Image::from_fn(7, 5, 1, |x, y, _| {
            if x == 2 && y == 3 {
                0.0
            } else {
                (1 + 997 * x + 13_001 * y) as f32 / 1000.0
            }
        });
        write_png16_depth(&path, &depth).unwrap();
        let raw = read_png16(&path).unwrap();
        assert_eq!(raw.get(1, 4, 0), 997 + 4 * 13_001 + 1);
        assert_eq!(raw.get(2, 3, 0), 0);
        let back = read_png16_depth(&path).unwrap();
        let bits = |i: &Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&depth));
    }

    #[test]
    fn invalid_depth_becomes_zero_and_out_of_range_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        let depth = Image::from_vec(3, 1, 1, vec![f32::NAN, -1.0, 2.5]).unwrap();
        write_png16_depth(&path, &depth).unwrap();
        assert_eq!(read_png16_depth(&path).unwrap().data(), &[0.0, 0.0, 2.5]);
        let far = Image::from_vec(1, 1, 1, vec![70.0f32]).unwrap();
        let err = write_png16_depth(&path, &far).unwrap_err();
        assert!(matches!(err, DataError::Unsupported { .. }), "{err}");
    }

    #[test]
    fn eight_bit_png_truncation_and_bad_magic_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gray8.png");
        image::GrayImage::new(4, 4).save(&path).unwrap();
        assert!(matches!(
            read_png16_depth(&path).unwrap_err(),
            DataError::Unsupported { .. }
        ));

        let good = dir.path().join("good.png");
        write_png16(&good, &Image::filled(16, 16, 1, 1234u16)).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let cut = dir.path().join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_png16_depth(&cut).unwrap_err();
        assert!(matches!(err, DataError::Decode { .. }), "{err}");
        assert!(err.to_string().contains("cut.png"));

        let junk = dir.path().join("junk.png");
        std::fs::write(&junk, b"definitely not an image").unwrap();
        assert!(matches!(
            read_png16_depth(&junk).unwrap_err(),
            DataError::BadMagic { .. }
        ));
    }
}
