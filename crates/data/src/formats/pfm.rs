//! Portable float maps (FlyingThings3D disparity and flow).
//!
//! Header: `PF` (3 channels) or `Pf` (1 channel), then width and height, then a scale whose sign
//! gives the byte order (negative = little-endian, positive = big-endian), each token separated
//! by whitespace and the last followed by exactly one whitespace byte. Then float32 samples,
//! interleaved, with the rows stored **bottom to top**. Images here are top to bottom, so reading
//! and writing flip the rows. The magnitude of the scale is not applied (FlyingThings3D stores
//! 1.0); it must be finite and non-zero.

use super::io::{read_bytes, sample_count, write_bytes, Cursor, Endian};
use crate::error::DataError;
use std::path::Path;
use tcod_geometry::Image;

/// Reads a PFM file as a 1- or 3-channel image, rows top to bottom.
pub fn read_pfm(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let path = path.as_ref();
    decode_pfm(path, &read_bytes(path)?)
}

/// Writes a 1- or 3-channel image as PFM in the given byte order (scale ±1).
pub fn write_pfm(
    path: impl AsRef<Path>,
    image: &Image<f32>,
    endian: Endian,
) -> Result<(), DataError> {
    let path = path.as_ref();
    write_bytes(path, &encode_pfm(path, image, endian)?)
}

/// The bytes of a PFM file.
pub fn encode_pfm(path: &Path, image: &Image<f32>, endian: Endian) -> Result<Vec<u8>, DataError> {
    let tag = match image.channels() {
        1 => "Pf",
        3 => "PF",
        n => {
            return Err(DataError::unsupported(
                path,
                format!("PFM holds 1 or 3 channels, got {n}"),
            ))
        }
    };
    let scale = match endian {
        Endian::Little => "-1.0",
        Endian::Big => "1.0",
    };
    let mut out = format!("{tag}\n{} {}\n{scale}\n", image.width(), image.height()).into_bytes();
    out.reserve(image.data().len() * 4);
    for y in (0..image.height()).rev() {
        for &v in image.row(y) {
            out.extend_from_slice(&match endian {
                Endian::Little => v.to_le_bytes(),
                Endian::Big => v.to_be_bytes(),
            });
        }
    }
    Ok(out)
}

/// Parses the bytes of a PFM file; `path` only names the file in errors.
pub fn decode_pfm(path: &Path, bytes: &[u8]) -> Result<Image<f32>, DataError> {
    let mut tokens = HeaderTokens { bytes, position: 0 };
    let magic = tokens.next();
    let channels = match magic {
        Some(b"PF") => 3,
        Some(b"Pf") => 1,
        _ => {
            return Err(DataError::BadMagic {
                path: path.to_path_buf(),
                format: "PFM",
                expected: "PF or Pf".into(),
                found: super::npy::printable_prefix(bytes, 2),
            })
        }
    };
    let mut number = |what: &str| -> Result<String, DataError> {
        let token = tokens.next().ok_or_else(|| {
            DataError::truncated(path, bytes.len() as u64 + 1, bytes.len() as u64)
        })?;
        String::from_utf8(token.to_vec())
            .map_err(|_| DataError::bad_header(path, format!("{what} is not text")))
    };
    let width_text = number("width")?;
    let height_text = number("height")?;
    let scale_text = number("scale")?;
    let parse_size = |text: &str, what: &str| -> Result<usize, DataError> {
        match text.parse::<usize>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(DataError::bad_header(
                path,
                format!("{what} {text:?} is not a positive integer"),
            )),
        }
    };
    let width = parse_size(&width_text, "width")?;
    let height = parse_size(&height_text, "height")?;
    let scale: f64 = scale_text.parse().map_err(|_| {
        DataError::bad_header(path, format!("scale {scale_text:?} is not a number"))
    })?;
    if !scale.is_finite() || scale == 0.0 {
        return Err(DataError::bad_header(
            path,
            format!("scale {scale_text} must be finite and non-zero"),
        ));
    }
    let endian = if scale < 0.0 {
        Endian::Little
    } else {
        Endian::Big
    };
    // Exactly one whitespace byte ends the header.
    let data_start = tokens.position + 1;
    if data_start > bytes.len() {
        return Err(DataError::truncated(
            path,
            data_start as u64,
            bytes.len() as u64,
        ));
    }
    let mut cursor = Cursor::new(path, &bytes[data_start..]);
    let count = sample_count(width, height, channels)
        .ok_or_else(|| DataError::bad_header(path, format!("size {width}x{height} overflows")))?;
    cursor.require(count as u64 * 4).map_err(|_| {
        DataError::truncated(
            path,
            data_start as u64 + count as u64 * 4,
            bytes.len() as u64,
        )
    })?;
    let stored = cursor.f32_vec(count, endian)?;
    cursor.expect_end()?;
    let stride = width * channels;
    let mut data = Vec::with_capacity(count);
    for stored_row in stored.chunks_exact(stride).rev() {
        data.extend_from_slice(stored_row);
    }
    Image::from_vec(width, height, channels, data)
        .map_err(|e| DataError::invalid(path, e.to_string()))
}

/// Whitespace-separated header tokens; `position` ends just after the last token read.
struct HeaderTokens<'a> {
    bytes: &'a [u8],
    position: usize,
}

impl<'a> HeaderTokens<'a> {
    /// Longest plausible header token; stops a binary file from being scanned as one token.
    const MAX_TOKEN: usize = 64;

    fn next(&mut self) -> Option<&'a [u8]> {
        while self.bytes.get(self.position)?.is_ascii_whitespace() {
            self.position += 1;
        }
        let start = self.position;
        while self
            .bytes
            .get(self.position)
            .is_some_and(|b| !b.is_ascii_whitespace())
        {
            self.position += 1;
            if self.position - start > Self::MAX_TOKEN {
                return None;
            }
        }
        Some(&self.bytes[start..self.position])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(image: &Image<f32>) -> Vec<u32> {
        image.data().iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn both_endiannesses_and_channel_counts_round_trip_bit_exactly() {
        let one = Image::from_fn(5, 4, 1, |x, y, _| x as f32 * 0.37 - y as f32 * 11.0);
        let mut three = Image::from_fn(3, 2, 3, |x, y, c| (x * 100 + y * 10 + c) as f32 + 0.5);
        three.set(1, 1, 2, f32::from_bits(0x7fa0_0001));
        for image in [&one, &three] {
            for endian in [Endian::Little, Endian::Big] {
                let bytes = encode_pfm(Path::new("t.pfm"), image, endian).unwrap();
                let back = decode_pfm(Path::new("t.pfm"), &bytes).unwrap();
                assert_eq!(back.channels(), image.channels());
                assert_eq!(bits(&back), bits(image), "{endian:?}");
            }
        }
    }

    /// A 2×2 one-channel file written by hand: the first stored row is the bottom one.
    fn hand_written(endian: Endian) -> Vec<u8> {
        type ToBytes = fn(f32) -> [u8; 4];
        let (header, to_bytes): (&[u8], ToBytes) = match endian {
            Endian::Little => (b"Pf\n2 2\n-1.000000\n", f32::to_le_bytes),
            Endian::Big => (b"Pf 2 2 1.0\n", f32::to_be_bytes),
        };
        let mut bytes = header.to_vec();
        for v in [3.0f32, 4.0, 1.0, 2.0] {
            bytes.extend_from_slice(&to_bytes(v));
        }
        bytes
    }

    #[test]
    fn rows_are_stored_bottom_to_top() {
        for endian in [Endian::Little, Endian::Big] {
            let image = decode_pfm(Path::new("h.pfm"), &hand_written(endian)).unwrap();
            assert_eq!(image.data(), &[1.0, 2.0, 3.0, 4.0], "{endian:?}");
        }
        let top_to_bottom = Image::from_vec(2, 2, 1, vec![1.0f32, 2.0, 3.0, 4.0]).unwrap();
        let written = encode_pfm(Path::new("h.pfm"), &top_to_bottom, Endian::Little).unwrap();
        assert_eq!(
            written,
            b"Pf\n2 2\n-1.0\n"
                .iter()
                .copied()
                .chain(hand_written(Endian::Little)[17..].iter().copied())
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn colour_rows_are_bottom_to_top_with_interleaved_channels() {
        // 1×2, big-endian: the stored first pixel is the bottom one.
        let mut bytes = b"PF\n1 2\n1\n".to_vec();
        for v in [4.0f32, 5.0, 6.0, 1.0, 2.0, 3.0] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        let image = decode_pfm(Path::new("c.pfm"), &bytes).unwrap();
        assert_eq!((image.size(), image.channels()), ((1, 2), 3));
        assert_eq!(image.pixel(0, 0), &[1.0, 2.0, 3.0]);
        assert_eq!(image.pixel(0, 1), &[4.0, 5.0, 6.0]);
        let written = encode_pfm(Path::new("c.pfm"), &image, Endian::Big).unwrap();
        assert_eq!(
            &written[b"PF\n1 2\n1.0\n".len()..],
            &bytes[b"PF\n1 2\n1\n".len()..]
        );
    }

    #[test]
    fn bad_headers_and_truncation_are_errors() {
        let path = Path::new("disp/0006.pfm");
        let err = decode_pfm(path, b"P6\n2 2\n255\n").unwrap_err();
        assert!(matches!(err, DataError::BadMagic { .. }), "{err}");
        assert!(err.to_string().contains("0006.pfm"));
        let full = hand_written(Endian::Little);
        let err = decode_pfm(path, &full[..full.len() - 1]).unwrap_err();
        assert!(matches!(err, DataError::Truncated { .. }), "{err}");
        assert!(matches!(
            decode_pfm(path, b"Pf\n2 2").unwrap_err(),
            DataError::Truncated { .. }
        ));
        for header in [
            &b"Pf\n2 2\nnan\n"[..],
            b"Pf\n2 2\n0\n",
            b"Pf\n-2 2\n-1\n",
            b"Pf\n2 x\n-1\n",
        ] {
            let err = decode_pfm(path, header).unwrap_err();
            assert!(matches!(err, DataError::NonFiniteHeader { .. }), "{err}");
        }
        let huge = b"Pf\n100000 10000\n-1\n\0\0\0\0\0\0\0\0";
        assert!(matches!(
            decode_pfm(path, huge).unwrap_err(),
            DataError::Truncated { .. }
        ));
    }
}
