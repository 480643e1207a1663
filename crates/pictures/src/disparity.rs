//! The picture of a stereo matcher's output: the left image, the disparity in jet colours with
//! its colour bar (black where the matcher gave nothing), the invalid mask on its own, and the
//! ground-truth disparity beside them on the same scale when there is one.

use tcod_geometry::Image;

use crate::colour_bar::ColourScale;
use crate::colour_map::ColourMap;
use crate::panels::{arrange, with_titles, Direction, Panel, PanelScale};

/// Colour of the invalid mask's holes and of its valid pixels.
const INVALID_COLOUR: [u8; 3] = [230, 40, 40];
const VALID_COLOUR: [u8; 3] = [70, 70, 70];

/// The disparity scale, px over `[0, high]`; black = invalid.
pub fn disparity_scale(high: f32) -> ColourScale {
    ColourScale {
        map: ColourMap::Jet,
        low: 0.0,
        high: if high.is_finite() && high > 0.0 {
            high
        } else {
            1.0
        },
        title: "disparity (px)".into(),
        no_data: Some("invalid".into()),
    }
}

/// What the picture shows.
#[derive(Clone, Copy, Debug)]
pub struct DisparityMaps<'a> {
    /// The left image, 8-bit RGB (or gray), when at hand.
    pub left: Option<&'a Image<u8>>,
    /// The matcher's disparity of the left image, px; 0 = invalid.
    pub disparity: &'a Image<f32>,
    /// Ground-truth disparity, px; 0 = none.
    pub truth: Option<&'a Image<f32>>,
}

/// Left | disparity | invalid mask (| ground truth), one colour bar from 0 to `high` px, under
/// `title` (e.g. the file name and the share of valid pixels).
pub fn disparity_picture(maps: &DisparityMaps<'_>, high: f32, title: &str) -> Image<u8> {
    let scale = disparity_scale(high);
    let colourise = |map: &Image<f32>| {
        let masked = map.map(|&d| {
            if d.is_finite() && d > 0.0 {
                d
            } else {
                f32::NAN
            }
        });
        scale.colourise(&masked)
    };
    let (width, height) = maps.disparity.size();
    let mut panels: Vec<(String, Image<u8>)> = Vec::new();
    if let Some(left) = maps.left {
        let rgb = match left.channels() {
            3 => left.clone(),
            _ => Image::from_fn(left.width(), left.height(), 3, |x, y, _| left.get(x, y, 0)),
        };
        panels.push(("left image".into(), rgb));
    }
    panels.push(("matcher disparity".into(), colourise(maps.disparity)));
    let invalid = maps
        .disparity
        .data()
        .iter()
        .filter(|d| !(d.is_finite() && **d > 0.0))
        .count();
    let mask = Image::from_fn(width, height, 3, |x, y, c| {
        let d = maps.disparity.get(x, y, 0);
        if d.is_finite() && d > 0.0 {
            VALID_COLOUR[c]
        } else {
            INVALID_COLOUR[c]
        }
    });
    let share = 100.0 * invalid as f64 / (width * height).max(1) as f64;
    panels.push((format!("invalid (red): {share:.1} %"), mask));
    if let Some(truth) = maps.truth {
        panels.push(("ground truth".into(), colourise(truth)));
    }
    let panel_scale = PanelScale::for_row(width, panels.len());
    let panels: Vec<Panel> = panels
        .into_iter()
        .map(|(label, image)| Panel::new(label, panel_scale.apply(&image)))
        .collect();
    let (sheet, _) = arrange(&panels, Direction::Row, &[scale]);
    with_titles(&sheet, &[title])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn invalid_pixels_are_black_and_red_in_the_mask() {
        let disparity = Image::from_fn(40, 30, 1, |x, _, _| if x < 10 { 0.0 } else { 20.0 });
        let truth = Image::filled(40, 30, 1, 20.0f32);
        let maps = DisparityMaps {
            left: None,
            disparity: &disparity,
            truth: Some(&truth),
        };
        let picture = disparity_picture(&maps, 32.0, "test");
        assert_eq!(picture.channels(), 3);
        let red = picture
            .data()
            .chunks_exact(3)
            .filter(|p| p == &INVALID_COLOUR)
            .count();
        // A quarter of the mask panel, enlarged: at least the 10 × 30 invalid columns.
        assert!(red >= 300, "{red}");
    }
}
