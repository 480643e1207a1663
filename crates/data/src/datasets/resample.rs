//! Resizing colour and depth to a sequence's size.

use image::imageops::FilterType;
use image::RgbImage;
use tcod_geometry::{DepthMap, Image};

/// Colour resized with a triangle (bilinear, area-aware when shrinking) filter.
pub fn resize_rgb8(image: &Image<u8>, width: usize, height: usize) -> Image<u8> {
    if image.size() == (width, height) {
        return image.clone();
    }
    let buffer = RgbImage::from_raw(
        image.width() as u32,
        image.height() as u32,
        image.data().to_vec(),
    )
    .expect("an Image<u8> of 3 channels has the buffer RgbImage needs");
    let resized =
        image::imageops::resize(&buffer, width as u32, height as u32, FilterType::Triangle);
    Image::from_vec(width, height, 3, resized.into_raw()).expect("the resized buffer has its size")
}

/// Depth resized by nearest neighbour (pixel centres), so no depth is invented across edges
/// or holes.
pub fn resize_depth_nearest(depth: &DepthMap, width: usize, height: usize) -> DepthMap {
    if depth.size() == (width, height) {
        return depth.clone();
    }
    let sx = depth.width() as f64 / width as f64;
    let sy = depth.height() as f64 / height as f64;
    Image::from_fn(width, height, 1, |x, y, _| {
        let u = (((x as f64 + 0.5) * sx) as usize).min(depth.width() - 1);
        let v = (((y as f64 + 0.5) * sy) as usize).min(depth.height() - 1);
        depth.get(u, v, 0)
    })
}
