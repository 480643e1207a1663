//! Text on pictures: the Hack Regular TrueType font (shipped as bytes by the
//! `epaint_default_fonts` crate, so no font file or system font library is needed) rasterised
//! by `ab_glyph`, anti-aliased, into RGB images. Hack covers Latin, Greek (α, β, γ, Θ, Φ, …)
//! and the usual symbols (×, ±, °, →, …). Sizes are the height in pixels of a line of text
//! (ascender to descender).

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use tcod_geometry::Image;

/// The font every picture uses.
pub fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| {
        FontRef::try_from_slice(epaint_default_fonts::HACK_REGULAR)
            .expect("epaint_default_fonts ships a valid Hack Regular")
    })
}

/// True when the font has a glyph for `c` (others draw as the font's empty box).
pub fn has_glyph(c: char) -> bool {
    font().glyph_id(c).0 != 0
}

/// Height in pixels of a line of text of `size` (what [`draw_text`] may touch below `y`).
pub fn line_height(size: f32) -> usize {
    let scaled = font().as_scaled(PxScale::from(size));
    (scaled.ascent() - scaled.descent()).ceil() as usize
}

/// Width in pixels of `text` at `size` (advances and kerning).
pub fn text_width(text: &str, size: f32) -> usize {
    layout(text, size).1.ceil() as usize
}

/// The largest of `sizes` (tried in order) at which `text` fits in `width` pixels, else the
/// last one.
pub fn fitting_size(text: &str, width: usize, sizes: &[f32]) -> f32 {
    sizes
        .iter()
        .copied()
        .find(|&size| text_width(text, size) <= width)
        .or(sizes.last().copied())
        .unwrap_or(12.0)
}

/// The glyphs of `text` placed on one line whose top is y = 0, and the line's width.
fn layout(text: &str, size: f32) -> (Vec<ab_glyph::Glyph>, f32) {
    let scale = PxScale::from(size);
    let scaled = font().as_scaled(scale);
    let mut caret = 0.0f32;
    let mut previous = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(previous) = previous {
            caret += scaled.kern(previous, id);
        }
        glyphs.push(id.with_scale_and_position(scale, point(caret, scaled.ascent())));
        caret += scaled.h_advance(id);
        previous = Some(id);
    }
    (glyphs, caret)
}

/// The coverage (0–1) of `text` at `size`: a `text_width × line_height` mask, row-major.
pub struct TextMask {
    pub width: usize,
    pub height: usize,
    pub coverage: Vec<f32>,
}

/// Rasterises `text` at `size` into a coverage mask.
pub fn text_mask(text: &str, size: f32) -> TextMask {
    let (glyphs, advance) = layout(text, size);
    let (width, height) = (advance.ceil() as usize, line_height(size));
    let mut coverage = vec![0.0f32; width * height];
    for glyph in glyphs {
        let Some(outline) = font().outline_glyph(glyph) else {
            continue; // a space
        };
        let bounds = outline.px_bounds();
        outline.draw(|gx, gy, c| {
            let x = bounds.min.x as i64 + gx as i64;
            let y = bounds.min.y as i64 + gy as i64;
            if (0..width as i64).contains(&x) && (0..height as i64).contains(&y) {
                let cell = &mut coverage[y as usize * width + x as usize];
                *cell = (*cell + c).min(1.0);
            }
        });
    }
    TextMask {
        width,
        height,
        coverage,
    }
}

/// Draws `text` in `colour` into an RGB image with the top-left corner of its line at
/// `(x, y)`, blending by coverage; what falls outside the image is cut off.
pub fn draw_text(image: &mut Image<u8>, x: i64, y: i64, text: &str, colour: [u8; 3], size: f32) {
    assert_eq!(image.channels(), 3, "text is drawn into RGB images");
    let mask = text_mask(text, size);
    let (width, height) = (image.width() as i64, image.height() as i64);
    for my in 0..mask.height {
        for mx in 0..mask.width {
            let c = mask.coverage[my * mask.width + mx];
            let (px, py) = (x + mx as i64, y + my as i64);
            if c <= 0.0 || !(0..width).contains(&px) || !(0..height).contains(&py) {
                continue;
            }
            let pixel = image.pixel_mut(px as usize, py as usize);
            for (channel, &target) in pixel.iter_mut().zip(&colour) {
                *channel = (*channel as f32 * (1.0 - c) + target as f32 * c).round() as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_font_has_the_symbols_the_pictures_use() {
        for c in "αβγΘΦ×±°→ d_t d_f d_p 0123456789 ↓".chars() {
            assert!(c == ' ' || has_glyph(c), "no glyph for {c:?}");
        }
    }

    #[test]
    fn text_grows_with_size_and_length() {
        assert!(text_width("input depth", 20.0) > text_width("input depth", 10.0));
        assert!(text_width("input depth", 14.0) > text_width("input", 14.0));
        assert_eq!(text_width("", 14.0), 0);
        // Hack is monospaced: every character advances alike.
        assert_eq!(text_width("iiii", 14.0), text_width("WWWW", 14.0));
        assert!(
            (14..=18).contains(&line_height(14.0)),
            "{}",
            line_height(14.0)
        );
        assert_eq!(fitting_size("abc", 1, &[20.0, 10.0]), 10.0);
        assert_eq!(fitting_size("abc", 1000, &[20.0, 10.0]), 20.0);
    }

    #[test]
    fn drawn_text_stays_in_its_line_box_and_blends_by_coverage() {
        let mut image = Image::filled(120, 40, 3, 0u8);
        draw_text(&mut image, 10, 5, "Θ αβγ dg", [255, 255, 255], 16.0);
        let (w, h) = (text_width("Θ αβγ dg", 16.0), line_height(16.0));
        let mut lit = 0;
        let mut partial = 0;
        for y in 0..40 {
            for x in 0..120 {
                let v = image.get(x, y, 0);
                assert!(image.pixel(x, y).iter().all(|&c| c == v), "grey text");
                if v > 0 {
                    assert!(
                        (10..10 + w + 1).contains(&x) && (5..5 + h).contains(&y),
                        "({x}, {y}) outside the line box"
                    );
                    lit += 1;
                    partial += usize::from(v < 255);
                }
            }
        }
        assert!(lit > 100, "{lit} pixels lit");
        assert!(partial > 10, "anti-aliased edges: {partial}");
        // Cut off at the borders without panicking.
        draw_text(&mut image, -30, 35, "clipped", [255, 0, 0], 16.0);
        draw_text(&mut image, 200, 200, "outside", [255, 0, 0], 16.0);
    }
}
