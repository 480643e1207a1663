//! Pictures of a fused frame for people: RGB | input depth | output depth, and the α, β, γ
//! maps side by side, with one colour range for the whole sequence so frames compare.

use tcod_geometry::{is_valid_depth, DepthMap, Image};
use tcod_metrics::epi::jet;

/// The colour range of the depth panels, fixed for a sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    pub near: f32,
    pub far: f32,
}

impl DepthRange {
    /// The 2nd to 98th percentile of the valid depths seen (robust to outliers); `None`
    /// without valid depths.
    pub fn from_samples(mut samples: Vec<f32>) -> Option<Self> {
        samples.retain(|&d| is_valid_depth(d));
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f32::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        let (near, far) = (at(0.02), at(0.98));
        Some(Self {
            near,
            far: if far > near { far } else { near * 1.01 + 1e-3 },
        })
    }

    /// Every `stride`-th valid depth of a map, for [`DepthRange::from_samples`].
    pub fn sample(depth: &DepthMap, stride: usize) -> impl Iterator<Item = f32> + '_ {
        depth
            .data()
            .iter()
            .step_by(stride.max(1))
            .copied()
            .filter(|&d| is_valid_depth(d))
    }
}

/// A one-channel map in jet colours over `[low, high]`; invalid (non-finite) values are black.
pub fn colourise(map: &Image<f32>, low: f32, high: f32) -> Image<u8> {
    let span = (high - low).max(f32::MIN_POSITIVE);
    let mut out = Image::new(map.width(), map.height(), 3);
    for (pixel, &v) in out.data_mut().chunks_exact_mut(3).zip(map.data()) {
        if v.is_finite() {
            pixel.copy_from_slice(&jet((v - low) / span));
        }
    }
    out
}

/// A depth map in jet colours, near = blue, far = red; invalid depths are black.
pub fn colourise_depth(depth: &DepthMap, range: DepthRange) -> Image<u8> {
    let masked = depth.map(|&d| if is_valid_depth(d) { d } else { f32::NAN });
    colourise(&masked, range.near, range.far)
}

/// RGB in [0, 1] as 8-bit.
pub fn rgb8(rgb: &Image<f32>) -> Image<u8> {
    rgb.map(|&v| {
        if v.is_finite() {
            (v.clamp(0.0, 1.0) * 255.0).round() as u8
        } else {
            0
        }
    })
}

/// Images of one height side by side, left to right.
pub fn side_by_side(panels: &[Image<u8>]) -> Image<u8> {
    let height = panels.first().map_or(0, Image::height);
    let channels = panels.first().map_or(3, Image::channels);
    assert!(
        panels
            .iter()
            .all(|p| p.height() == height && p.channels() == channels),
        "panels differ in height or channels"
    );
    let width = panels.iter().map(Image::width).sum();
    let mut out = Image::new(width, height, channels);
    let mut left = 0;
    for panel in panels {
        for y in 0..height {
            let start = out.index(left, y, 0);
            out.data_mut()[start..start + panel.width() * channels].copy_from_slice(panel.row(y));
        }
        left += panel.width();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_ignores_outliers_and_invalid_depths() {
        let mut samples: Vec<f32> = (0..100).map(|i| 1.0 + i as f32 / 99.0).collect();
        samples.extend([0.0, f32::NAN, 1000.0]);
        let range = DepthRange::from_samples(samples).unwrap();
        assert!(
            (range.near - 1.02).abs() < 0.02 && range.far < 2.1,
            "{range:?}"
        );
        assert_eq!(DepthRange::from_samples(vec![0.0]), None);
    }

    #[test]
    fn panels_are_placed_left_to_right() {
        let depth = Image::from_vec(2, 1, 1, vec![1.0, 0.0]).unwrap();
        let coloured = colourise_depth(
            &depth,
            DepthRange {
                near: 1.0,
                far: 2.0,
            },
        );
        assert_eq!(coloured.pixel(0, 0), &jet(0.0));
        assert_eq!(coloured.pixel(1, 0), &[0, 0, 0]);
        let white = Image::filled(1, 1, 3, 255u8);
        let both = side_by_side(&[coloured.clone(), white]);
        assert_eq!(both.size(), (3, 1));
        assert_eq!(both.pixel(2, 0), &[255, 255, 255]);
        assert_eq!(both.pixel(0, 0), coloured.pixel(0, 0));
    }
}
