//! Colour scales of the pictures and the colour bar that explains one: a vertical strip from
//! the scale's maximum (top) to its minimum (bottom) with the values at five ticks, its title
//! (quantity and unit) above and, for maps with holes, what black means below.
//! Depth uses jet and weights viridis ([`crate::colour_map`]).

use tcod_geometry::Image;

pub use crate::colour_map::ColourMap;
use crate::font::{draw_text, line_height, text_width};

/// Colour of values with no data (invalid depth, NaN).
pub const NO_DATA: [u8; 3] = [0, 0, 0];
/// Background of colour bars (as the caption bars).
pub const BAR_BACKGROUND: [u8; 3] = [24, 24, 24];
/// Text of colour bars.
pub const BAR_TEXT: [u8; 3] = [235, 235, 235];
/// Text size of a bar's title and ticks.
pub const BAR_TEXT_SIZE: f32 = 13.0;
/// Width of the colour strip.
const STRIP_WIDTH: usize = 16;
/// Space around the bar's contents.
const MARGIN: usize = 6;
/// From the strip's right edge to its tick labels (a 3 px tick, then a gap so the tick does
/// not read as a minus sign).
const TICK_LABEL_OFFSET: usize = 7;
/// Ticks along the strip, both ends included.
const TICKS: usize = 5;

/// Values `low..=high` mapped to colours, with the title of its colour bar.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourScale {
    pub map: ColourMap,
    pub low: f32,
    pub high: f32,
    /// Quantity and unit, e.g. "depth (m)".
    pub title: String,
    /// What a black pixel means, when the maps it colours have holes.
    pub no_data: Option<String>,
}

impl ColourScale {
    /// Depth in metres over `[near, far]`, jet; black = no depth.
    pub fn depth(near: f32, far: f32) -> Self {
        Self {
            map: ColourMap::Jet,
            low: near,
            high: far,
            title: "depth (m)".into(),
            no_data: Some("no depth".into()),
        }
    }

    /// A weight over `[0, high]`, viridis.
    pub fn weight(title: impl Into<String>, high: f32) -> Self {
        Self {
            map: ColourMap::Viridis,
            low: 0.0,
            high,
            title: title.into(),
            no_data: None,
        }
    }

    /// The colour of `value`: clamped into the range; non-finite values are [`NO_DATA`].
    pub fn colour(&self, value: f32) -> [u8; 3] {
        if !value.is_finite() {
            return NO_DATA;
        }
        let span = (self.high - self.low).max(f32::MIN_POSITIVE);
        self.map.colour((value - self.low) / span)
    }

    /// A one-channel map in this scale's colours (non-finite values black).
    pub fn colourise(&self, map: &Image<f32>) -> Image<u8> {
        let mut out = Image::new(map.width(), map.height(), 3);
        for (pixel, &v) in out.data_mut().chunks_exact_mut(3).zip(map.data()) {
            pixel.copy_from_slice(&self.colour(v));
        }
        out
    }

    /// The values printed at the ticks, top (maximum) to bottom (minimum).
    pub fn tick_values(&self) -> Vec<f32> {
        (0..TICKS)
            .map(|i| self.high + (self.low - self.high) * i as f32 / (TICKS - 1) as f32)
            .collect()
    }

    /// A tick's text: the fewest decimals (up to 2) that write every tick step exactly.
    pub fn tick_label(&self, value: f32) -> String {
        let step = ((self.high - self.low) / (TICKS - 1) as f32).abs() as f64;
        let decimals = (0..=2usize)
            .find(|&d| {
                let scaled = step * 10f64.powi(d as i32);
                scaled >= 1.0 && (scaled - scaled.round()).abs() < 1e-3
            })
            .unwrap_or(2);
        format!("{value:.decimals$}")
    }
}

/// Where the colour strip of a bar lies: rows `top..top + height`, columns `left..left +
/// width` (tests, and whoever wants to read its colours back).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StripPlacement {
    pub left: usize,
    pub top: usize,
    pub width: usize,
    pub height: usize,
}

/// Width of the bar [`colour_bar`] draws for `scale`.
pub fn colour_bar_width(scale: &ColourScale) -> usize {
    let ticks = scale
        .tick_values()
        .iter()
        .map(|&v| text_width(&scale.tick_label(v), BAR_TEXT_SIZE))
        .max()
        .unwrap_or(0);
    let no_data = scale
        .no_data
        .as_deref()
        .map_or(0, |t| STRIP_WIDTH + 4 + text_width(t, BAR_TEXT_SIZE));
    let title = text_width(&scale.title, BAR_TEXT_SIZE);
    (STRIP_WIDTH + TICK_LABEL_OFFSET + ticks)
        .max(title)
        .max(no_data)
        + 2 * MARGIN
}

/// The strip's place in a bar of `height` whose title takes the first `header` rows.
pub fn strip_placement(scale: &ColourScale, height: usize, header: usize) -> StripPlacement {
    let text = line_height(BAR_TEXT_SIZE);
    let top = header.max(text + 2) + text / 2;
    let footer = if scale.no_data.is_some() { text + 8 } else { 0 } + text / 2 + 2;
    StripPlacement {
        left: MARGIN,
        top,
        width: STRIP_WIDTH,
        height: height.saturating_sub(top + footer).max(2),
    }
}

/// The colour bar of `scale`, `height` pixels tall (at least what its text needs); its title
/// sits in the first `header` rows (pass a caption bar's height to line the strip up with the
/// panels beside it).
pub fn colour_bar(scale: &ColourScale, height: usize, header: usize) -> Image<u8> {
    let text = line_height(BAR_TEXT_SIZE);
    let height = height.max(header + 6 * text);
    let width = colour_bar_width(scale);
    let mut bar = Image::from_fn(width, height, 3, |_, _, c| BAR_BACKGROUND[c]);
    let title_y = header.saturating_sub(text) / 2;
    draw_text(
        &mut bar,
        MARGIN as i64,
        title_y as i64,
        &scale.title,
        BAR_TEXT,
        BAR_TEXT_SIZE,
    );
    let strip = strip_placement(scale, height, header);
    for row in 0..strip.height {
        // Top row = maximum, bottom row = minimum, exactly.
        let t = 1.0 - row as f32 / (strip.height - 1) as f32;
        let colour = scale.map.colour(t);
        for x in strip.left..strip.left + strip.width {
            bar.pixel_mut(x, strip.top + row).copy_from_slice(&colour);
        }
    }
    let values = scale.tick_values();
    for (i, &value) in values.iter().enumerate() {
        let y = strip.top + (strip.height - 1) * i / (values.len() - 1);
        for x in strip.left + strip.width..strip.left + strip.width + 3 {
            bar.pixel_mut(x, y).copy_from_slice(&BAR_TEXT);
        }
        let label_y = y as i64 - text as i64 / 2;
        draw_text(
            &mut bar,
            (strip.left + strip.width + TICK_LABEL_OFFSET) as i64,
            label_y,
            &scale.tick_label(value),
            BAR_TEXT,
            BAR_TEXT_SIZE,
        );
    }
    if let Some(no_data) = &scale.no_data {
        // A black swatch, framed so it shows on the dark bar, and what it means.
        let top = strip.top + strip.height + text / 2 + 4;
        let swatch = text.saturating_sub(2);
        for y in top..(top + swatch).min(height) {
            for x in strip.left..strip.left + strip.width {
                let edge = y == top || y + 1 == top + swatch || x == strip.left || {
                    x + 1 == strip.left + strip.width
                };
                bar.pixel_mut(x, y)
                    .copy_from_slice(if edge { &[128, 128, 128] } else { &NO_DATA });
            }
        }
        draw_text(
            &mut bar,
            (strip.left + strip.width + 4) as i64,
            top as i64 - 1,
            no_data,
            BAR_TEXT,
            BAR_TEXT_SIZE,
        );
    }
    bar
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour_map::jet;

    #[test]
    fn scales_map_their_ends_to_the_maps_ends() {
        let depth = ColourScale::depth(1.5, 4.0);
        assert_eq!(depth.colour(1.5), jet(0.0));
        assert_eq!(depth.colour(4.0), jet(1.0));
        assert_eq!(depth.colour(9.0), jet(1.0), "clamped");
        assert_eq!(depth.colour(f32::NAN), NO_DATA);
        let weight = ColourScale::weight("α", 1.0);
        assert_eq!(weight.colour(0.0), [68, 1, 84]);
        assert_eq!(weight.colour(1.0), [254, 232, 37]);
        assert_eq!(
            depth.tick_values(),
            vec![4.0, 3.375, 2.75, 2.125, 1.5],
            "top to bottom"
        );
        assert_eq!(depth.tick_label(2.125), "2.12");
        assert_eq!(ColourScale::depth(0.0, 80.0).tick_label(20.0), "20");
        assert_eq!(ColourScale::depth(1.0, 4.6).tick_label(1.9), "1.9");
        assert_eq!(ColourScale::weight("β", 5.0).tick_label(3.75), "3.75");
    }

    #[test]
    fn a_bars_strip_runs_from_the_maximum_on_top_to_the_minimum() {
        let scale = ColourScale::depth(0.8, 6.0);
        let bar = colour_bar(&scale, 200, 22);
        assert_eq!(bar.size(), (colour_bar_width(&scale), 200));
        let strip = strip_placement(&scale, 200, 22);
        assert!(strip.height > 100, "{strip:?}");
        let middle = strip.left + strip.width / 2;
        assert_eq!(bar.pixel(middle, strip.top), &scale.colour(6.0));
        assert_eq!(
            bar.pixel(middle, strip.top + strip.height - 1),
            &scale.colour(0.8)
        );
        // The title and the tick labels: light text right of the strip and above it.
        let text_pixels = (0..bar.height())
            .flat_map(|y| (0..bar.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let outside_strip = x >= strip.left + strip.width || y < strip.top;
                outside_strip && bar.pixel(x, y)[0] > 150
            })
            .count();
        assert!(text_pixels > 50, "{text_pixels}");
    }
}
