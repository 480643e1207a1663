//! Decoding and encoding of PNG/JPEG through the `image` crate, shared by [`super::png16`] and
//! [`super::rgb`]. The format is found from the file's bytes, not its extension. Before decoding,
//! the size in the header is compared with the file length (no file holds more than
//! [`MAX_PIXELS_PER_BYTE`] pixels per byte), and the decoder's default memory limits apply, so a
//! header claiming a huge image is refused before anything of that size is allocated. A JPEG
//! must end with its end-of-image marker (zero padding after it is allowed): the decoder would
//! otherwise return a cut file as an image with gray where the data stops.

use crate::error::DataError;
use image::{DynamicImage, ImageFormat};
use std::io::Cursor;
use std::path::Path;

/// Most pixels one file byte may encode: deflate peaks near 1032:1 on bytes, and a pixel takes
/// at least one bit.
pub const MAX_PIXELS_PER_BYTE: u64 = 8 * 2048;

/// Decodes a PNG or JPEG file.
pub(crate) fn decode(path: &Path) -> Result<DynamicImage, DataError> {
    let bytes = super::io::read_bytes(path)?;
    let format = image::guess_format(&bytes).map_err(|_| DataError::BadMagic {
        path: path.to_path_buf(),
        format: "PNG or JPEG",
        expected: "\\x89PNG or \\xff\\xd8".into(),
        found: super::npy::printable_prefix(&bytes, 8),
    })?;
    if !matches!(format, ImageFormat::Png | ImageFormat::Jpeg) {
        return Err(DataError::unsupported(
            path,
            format!("{format:?} images; only PNG and JPEG are read"),
        ));
    }
    if format == ImageFormat::Jpeg && !ends_with_end_of_image(&bytes) {
        // The JPEG decoder fills missing scans with gray; a cut file must not pass as an image.
        let length = bytes.len() as u64;
        return Err(DataError::truncated(path, length + 2, length));
    }
    let (width, height) = image::ImageReader::with_format(Cursor::new(&bytes), format)
        .into_dimensions()
        .map_err(|e| DataError::decode(path, e))?;
    let pixels = width as u64 * height as u64;
    let length = bytes.len() as u64;
    if pixels > length.saturating_mul(MAX_PIXELS_PER_BYTE) {
        return Err(DataError::truncated(
            path,
            pixels.div_ceil(MAX_PIXELS_PER_BYTE),
            length,
        ));
    }
    // The decoder is third-party; a panic inside it must still come out as an error.
    let decoded = std::panic::catch_unwind(|| {
        let mut reader = image::ImageReader::with_format(Cursor::new(&bytes), format);
        reader.limits(image::Limits::default());
        reader.decode()
    })
    .map_err(|_| DataError::decode(path, "the image decoder panicked"))?;
    decoded.map_err(|e| DataError::decode(path, e))
}

/// True when a JPEG ends with its end-of-image marker `FF D9` (trailing zero padding allowed).
fn ends_with_end_of_image(bytes: &[u8]) -> bool {
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    bytes[..end].ends_with(&[0xff, 0xd9])
}

/// Which encoder a file name asks for: `.png`, or `.jpg`/`.jpeg` (case-insensitive).
pub(crate) fn format_for(path: &Path) -> Result<ImageFormat, DataError> {
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match extension.as_deref() {
        Some("png") => Ok(ImageFormat::Png),
        Some("jpg" | "jpeg") => Ok(ImageFormat::Jpeg),
        _ => Err(DataError::unsupported(
            path,
            "file name must end in .png, .jpg or .jpeg",
        )),
    }
}

/// Encodes an image into the file, in the format its extension names.
pub(crate) fn save(
    path: &Path,
    image: &DynamicImage,
    format: ImageFormat,
) -> Result<(), DataError> {
    image.save_with_format(path, format).map_err(|e| match e {
        image::ImageError::IoError(error) => DataError::io(path, error),
        other => DataError::invalid(path, format!("cannot encode: {other}")),
    })
}

/// Width and height from the header of a PNG or JPEG, without decoding the pixels.
pub(crate) fn dimensions(path: &Path) -> Result<(usize, usize), DataError> {
    super::io::regular_file_length(path).map_err(|e| DataError::io(path, e))?;
    let reader = image::ImageReader::open(path)
        .map_err(|e| DataError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| DataError::io(path, e))?;
    let (width, height) = reader
        .into_dimensions()
        .map_err(|e| DataError::decode(path, e))?;
    Ok((width as usize, height as usize))
}
