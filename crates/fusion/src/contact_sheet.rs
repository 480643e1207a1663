//! Labelled picture panels for people: a caption bar above a panel, many labelled panels on
//! a grid (a contact sheet) and a title bar across the top, written with the built-in
//! [`font`](crate::font).

use crate::font::{draw_text, text_height, text_width};
use tcod_geometry::Image;

/// Blank pixels between the cells of a contact sheet and around its border.
pub const GAP: usize = 4;
/// Height of the caption bar [`labelled`] puts above a panel (fits scale-2 text).
pub const CAPTION_HEIGHT: usize = 2 * crate::font::GLYPH_HEIGHT + 2 * 3;
/// Height of the title bar [`titled`] puts above a sheet (fits scale-3 text).
pub const TITLE_HEIGHT: usize = 3 * crate::font::GLYPH_HEIGHT + 2 * 4;
/// Background of caption and title bars.
pub const BAR_COLOUR: [u8; 3] = [24, 24, 24];
/// Colour of caption and title text.
pub const TEXT_COLOUR: [u8; 3] = [235, 235, 235];
/// Background of a contact sheet.
pub const SHEET_COLOUR: [u8; 3] = [64, 64, 64];
/// Pixels kept clear left and right of the text in a bar.
const TEXT_MARGIN: usize = 3;

/// The panel as 3-channel RGB: one channel (and grey + alpha) becomes grey, more than three
/// channels lose the extra ones (alpha), no channels at all give black.
pub fn to_rgb(panel: &Image<u8>) -> Image<u8> {
    match panel.channels() {
        3 => panel.clone(),
        0 => Image::new(panel.width(), panel.height(), 3),
        1 | 2 => Image::from_fn(panel.width(), panel.height(), 3, |x, y, _| {
            panel.get(x, y, 0)
        }),
        _ => Image::from_fn(panel.width(), panel.height(), 3, |x, y, c| {
            panel.get(x, y, c)
        }),
    }
}

/// The panel (as RGB, see [`to_rgb`]) under a [`CAPTION_HEIGHT`] bar with `label` in light
/// text on dark, left-aligned: at scale 2 where it fits the panel's width, else at scale 1,
/// cut off at the right edge if even that is too wide.
pub fn labelled(panel: &Image<u8>, label: &str) -> Image<u8> {
    with_bar(panel, label, CAPTION_HEIGHT, &[2, 1], false)
}

/// The sheet (as RGB) under a [`TITLE_HEIGHT`] bar with `title` centred, at the largest of
/// scales 3, 2, 1 that fits (left-aligned and cut off where none does).
pub fn titled(sheet: &Image<u8>, title: &str) -> Image<u8> {
    with_bar(sheet, title, TITLE_HEIGHT, &[3, 2, 1], true)
}

/// Labelled panels (see [`labelled`]) in reading order on a grid of `columns` columns
/// (0 counts as 1; never more than there are panels), [`GAP`] pixels apart and from the
/// border, on a dark grey background. Every cell is as large as the largest labelled panel;
/// each panel sits in its cell's top-left corner. No panels give a small blank sheet.
pub fn contact_sheet(panels: &[(String, Image<u8>)], columns: usize) -> Image<u8> {
    if panels.is_empty() {
        return filled_rgb(2 * GAP, 2 * GAP, SHEET_COLOUR);
    }
    let cells: Vec<Image<u8>> = panels
        .iter()
        .map(|(label, panel)| labelled(panel, label))
        .collect();
    let columns = columns.clamp(1, cells.len());
    let rows = cells.len().div_ceil(columns);
    let cell_width = cells.iter().map(Image::width).max().unwrap_or(0);
    let cell_height = cells.iter().map(Image::height).max().unwrap_or(0);
    let mut sheet = filled_rgb(
        columns * cell_width + (columns + 1) * GAP,
        rows * cell_height + (rows + 1) * GAP,
        SHEET_COLOUR,
    );
    for (i, cell) in cells.iter().enumerate() {
        let (column, row) = (i % columns, i / columns);
        let x = GAP + column * (cell_width + GAP);
        let y = GAP + row * (cell_height + GAP);
        blit(&mut sheet, cell, x, y);
    }
    sheet
}

/// An RGB image of one colour.
fn filled_rgb(width: usize, height: usize, colour: [u8; 3]) -> Image<u8> {
    Image::from_fn(width, height, 3, |_, _, c| colour[c])
}

/// `image` as RGB under a `bar_height` bar with `text` at the first of `scales` that fits.
fn with_bar(
    image: &Image<u8>,
    text: &str,
    bar_height: usize,
    scales: &[usize],
    centred: bool,
) -> Image<u8> {
    let rgb = to_rgb(image);
    let width = rgb.width();
    let fitting = scales
        .iter()
        .copied()
        .find(|&scale| text_width(text, scale) + 2 * TEXT_MARGIN <= width);
    let scale = fitting.unwrap_or_else(|| scales.last().copied().unwrap_or(1));
    let x = match fitting {
        Some(_) if centred => (width - text_width(text, scale)) / 2,
        _ => TEXT_MARGIN,
    };
    let y = bar_height.saturating_sub(text_height(scale)) / 2;
    let mut bar = filled_rgb(width, bar_height, BAR_COLOUR);
    draw_text(&mut bar, x, y, text, TEXT_COLOUR, scale);
    // Row-major storage: stacking two images of one width concatenates their samples.
    let mut data = bar.into_vec();
    data.extend_from_slice(rgb.data());
    Image::from_vec(width, bar_height + rgb.height(), 3, data)
        .expect("bar and image share width and channels")
}

/// Copies `source` into `target` with its top-left corner at `(x, y)`; it must fit.
fn blit(target: &mut Image<u8>, source: &Image<u8>, x: usize, y: usize) {
    assert_eq!(target.channels(), source.channels());
    assert!(x + source.width() <= target.width() && y + source.height() <= target.height());
    if source.width() == 0 {
        return;
    }
    for row in 0..source.height() {
        let start = target.index(x, y + row, 0);
        target.data_mut()[start..start + source.row(row).len()].copy_from_slice(source.row(row));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::font::glyph;

    /// A panel of a recognisable pattern, different at every pixel of small panels.
    fn pattern(width: usize, height: usize, seed: u8) -> Image<u8> {
        Image::from_fn(width, height, 3, |x, y, c| {
            (x * 7 + y * 13 + c * 5) as u8 ^ seed
        })
    }

    fn region(image: &Image<u8>, x: usize, y: usize, width: usize, height: usize) -> Image<u8> {
        Image::from_fn(width, height, image.channels(), |i, j, c| {
            image.get(x + i, y + j, c)
        })
    }

    fn count_colour(image: &Image<u8>, colour: [u8; 3]) -> usize {
        image
            .data()
            .chunks_exact(3)
            .filter(|p| *p == colour)
            .count()
    }

    fn lit_bits(text: &str) -> usize {
        text.chars()
            .flat_map(glyph)
            .map(|row| row.count_ones() as usize)
            .sum()
    }

    #[test]
    fn labelled_puts_a_bar_above_the_unchanged_panel() {
        let panel = pattern(80, 30, 0x5a);
        let out = labelled(&panel, "input depth");
        assert_eq!(out.size(), (80, 30 + CAPTION_HEIGHT));
        assert_eq!(out.channels(), 3);
        assert_eq!(region(&out, 0, CAPTION_HEIGHT, 80, 30), panel);
        let bar = region(&out, 0, 0, 80, CAPTION_HEIGHT);
        let text = count_colour(&bar, TEXT_COLOUR);
        assert!(text > 0, "the label is drawn");
        assert_eq!(
            text + count_colour(&bar, BAR_COLOUR),
            80 * CAPTION_HEIGHT,
            "the bar holds only text and background"
        );
    }

    #[test]
    fn labelled_uses_scale_two_where_it_fits_else_one_else_clips() {
        // "abc" at scale 2 is 34 px wide: it fits 60 px, so 4 samples per font pixel.
        let wide = labelled(&pattern(60, 5, 1), "abc");
        assert_eq!(count_colour(&wide, TEXT_COLOUR), lit_bits("abc") * 4);
        // 8 characters at scale 2 is 94 px, at scale 1 it is 47 px: scale 1 in 60 px.
        let label = "abcdefgh";
        let narrow = labelled(&pattern(60, 5, 1), label);
        assert_eq!(count_colour(&narrow, TEXT_COLOUR), lit_bits(label));
        // Far too long for scale 1: cut off, no panic, no text below the bar.
        let long = "a very long label that cannot fit in twenty pixels";
        let tiny = labelled(&pattern(20, 5, 1), long);
        assert_eq!(tiny.size(), (20, 5 + CAPTION_HEIGHT));
        let text = count_colour(&tiny, TEXT_COLOUR);
        assert!(text > 0 && text < lit_bits(long));
        assert_eq!(region(&tiny, 0, CAPTION_HEIGHT, 20, 5), pattern(20, 5, 1));
        // An empty panel still gets its (empty) bar.
        assert_eq!(
            labelled(&Image::new(0, 0, 3), "x").size(),
            (0, CAPTION_HEIGHT)
        );
    }

    #[test]
    fn labelled_expands_grey_panels_and_drops_alpha() {
        let grey = Image::from_fn(4, 3, 1, |x, y, _| (x * 10 + y) as u8);
        let out = labelled(&grey, "g");
        for y in 0..3 {
            for x in 0..4 {
                let v = (x * 10 + y) as u8;
                assert_eq!(out.pixel(x, y + CAPTION_HEIGHT), &[v, v, v]);
            }
        }
        let rgba = Image::from_fn(2, 2, 4, |_, _, c| [1, 2, 3, 4][c]);
        assert_eq!(
            to_rgb(&rgba),
            Image::from_fn(2, 2, 3, |_, _, c| [1, 2, 3][c])
        );
    }

    #[test]
    fn contact_sheet_lays_five_panels_on_three_columns() {
        let sizes = [(40, 30), (50, 20), (30, 35), (20, 20), (45, 10)];
        let panels: Vec<(String, Image<u8>)> = sizes
            .iter()
            .enumerate()
            .map(|(i, &(w, h))| (format!("panel {i}"), pattern(w, h, i as u8 * 40)))
            .collect();
        let sheet = contact_sheet(&panels, 3);
        let (cell_w, cell_h) = (50, 35 + CAPTION_HEIGHT);
        assert_eq!(sheet.size(), (3 * cell_w + 4 * GAP, 2 * cell_h + 3 * GAP));
        for (i, (label, panel)) in panels.iter().enumerate() {
            let x = GAP + (i % 3) * (cell_w + GAP);
            let y = GAP + (i / 3) * (cell_h + GAP);
            let cell = labelled(panel, label);
            assert_eq!(
                region(&sheet, x, y, cell.width(), cell.height()),
                cell,
                "{i}"
            );
            let below = region(&sheet, x, y + CAPTION_HEIGHT, panel.width(), panel.height());
            assert_eq!(&below, panel, "panel {i} is copied unchanged");
        }
        // The gaps, the unused part of a cell and the empty sixth cell are background.
        assert_eq!(sheet.pixel(0, 0), &SHEET_COLOUR);
        assert_eq!(sheet.pixel(GAP + 45, GAP + 5), &SHEET_COLOUR);
        assert_eq!(
            sheet.pixel(sheet.width() - GAP - 1, sheet.height() - GAP - 1),
            &SHEET_COLOUR
        );
    }

    #[test]
    fn contact_sheet_edge_cases_do_not_panic() {
        let empty = contact_sheet(&[], 3);
        assert!(empty.width() > 0 && empty.height() > 0);
        assert_eq!(count_colour(&empty, SHEET_COLOUR), empty.pixel_count());
        let panels = vec![
            ("a".to_string(), pattern(10, 10, 0)),
            ("b".to_string(), pattern(10, 10, 1)),
        ];
        let stacked = contact_sheet(&panels, 0);
        assert_eq!(
            stacked.size(),
            (10 + 2 * GAP, 2 * (10 + CAPTION_HEIGHT) + 3 * GAP)
        );
        let row = contact_sheet(&panels, 10);
        assert_eq!(
            row.size(),
            (2 * 10 + 3 * GAP, 10 + CAPTION_HEIGHT + 2 * GAP)
        );
    }

    #[test]
    fn titled_puts_a_title_bar_above_the_sheet() {
        let sheet = pattern(220, 40, 3);
        let out = titled(&sheet, "TCOD fusion");
        assert_eq!(out.size(), (220, 40 + TITLE_HEIGHT));
        assert_eq!(region(&out, 0, TITLE_HEIGHT, 220, 40), sheet);
        let bar = region(&out, 0, 0, 220, TITLE_HEIGHT);
        assert_eq!(count_colour(&bar, TEXT_COLOUR), lit_bits("TCOD fusion") * 9);
        // Centred: as much background left of the text as right of it (within a pixel).
        let columns_lit: Vec<usize> = (0..220)
            .filter(|&x| (0..TITLE_HEIGHT).any(|y| bar.pixel(x, y) == TEXT_COLOUR))
            .collect();
        let (first, last) = (columns_lit[0], *columns_lit.last().unwrap());
        assert!(first.abs_diff(219 - last) <= 3, "{first} {last}");
    }

    #[test]
    fn contact_sheet_example_png_round_trips() {
        let ramp = Image::from_fn(96, 64, 1, |x, y, _| ((x + y) * 255 / 158) as u8);
        let jet =
            crate::pictures::colourise(&Image::from_fn(96, 64, 1, |x, _, _| x as f32), 0.0, 95.0);
        let mut font = Image::new(200, 64, 3);
        let printable: String = (' '..='~').collect();
        for (i, line) in printable.as_bytes().chunks(32).enumerate() {
            let line = std::str::from_utf8(line).unwrap();
            draw_text(&mut font, 2, 2 + 10 * i, line, [255, 255, 0], 1);
        }
        draw_text(&mut font, 2, 34, "αβγδεθλμπρστφ ΘΦΔØ", [0, 255, 255], 1);
        draw_text(&mut font, 2, 44, "×±°²³·…→←≈ ж", [255, 128, 255], 1);
        let panels = vec![
            ("RGB 0123456789".to_string(), pattern(96, 64, 0)),
            ("input depth".to_string(), ramp),
            ("output depth (m)".to_string(), jet),
            ("printable ASCII + symbols".to_string(), font),
            ("α, β, γ maps".to_string(), pattern(64, 48, 99)),
        ];
        let sheet = titled(&contact_sheet(&panels, 3), "Frame 42: Θ + Φ, AbsRel 0.051");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sheet.png");
        tcod_data::formats::rgb::write_rgb8(&path, &sheet).unwrap();
        assert_eq!(tcod_data::formats::rgb::read_rgb8(&path).unwrap(), sheet);
        if let Some(keep) = std::env::var_os("TCOD_CONTACT_SHEET_PNG") {
            tcod_data::formats::rgb::write_rgb8(keep, &sheet).unwrap();
        }
    }
}
