//! Middlebury `.flo` optical flow: the float32 tag 202021.25 ("PIEH"), int32 width, int32
//! height, then width·height pairs of float32 (u, v) in row-major order, all little-endian.
//!
//! Flow is an `Image<f32>` with 2 channels (u = x displacement, v = y displacement, pixels).
//! Values above 10⁹ mark unknown flow in Middlebury files; they are passed through unchanged.

use super::io::{push_f32_le, read_bytes, sample_count, write_bytes, Cursor, Endian};
use crate::error::DataError;
use std::path::Path;
use tcod_geometry::Image;

/// The tag that opens `.flo`, `.dpt` and `.cam` files.
pub const SINTEL_TAG: f32 = 202021.25;

/// Reads a `.flo` file as a 2-channel image.
pub fn read_flo(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let path = path.as_ref();
    decode_tagged_image(path, &read_bytes(path)?, 2, "Middlebury .flo")
}

/// Writes a 2-channel image as a `.flo` file.
pub fn write_flo(path: impl AsRef<Path>, flow: &Image<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    if flow.channels() != 2 {
        return Err(DataError::unsupported(
            path,
            format!("flow has 2 channels, got {}", flow.channels()),
        ));
    }
    write_bytes(path, &encode_tagged_image(path, flow)?)
}

/// The layout `.flo` and `.dpt` share: tag, i32 width, i32 height, f32 samples.
pub(crate) fn encode_tagged_image(path: &Path, image: &Image<f32>) -> Result<Vec<u8>, DataError> {
    let width = i32::try_from(image.width())
        .map_err(|_| DataError::unsupported(path, "width exceeds i32"))?;
    let height = i32::try_from(image.height())
        .map_err(|_| DataError::unsupported(path, "height exceeds i32"))?;
    let mut out = Vec::with_capacity(12 + image.data().len() * 4);
    out.extend_from_slice(&SINTEL_TAG.to_le_bytes());
    out.extend_from_slice(&width.to_le_bytes());
    out.extend_from_slice(&height.to_le_bytes());
    push_f32_le(&mut out, image.data());
    Ok(out)
}

/// Checks the tag at the start of a Sintel-family file.
pub(crate) fn read_tag(
    cursor: &mut Cursor,
    bytes: &[u8],
    format: &'static str,
) -> Result<(), DataError> {
    let path = cursor.path_buf();
    let bad_magic = || DataError::BadMagic {
        path: path.clone(),
        format,
        expected: "float32 tag 202021.25 (\"PIEH\")".into(),
        found: super::npy::printable_prefix(bytes, 4),
    };
    let tag = cursor.f32(Endian::Little).map_err(|_| bad_magic())?;
    if tag != SINTEL_TAG {
        return Err(bad_magic());
    }
    Ok(())
}

pub(crate) fn decode_tagged_image(
    path: &Path,
    bytes: &[u8],
    channels: usize,
    format: &'static str,
) -> Result<Image<f32>, DataError> {
    let mut cursor = Cursor::new(path, bytes);
    read_tag(&mut cursor, bytes, format)?;
    let width = cursor.i32_le()?;
    let height = cursor.i32_le()?;
    if width <= 0 || height <= 0 {
        return Err(DataError::bad_header(
            path,
            format!("image size {width}x{height} is not positive"),
        ));
    }
    let (width, height) = (width as usize, height as usize);
    let count = sample_count(width, height, channels).ok_or_else(|| {
        DataError::bad_header(path, format!("image size {width}x{height} overflows"))
    })?;
    let data = cursor.f32_vec(count, Endian::Little)?;
    cursor.expect_end()?;
    Image::from_vec(width, height, channels, data)
        .map_err(|e| DataError::invalid(path, e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_round_trips_bit_exactly_with_the_documented_layout() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.flo");
        let flow = Image::from_fn(4, 3, 2, |x, y, c| {
            if c == 0 {
                x as f32 - 0.25
            } else {
                -(y as f32) * 1e-7
            }
        });
        write_flo(&path, &flow).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..4], b"PIEH");
        assert_eq!(i32::from_le_bytes(bytes[4..8].try_into().unwrap()), 4);
        assert_eq!(i32::from_le_bytes(bytes[8..12].try_into().unwrap()), 3);
        // pixel (1, 0): u then v
        assert_eq!(f32::from_le_bytes(bytes[20..24].try_into().unwrap()), 0.75);
        let back = read_flo(&path).unwrap();
        let bits = |i: &Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(back.channels(), 2);
        assert_eq!(bits(&back), bits(&flow));
    }

    #[test]
    fn bad_tag_truncation_and_bad_sizes_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.flo");
        let good = encode_tagged_image(&path, &Image::filled(5, 5, 2, 1.0f32)).unwrap();

        std::fs::write(&path, b"PIEX\x05\0\0\0\x05\0\0\0").unwrap();
        let err = read_flo(&path).unwrap_err();
        assert!(matches!(err, DataError::BadMagic { .. }), "{err}");
        assert!(err.to_string().contains("bad.flo"));

        std::fs::write(&path, &good[..good.len() - 1]).unwrap();
        assert!(matches!(
            read_flo(&path).unwrap_err(),
            DataError::Truncated { .. }
        ));
        std::fs::write(&path, &good[..2]).unwrap();
        assert!(matches!(
            read_flo(&path).unwrap_err(),
            DataError::BadMagic { .. }
        ));

        let mut huge = good[..4].to_vec();
        huge.extend_from_slice(&100_000i32.to_le_bytes());
        huge.extend_from_slice(&10_000i32.to_le_bytes());
        huge.extend_from_slice(&[0u8; 88]);
        std::fs::write(&path, &huge).unwrap();
        let err = read_flo(&path).unwrap_err();
        assert!(
            matches!(err, DataError::Truncated { actual: 100, .. }),
            "{err}"
        );

        let mut negative = good[..4].to_vec();
        negative.extend_from_slice(&(-3i32).to_le_bytes());
        negative.extend_from_slice(&3i32.to_le_bytes());
        std::fs::write(&path, &negative).unwrap();
        assert!(matches!(
            read_flo(&path).unwrap_err(),
            DataError::NonFiniteHeader { .. }
        ));
    }
}
