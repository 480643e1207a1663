//! Labelled picture panels for people: a caption bar above a panel, many labelled panels on
//! a grid (a contact sheet) and a title bar across the top, written with the pictures'
//! [`font`](crate::font).

use crate::font::{draw_text, fitting_size, line_height, text_width};
use tcod_geometry::Image;

/// Blank pixels between the cells of a contact sheet and around its border.
pub const GAP: usize = 4;
/// Text sizes of captions, the first that fits the panel's width is used.
pub const CAPTION_SIZES: [f32; 4] = [16.0, 14.0, 12.0, 10.0];
/// Text sizes of titles, the first that fits the sheet's width is used.
pub const TITLE_SIZES: [f32; 5] = [20.0, 18.0, 16.0, 14.0, 12.0];
/// Height of the caption bar [`labelled`] puts above a panel (fits the largest caption size).
pub const CAPTION_HEIGHT: usize = 16 + 2 * 3;
/// Height of the title bar [`titled`] puts above a sheet (fits the largest title size).
pub const TITLE_HEIGHT: usize = 20 + 2 * 4;
/// Background of caption and title bars.
pub const BAR_COLOUR: [u8; 3] = crate::colour_bar::BAR_BACKGROUND;
/// Colour of caption and title text.
pub const TEXT_COLOUR: [u8; 3] = crate::colour_bar::BAR_TEXT;
/// Background of a contact sheet.
pub const SHEET_COLOUR: [u8; 3] = [64, 64, 64];
/// Pixels kept clear left and right of the text in a bar.
const TEXT_MARGIN: usize = 4;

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
/// text on dark, left-aligned: at the largest of [`CAPTION_SIZES`] that fits the panel's
/// width, cut off at the right edge if even the smallest is too wide.
pub fn labelled(panel: &Image<u8>, label: &str) -> Image<u8> {
    with_bar(panel, label, CAPTION_HEIGHT, &CAPTION_SIZES, false)
}

/// The sheet (as RGB) under a [`TITLE_HEIGHT`] bar with `title` centred, at the largest of
/// [`TITLE_SIZES`] that fits (left-aligned and cut off where none does).
pub fn titled(sheet: &Image<u8>, title: &str) -> Image<u8> {
    with_bar(sheet, title, TITLE_HEIGHT, &TITLE_SIZES, true)
}

/// As [`titled`], at the first of `sizes` that fits (each at most the largest title size).
pub fn titled_with_sizes(sheet: &Image<u8>, title: &str, sizes: &[f32]) -> Image<u8> {
    with_bar(sheet, title, TITLE_HEIGHT, sizes, true)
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
pub fn filled_rgb(width: usize, height: usize, colour: [u8; 3]) -> Image<u8> {
    Image::from_fn(width, height, 3, |_, _, c| colour[c])
}

/// `image` as RGB under a `bar_height` bar with `text` at the first of `sizes` that fits.
fn with_bar(
    image: &Image<u8>,
    text: &str,
    bar_height: usize,
    sizes: &[f32],
    centred: bool,
) -> Image<u8> {
    let rgb = to_rgb(image);
    let width = rgb.width();
    let room = width.saturating_sub(2 * TEXT_MARGIN);
    let size = fitting_size(text, room, sizes);
    let text_w = text_width(text, size);
    let x = if centred && text_w <= room {
        (width - text_w) / 2
    } else {
        TEXT_MARGIN
    };
    let y = bar_height.saturating_sub(line_height(size)) / 2;
    let mut bar = filled_rgb(width, bar_height, BAR_COLOUR);
    draw_text(&mut bar, x as i64, y as i64, text, TEXT_COLOUR, size);
    stack(&bar, &rgb)
}

/// `top` above `bottom` (both RGB of one width).
pub fn stack(top: &Image<u8>, bottom: &Image<u8>) -> Image<u8> {
    assert_eq!(top.width(), bottom.width(), "stacked images share a width");
    assert_eq!(top.channels(), bottom.channels());
    // Row-major storage: stacking two images of one width concatenates their samples.
    let mut data = top.data().to_vec();
    data.extend_from_slice(bottom.data());
    Image::from_vec(
        top.width(),
        top.height() + bottom.height(),
        top.channels(),
        data,
    )
    .expect("stacked images share width and channels")
}

/// Copies `source` into `target` with its top-left corner at `(x, y)`; it must fit.
pub fn blit(target: &mut Image<u8>, source: &Image<u8>, x: usize, y: usize) {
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

    /// Columns of `image` holding a pixel brighter than the bar's background.
    fn lit_columns(image: &Image<u8>) -> Vec<usize> {
        (0..image.width())
            .filter(|&x| (0..image.height()).any(|y| image.pixel(x, y)[0] > BAR_COLOUR[0] + 40))
            .collect()
    }

    #[test]
    fn labelled_puts_a_bar_above_the_unchanged_panel() {
        let panel = pattern(160, 30, 0x5a);
        let out = labelled(&panel, "input depth");
        assert_eq!(out.size(), (160, 30 + CAPTION_HEIGHT));
        assert_eq!(out.channels(), 3);
        assert_eq!(region(&out, 0, CAPTION_HEIGHT, 160, 30), panel);
        let bar = region(&out, 0, 0, 160, CAPTION_HEIGHT);
        let lit = lit_columns(&bar);
        assert!(!lit.is_empty(), "the label is drawn");
        // Left-aligned at the margin, as wide as the text at the largest size.
        let width = text_width("input depth", CAPTION_SIZES[0]);
        assert!(lit[0] >= TEXT_MARGIN && lit[0] < TEXT_MARGIN + 3, "{lit:?}");
        assert!(*lit.last().unwrap() <= TEXT_MARGIN + width);
        // Grey text on the grey bar: every pixel of the bar is grey.
        assert!(bar
            .data()
            .chunks_exact(3)
            .all(|p| p[0] == p[1] && p[1] == p[2]));
    }

    #[test]
    fn long_labels_shrink_then_clip() {
        let label = "a rather long label";
        let at_largest = text_width(label, CAPTION_SIZES[0]);
        let narrow = labelled(&pattern(at_largest - 10, 5, 1), label);
        let lit = lit_columns(&region(&narrow, 0, 0, narrow.width(), CAPTION_HEIGHT));
        assert!(*lit.last().unwrap() < at_largest - 10, "shrunk to fit");
        // Far too long for the smallest size: cut off, no panic, no text below the bar.
        let tiny = labelled(&pattern(20, 5, 1), "a very long label that cannot fit");
        assert_eq!(tiny.size(), (20, 5 + CAPTION_HEIGHT));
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
    fn titled_puts_a_centred_title_bar_above_the_sheet() {
        let sheet = pattern(320, 40, 3);
        let out = titled(&sheet, "TCOD fusion");
        assert_eq!(out.size(), (320, 40 + TITLE_HEIGHT));
        assert_eq!(region(&out, 0, TITLE_HEIGHT, 320, 40), sheet);
        let lit = lit_columns(&region(&out, 0, 0, 320, TITLE_HEIGHT));
        let (first, last) = (lit[0], *lit.last().unwrap());
        assert!(first.abs_diff(319 - last) <= 4, "centred: {first} {last}");
    }
}
