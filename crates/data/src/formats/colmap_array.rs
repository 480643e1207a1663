//! COLMAP's dense-array files (`stereo/depth_maps/*.bin`, `stereo/normal_maps/*.bin`), as its
//! `read_array`/`write_array` scripts document them.
//!
//! A text header `WIDTH&HEIGHT&CHANNELS&` (decimal integers, each followed by `&`), then
//! `WIDTH·HEIGHT·CHANNELS` little-endian float32 in column-major order of the array
//! `(width, height, channels)`: x varies fastest, then y, then the channel — one row-major plane
//! per channel, planes one after the other. Images here interleave channels, so reading and
//! writing transpose. Depth maps hold z-depth in the model's unit, 0 where unknown.

use super::io::{read_bytes, write_bytes};
use crate::error::DataError;
use std::path::Path;
use tcod_geometry::Image;

/// The longest header accepted: three integers of up to 19 digits and their `&`s. A file whose
/// first bytes hold no three `&`s within it is not a dense array.
const MAX_HEADER_BYTES: usize = 64;

/// Reads a dense array as an image of its channels (one for a depth map, three for normals).
pub fn read_colmap_array(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let path = path.as_ref();
    decode_colmap_array(path, &read_bytes(path)?)
}

/// Writes an image as a dense array.
pub fn write_colmap_array(path: impl AsRef<Path>, image: &Image<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    write_bytes(path, &encode_colmap_array(image))
}

/// The bytes of a dense array.
pub fn encode_colmap_array(image: &Image<f32>) -> Vec<u8> {
    let (w, h, c) = (image.width(), image.height(), image.channels());
    let mut out = format!("{w}&{h}&{c}&").into_bytes();
    out.reserve(w * h * c * 4);
    for channel in 0..c {
        for y in 0..h {
            for x in 0..w {
                out.extend_from_slice(&image.get(x, y, channel).to_le_bytes());
            }
        }
    }
    out
}

/// Parses the bytes of a dense array; `path` only names the file in errors.
pub fn decode_colmap_array(path: &Path, bytes: &[u8]) -> Result<Image<f32>, DataError> {
    let (dimensions, header_length) = parse_header(path, bytes)?;
    let [w, h, c] = dimensions;
    if w == 0 || h == 0 || c == 0 {
        return Err(DataError::bad_header(
            path,
            format!("dense array of {w}x{h}x{c}: every dimension must be positive"),
        ));
    }
    let samples = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(c))
        .filter(|n| n.checked_mul(4).is_some())
        .ok_or_else(|| {
            DataError::bad_header(
                path,
                format!("dense array of {w}x{h}x{c} is impossibly large"),
            )
        })?;
    let payload = &bytes[header_length..];
    let needed = samples as u64 * 4;
    if (payload.len() as u64) < needed {
        return Err(DataError::truncated(
            path,
            header_length as u64 + needed,
            bytes.len() as u64,
        ));
    }
    if payload.len() as u64 > needed {
        return Err(DataError::invalid(
            path,
            format!(
                "{} bytes after the {w}x{h}x{c} floats the header announces",
                payload.len() as u64 - needed
            ),
        ));
    }
    let value = |i: usize| f32::from_le_bytes(payload[4 * i..4 * i + 4].try_into().expect("4"));
    Ok(Image::from_fn(w, h, c, |x, y, channel| {
        value(x + w * (y + h * channel))
    }))
}

/// `[width, height, channels]` and the header's length in bytes.
fn parse_header(path: &Path, bytes: &[u8]) -> Result<([usize; 3], usize), DataError> {
    let window = &bytes[..bytes.len().min(MAX_HEADER_BYTES)];
    let mut dimensions = [0usize; 3];
    let mut start = 0;
    for (index, dimension) in dimensions.iter_mut().enumerate() {
        let end = window[start..]
            .iter()
            .position(|&b| b == b'&')
            .map(|offset| start + offset)
            .ok_or_else(|| {
                let what = if bytes.len() < MAX_HEADER_BYTES {
                    format!("the file ({} bytes) ends before", bytes.len())
                } else {
                    format!("the first {MAX_HEADER_BYTES} bytes do not hold")
                };
                DataError::bad_header(
                    path,
                    format!(
                        "not a COLMAP dense array: {what} the header WIDTH&HEIGHT&CHANNELS& (field {} missing)",
                        index + 1
                    ),
                )
            })?;
        let field = std::str::from_utf8(&window[start..end])
            .ok()
            .map(str::trim)
            .filter(|t| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit()))
            .ok_or_else(|| {
                DataError::bad_header(
                    path,
                    format!(
                        "not a COLMAP dense array: header field {} ({:?}) is not a decimal integer",
                        index + 1,
                        String::from_utf8_lossy(&window[start..end])
                    ),
                )
            })?;
        *dimension = field.parse().map_err(|_| {
            DataError::bad_header(
                path,
                format!("header field {} ({field}) is too large", index + 1),
            )
        })?;
        start = end + 1;
    }
    Ok((dimensions, start))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(channels: usize) -> Image<f32> {
        Image::from_fn(5, 3, channels, |x, y, c| {
            (x as f32 + 10.0 * y as f32 + 100.0 * c as f32) * 0.25
        })
    }

    #[test]
    fn round_trips_and_stores_one_plane_per_channel_column_major() {
        let dir = tempfile::tempdir().unwrap();
        for channels in [1, 3] {
            let path = dir.path().join(format!("a{channels}.bin"));
            let image = sample(channels);
            write_colmap_array(&path, &image).unwrap();
            assert_eq!(read_colmap_array(&path).unwrap(), image);
        }
        let bytes = encode_colmap_array(&sample(3));
        assert!(bytes.starts_with(b"5&3&3&"));
        let float = |i: usize| f32::from_le_bytes(bytes[6 + 4 * i..10 + 4 * i].try_into().unwrap());
        // x fastest: (1,0,0) then, one row on, (0,1,0); the second plane after the first.
        assert_eq!((float(1), float(5), float(15)), (0.25, 2.5, 25.0));
    }

    #[test]
    fn bad_files_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let good = encode_colmap_array(&sample(1));
        let cases: [(&str, Vec<u8>, &str); 6] = [
            ("truncated", good[..good.len() - 3].to_vec(), "truncated"),
            ("long", [good.as_slice(), &[0u8; 4]].concat(), "bytes after"),
            ("wrong", b"5&x&1&\0\0\0\0".to_vec(), "not a decimal integer"),
            ("zero", b"0&3&1&".to_vec(), "must be positive"),
            ("huge", vec![b'7'; 200], "first 64 bytes"),
            ("empty", Vec::new(), "ends before"),
        ];
        for (name, bytes, message) in cases {
            let path = dir.path().join(format!("{name}.geometric.bin"));
            std::fs::write(&path, &bytes).unwrap();
            let error = read_colmap_array(&path).unwrap_err().to_string();
            assert!(
                error.contains(&format!("{name}.geometric.bin")) && error.contains(message),
                "{name}: {error}"
            );
        }
        // Sizes whose product overflows are refused before any allocation.
        let path = dir.path().join("overflow.bin");
        std::fs::write(&path, b"99999999999&99999999999&9&").unwrap();
        let error = read_colmap_array(&path).unwrap_err().to_string();
        assert!(error.contains("impossibly large"), "{error}");
    }
}
