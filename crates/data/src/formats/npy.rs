//! NumPy `.npy` files holding one float32 H×W array (the depth maps of native sequences).
//!
//! Written: format version 1.0, `{'descr': '<f4', 'fortran_order': False, 'shape': (H, W), }`,
//! the header padded with spaces to a multiple of 64 bytes and ended by a newline, as NumPy does.
//! Read: versions 1.0, 2.0 and 3.0 with exactly that dtype and layout (little-endian float32, C
//! order, two dimensions); anything else is [`DataError::Unsupported`], and a data block shorter
//! or longer than the shape says is `Truncated` / `Invalid`.

use super::io::{push_f32_le, read_bytes, sample_count, write_bytes, Cursor, Endian};
use crate::error::DataError;
use std::path::Path;
use tcod_geometry::Image;

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// Reads a float32 2-D `.npy` file as a one-channel image (rows = first axis).
pub fn read_npy(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let path = path.as_ref();
    decode_npy(path, &read_bytes(path)?)
}

/// Writes a one-channel image as a float32 H×W `.npy` file.
pub fn write_npy(path: impl AsRef<Path>, image: &Image<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    if image.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!(
                "npy depth holds one channel, the image has {}",
                image.channels()
            ),
        ));
    }
    write_bytes(path, &encode_npy(image))
}

/// The bytes of a `.npy` file for a one-channel image.
pub fn encode_npy(image: &Image<f32>) -> Vec<u8> {
    let dict = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        image.height(),
        image.width()
    );
    // magic (6) + version (2) + header length (2) + dict + padding + '\n' ≡ 0 (mod 64)
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    let padding = (64 - unpadded % 64) % 64;
    let header_len = dict.len() + padding + 1;
    let mut out = Vec::with_capacity(unpadded + padding + image.data().len() * 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&(header_len as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out.extend(std::iter::repeat_n(b' ', padding));
    out.push(b'\n');
    push_f32_le(&mut out, image.data());
    out
}

/// Parses the bytes of a `.npy` file; `path` only names the file in errors.
pub fn decode_npy(path: &Path, bytes: &[u8]) -> Result<Image<f32>, DataError> {
    let mut cursor = Cursor::new(path, bytes);
    let magic = cursor
        .take(MAGIC.len())
        .map_err(|_| bad_magic(path, bytes))?;
    if magic != MAGIC {
        return Err(bad_magic(path, bytes));
    }
    let version = cursor.take(2)?;
    let header_len = match version[0] {
        1 => {
            let b = cursor.take(2)?;
            u16::from_le_bytes([b[0], b[1]]) as usize
        }
        2 | 3 => {
            let b = cursor.take(4)?;
            u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize
        }
        major => {
            return Err(DataError::unsupported(
                path,
                format!("npy format version {major}.{}", version[1]),
            ));
        }
    };
    let header_bytes = cursor.take(header_len)?;
    let header = std::str::from_utf8(header_bytes)
        .map_err(|_| DataError::invalid(path, "npy header is not text"))?;
    let header = parse_header(header)
        .map_err(|reason| DataError::invalid(path, format!("npy header: {reason}")))?;
    if header.descr != "<f4" {
        return Err(DataError::unsupported(
            path,
            format!(
                "npy dtype {:?}; only little-endian float32 ('<f4') is read",
                header.descr
            ),
        ));
    }
    if header.fortran_order {
        return Err(DataError::unsupported(
            path,
            "npy array in Fortran order; only C order is read",
        ));
    }
    let [height, width] = header.shape[..] else {
        return Err(DataError::unsupported(
            path,
            format!(
                "npy array of shape {:?}; only 2-D (H, W) arrays are read",
                header.shape
            ),
        ));
    };
    let count = sample_count(width, height, 1).ok_or_else(|| {
        DataError::bad_header(path, format!("shape ({height}, {width}) overflows"))
    })?;
    let data = cursor.f32_vec(count, Endian::Little)?;
    cursor.expect_end()?;
    Image::from_vec(width, height, 1, data).map_err(|e| DataError::invalid(path, e.to_string()))
}

fn bad_magic(path: &Path, bytes: &[u8]) -> DataError {
    DataError::BadMagic {
        path: path.to_path_buf(),
        format: "npy",
        expected: "\\x93NUMPY".into(),
        found: printable_prefix(bytes, MAGIC.len()),
    }
}

/// The first `n` bytes, printable characters as they are and others as `\xNN`.
pub(crate) fn printable_prefix(bytes: &[u8], n: usize) -> String {
    bytes
        .iter()
        .take(n)
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                (b as char).to_string()
            } else {
                format!("\\x{b:02x}")
            }
        })
        .collect()
}

struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// One value of the Python literal dict in the header.
#[derive(Debug)]
enum Value {
    Str(String),
    Bool(bool),
    Tuple(Vec<usize>),
}

/// Parses `{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }` — the subset of Python
/// literal syntax NumPy writes.
fn parse_header(text: &str) -> Result<Header, String> {
    let mut parser = Parser {
        chars: text.trim_end().chars().collect(),
        position: 0,
    };
    let entries = parser.dict()?;
    let mut descr = None;
    let mut fortran_order = None;
    let mut shape = None;
    for (key, value) in entries {
        match (key.as_str(), value) {
            ("descr", Value::Str(s)) => descr = Some(s),
            ("fortran_order", Value::Bool(b)) => fortran_order = Some(b),
            ("shape", Value::Tuple(t)) => shape = Some(t),
            (key @ ("descr" | "fortran_order" | "shape"), value) => {
                return Err(format!("key '{key}' has an unexpected value {value:?}"))
            }
            _ => {}
        }
    }
    Ok(Header {
        descr: descr.ok_or("no 'descr'")?,
        fortran_order: fortran_order.ok_or("no 'fortran_order'")?,
        shape: shape.ok_or("no 'shape'")?,
    })
}

struct Parser {
    chars: Vec<char>,
    position: usize,
}

impl Parser {
    fn skip_space(&mut self) {
        while self
            .chars
            .get(self.position)
            .is_some_and(|c| c.is_whitespace())
        {
            self.position += 1;
        }
    }

    fn peek(&mut self) -> Option<char> {
        self.skip_space();
        self.chars.get(self.position).copied()
    }

    fn expect(&mut self, wanted: char) -> Result<(), String> {
        match self.peek() {
            Some(c) if c == wanted => {
                self.position += 1;
                Ok(())
            }
            other => Err(format!(
                "expected '{wanted}', found {other:?} at character {}",
                self.position
            )),
        }
    }

    fn dict(&mut self) -> Result<Vec<(String, Value)>, String> {
        self.expect('{')?;
        let mut entries = Vec::new();
        loop {
            if self.peek() == Some('}') {
                self.position += 1;
                break;
            }
            let key = self.string()?;
            self.expect(':')?;
            let value = self.value()?;
            entries.push((key, value));
            match self.peek() {
                Some(',') => self.position += 1,
                Some('}') => {}
                other => return Err(format!("expected ',' or '}}', found {other:?}")),
            }
        }
        if self.peek().is_some() {
            return Err("text after the closing '}'".into());
        }
        Ok(entries)
    }

    fn string(&mut self) -> Result<String, String> {
        let quote = match self.peek() {
            Some(q @ ('\'' | '"')) => q,
            other => return Err(format!("expected a quoted string, found {other:?}")),
        };
        self.position += 1;
        let start = self.position;
        while let Some(&c) = self.chars.get(self.position) {
            if c == quote {
                let s: String = self.chars[start..self.position].iter().collect();
                self.position += 1;
                return Ok(s);
            }
            self.position += 1;
        }
        Err("unterminated string".into())
    }

    fn value(&mut self) -> Result<Value, String> {
        match self.peek() {
            Some('\'' | '"') => Ok(Value::Str(self.string()?)),
            Some('(') => self.tuple(),
            Some(_) => {
                let word = self.word();
                match word.as_str() {
                    "True" => Ok(Value::Bool(true)),
                    "False" => Ok(Value::Bool(false)),
                    _ => Err(format!("unexpected value '{word}'")),
                }
            }
            None => Err("header ends inside the dict".into()),
        }
    }

    fn word(&mut self) -> String {
        let start = self.position;
        while self
            .chars
            .get(self.position)
            .is_some_and(|c| c.is_ascii_alphanumeric() || *c == '_')
        {
            self.position += 1;
        }
        self.chars[start..self.position].iter().collect()
    }

    fn tuple(&mut self) -> Result<Value, String> {
        self.expect('(')?;
        let mut items = Vec::new();
        loop {
            if self.peek() == Some(')') {
                self.position += 1;
                return Ok(Value::Tuple(items));
            }
            let word = self.word();
            let item = word
                .parse::<usize>()
                .map_err(|_| format!("shape entry '{word}' is not a size"))?;
            items.push(item);
            match self.peek() {
                Some(',') => self.position += 1,
                Some(')') => {}
                other => return Err(format!("expected ',' or ')' in the shape, found {other:?}")),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_image() -> Image<f32> {
        let mut image = Image::from_fn(5, 3, 1, |x, y, _| 0.1 + x as f32 * 1.7 - y as f32 * 0.3);
        image.set(1, 1, 0, f32::NAN);
        image.set(2, 1, 0, f32::from_bits(0x7fc0_1234)); // a NaN with a payload
        image.set(3, 2, 0, f32::NEG_INFINITY);
        image
    }

    fn bits(image: &Image<f32>) -> Vec<u32> {
        image.data().iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn round_trip_is_bit_exact_and_header_is_aligned() {
        let image = sample_image();
        let bytes = encode_npy(&image);
        let header_end = 10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!(header_end % 64, 0);
        assert_eq!(bytes[header_end - 1], b'\n');
        let back = decode_npy(Path::new("x.npy"), &bytes).unwrap();
        assert_eq!(back.size(), (5, 3));
        assert_eq!(bits(&back), bits(&image));
    }

    #[test]
    fn reads_numpy_written_header_with_version_2() {
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 1), }";
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[2, 0]);
        bytes.extend_from_slice(&((dict.len() + 1) as u32).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes.push(b'\n');
        bytes.extend_from_slice(&1.5f32.to_le_bytes());
        bytes.extend_from_slice(&(-2.0f32).to_le_bytes());
        let image = decode_npy(Path::new("v2.npy"), &bytes).unwrap();
        assert_eq!(image.size(), (1, 2));
        assert_eq!(image.data(), &[1.5, -2.0]);
    }

    fn with_dict(dict: &str) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&((dict.len() + 1) as u16).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes.push(b'\n');
        bytes.extend_from_slice(&[0u8; 64]);
        bytes
    }

    #[test]
    fn other_dtypes_and_layouts_are_unsupported() {
        for dict in [
            "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }",
            "{'descr': '>f4', 'fortran_order': False, 'shape': (2, 2), }",
            "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2, 1), }",
        ] {
            let err = decode_npy(Path::new("odd.npy"), &with_dict(dict)).unwrap_err();
            assert!(
                matches!(err, DataError::Unsupported { .. }),
                "{dict}: {err}"
            );
            assert!(err.to_string().contains("odd.npy"));
        }
        let err = decode_npy(Path::new("odd.npy"), &with_dict("{'descr': '<f4'")).unwrap_err();
        assert!(matches!(err, DataError::Invalid { .. }), "{err}");
    }

    #[test]
    fn bad_magic_truncation_and_huge_shapes_are_errors() {
        let path = Path::new("depth/000001.npy");
        let err = decode_npy(path, b"PK\x03\x04 not numpy at all").unwrap_err();
        assert!(matches!(err, DataError::BadMagic { .. }), "{err}");
        assert!(err.to_string().contains("000001.npy"));
        let bytes = encode_npy(&sample_image());
        let err = decode_npy(path, &bytes[..bytes.len() - 3]).unwrap_err();
        assert!(matches!(err, DataError::Truncated { .. }), "{err}");
        assert!(matches!(
            decode_npy(path, &bytes[..7]).unwrap_err(),
            DataError::Truncated { .. }
        ));
        // A header claiming 10⁹ pixels in a tiny file must not allocate them.
        let huge = with_dict("{'descr': '<f4', 'fortran_order': False, 'shape': (40000, 25000), }");
        assert!(matches!(
            decode_npy(path, &huge).unwrap_err(),
            DataError::Truncated { .. }
        ));
        let overflow = with_dict(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (18446744073709551615, 3), }",
        );
        assert!(decode_npy(path, &overflow).is_err());
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(matches!(
            decode_npy(path, &extra).unwrap_err(),
            DataError::Invalid { .. }
        ));
    }
}
