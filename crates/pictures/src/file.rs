//! The one way a picture reaches a file: 8-bit RGB as PNG, through tcod-data's image writer,
//! with the file named in the error.

use std::path::Path;

use tcod_geometry::Image;

use crate::error::PictureError;

/// Writes an 8-bit RGB picture as PNG.
pub fn write_png(path: &Path, picture: &Image<u8>) -> Result<(), PictureError> {
    Ok(tcod_data::formats::rgb::write_rgb8(path, picture)?)
}
