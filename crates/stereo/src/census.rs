//! The census transform: each pixel becomes a bit string saying, for every other pixel of a
//! 5×5 or 7×7 window, whether it is darker than the centre. Matching two such strings by their
//! Hamming distance is robust to gain and offset differences between the cameras, which raw
//! intensity differences are not. Pixels past the border repeat the edge.

use crate::config::Census;
use crate::isa::{dispatch, Isa};
use rayon::prelude::*;
use tcod_geometry::Image;

/// One-channel 8-bit image in the matcher's convention.
pub type GrayImage = Image<u8>;

/// Gray levels from an 8-bit image with 1 channel (copied) or 3 (ITU-R BT.601 luma).
pub fn gray_from_u8(image: &Image<u8>) -> Option<GrayImage> {
    let (width, height) = image.size();
    match image.channels() {
        1 => Some(image.clone()),
        3 => {
            let data = image
                .data()
                .chunks_exact(3)
                .map(|rgb| luma(rgb[0] as u32, rgb[1] as u32, rgb[2] as u32))
                .collect();
            Image::from_vec(width, height, 1, data).ok()
        }
        _ => None,
    }
}

/// Gray levels from a floating-point image in 0–1 with 1 or 3 channels (values are clamped).
pub fn gray_from_f32(image: &Image<f32>) -> Option<GrayImage> {
    let (width, height) = image.size();
    let to_byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u32;
    let data: Vec<u8> = match image.channels() {
        1 => image.data().iter().map(|&v| to_byte(v) as u8).collect(),
        3 => image
            .data()
            .chunks_exact(3)
            .map(|rgb| luma(to_byte(rgb[0]), to_byte(rgb[1]), to_byte(rgb[2])))
            .collect(),
        _ => return None,
    };
    Image::from_vec(width, height, 1, data).ok()
}

/// Integer BT.601 luma with rounding.
fn luma(r: u32, g: u32, b: u32) -> u8 {
    ((299 * r + 587 * g + 114 * b + 500) / 1000) as u8
}

/// The census bit strings of `image` (1 channel), row-major. Bits are ordered by window row,
/// then column, the centre left out, the first comparison the most significant bit.
///
/// The comparisons are gathered eight at a time in byte planes (32 pixels per AVX2
/// instruction instead of 4 for 64-bit codes), and the planes are joined into codes at the end.
pub fn census_transform(isa: Isa, image: &GrayImage, window: Census) -> Vec<u64> {
    let mut out = Vec::new();
    census_transform_into(isa, image, window, &mut out);
    out
}

/// [`census_transform`] into `out` (resized; a matcher keeps it from pair to pair, so the codes
/// do not fault in fresh pages per frame).
pub(crate) fn census_transform_into(
    isa: Isa,
    image: &GrayImage,
    window: Census,
    out: &mut Vec<u64>,
) {
    let (width, height) = image.size();
    let radius = window.radius();
    let comparisons = window.max_cost() as usize;
    let plane_count = comparisons.div_ceil(8);
    let pixels = image.data();
    out.resize(width * height, 0);
    out.par_chunks_mut(width.max(1)).enumerate().for_each_init(
        || {
            (
                vec![0u8; width + 2 * radius],
                vec![0u8; plane_count * width],
            )
        },
        |(padded, planes), (y, codes)| {
            let centre = &pixels[y * width..(y + 1) * width];
            planes.fill(0);
            let mut done = 0;
            for dy in -(radius as isize)..=radius as isize {
                let source_y = (y as isize + dy).clamp(0, height as isize - 1) as usize;
                let line = &pixels[source_y * width..(source_y + 1) * width];
                // The row with its edge pixels repeated `radius` times on each side.
                padded[radius..radius + width].copy_from_slice(line);
                padded[..radius].fill(line[0]);
                padded[radius + width..].fill(line[width - 1]);
                for offset in 0..=2 * radius {
                    if dy == 0 && offset == radius {
                        continue;
                    }
                    let plane = &mut planes[(done / 8) * width..(done / 8 + 1) * width];
                    compare_into_plane(isa, centre, &padded[offset..offset + width], plane);
                    done += 1;
                }
            }
            join_planes(isa, planes, width, codes);
        },
    );
}

/// Shifts one comparison per pixel into a byte plane: `plane = plane << 1 | (neighbour < centre)`.
#[inline(always)]
fn compare_into_plane_body(centre: &[u8], neighbours: &[u8], plane: &mut [u8]) {
    for ((bits, &c), &n) in plane.iter_mut().zip(centre).zip(neighbours) {
        *bits = (*bits << 1) | u8::from(n < c);
    }
}

dispatch!(fn compare_into_plane(centre: &[u8], neighbours: &[u8], plane: &mut [u8]) => compare_into_plane_body);

/// Each pixel's code from its byte planes, the first plane the most significant byte.
#[inline(always)]
fn join_planes_body(planes: &[u8], width: usize, codes: &mut [u64]) {
    codes.fill(0);
    for plane in planes.chunks_exact(width) {
        for (code, &bits) in codes.iter_mut().zip(plane) {
            *code = (*code << 8) | u64::from(bits);
        }
    }
}

dispatch!(fn join_planes(planes: &[u8], width: usize, codes: &mut [u64]) => join_planes_body);
