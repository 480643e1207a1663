//! Decoding and encoding of PNG/JPEG through the `image` crate, shared by [`super::png16`] and
//! [`super::rgb`]. The format is found from the file's bytes, not its extension, and the
//! decoder's default memory limits apply, so a header claiming a huge image is refused before
//! anything is allocated.

use crate::error::DataError;
use image::{DynamicImage, ImageFormat};
use std::path::Path;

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
    let mut reader = image::ImageReader::with_format(std::io::Cursor::new(&bytes), format);
    reader.limits(image::Limits::default());
    reader.decode().map_err(|e| DataError::decode(path, e))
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
    let reader = image::ImageReader::open(path)
        .map_err(|e| DataError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| DataError::io(path, e))?;
    let (width, height) = reader
        .into_dimensions()
        .map_err(|e| DataError::decode(path, e))?;
    Ok((width as usize, height as usize))
}
