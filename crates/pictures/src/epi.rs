//! The EPI picture of the paper's Figs. 5–7, drawn from the slices `tcod_metrics::epi`
//! collects: for one image row, the x–t bands of the input, the output and the ground truth,
//! top to bottom, time running down. A temporally consistent video gives smooth streaks,
//! flicker shows as horizontal stripes.
//!
//! The three bands share one depth scale, the display range of the valid ground truth in the
//! slices (of input and output when it has none), in the depth colours of every other picture;
//! invalid depths are black.

use tcod_geometry::{is_valid_depth, Image};
use tcod_metrics::epi::{EpiError, EpiSlices};

use crate::panels::{
    arrange, shifted, with_titles, DepthRange, Direction, Layout, Panel, PanelScale, INPUT_LABEL,
    TRUTH_LABEL,
};

/// The slices' shared depth range: [`DepthRange::from_samples`] of the ground truth, or of
/// input and output where the ground truth has no valid depth; 0–1 m when nothing is valid.
pub fn epi_range(slices: &EpiSlices) -> DepthRange {
    let [input, output, truth] = slices.panels();
    let values = |panels: &[&[Vec<f32>]]| -> Vec<f32> {
        panels
            .iter()
            .flat_map(|panel| panel.iter().flatten())
            .copied()
            .filter(|&d| is_valid_depth(d))
            .collect()
    };
    DepthRange::from_samples(values(&[truth]))
        .or_else(|| DepthRange::from_samples(values(&[input, output])))
        .unwrap_or(DepthRange {
            near: 0.0,
            far: 1.0,
        })
}

/// The three bands (input, output, ground truth), each frame `rows_per_frame` pixels tall, in
/// the colours of `range`.
pub fn epi_panels(
    slices: &EpiSlices,
    range: DepthRange,
    rows_per_frame: usize,
) -> Result<[Image<u8>; 3], EpiError> {
    let width = slices.width().ok_or(EpiError::NoFrames)?;
    let rows_per_frame = rows_per_frame.max(1);
    let scale = range.scale();
    let render = |panel: &[Vec<f32>]| {
        let mut picture = Image::new(width, panel.len() * rows_per_frame, 3);
        for (t, values) in panel.iter().enumerate() {
            for (x, &d) in values.iter().enumerate() {
                let colour = scale.colour(if is_valid_depth(d) { d } else { f32::NAN });
                for r in 0..rows_per_frame {
                    picture
                        .pixel_mut(x, t * rows_per_frame + r)
                        .copy_from_slice(&colour);
                }
            }
        }
        picture
    };
    let [input, output, truth] = slices.panels();
    Ok([render(input), render(output), render(truth)])
}

/// Columns stretched `k`-fold (EPI bands keep their time axis, `rows_per_frame` per frame).
fn stretch_columns(image: &Image<u8>, k: usize) -> Image<u8> {
    let k = k.max(1);
    Image::from_fn(
        image.width() * k,
        image.height(),
        image.channels(),
        |x, y, c| image.get(x / k, y, c),
    )
}

/// The EPI picture: the bands of input, `output_label` and ground truth top to bottom, each
/// named, with the depth colour bar of the slices' range and a title naming the row and the
/// axes.
pub fn epi_picture(
    slices: &EpiSlices,
    rows_per_frame: usize,
    output_label: &str,
) -> Result<(Image<u8>, Layout), EpiError> {
    let range = epi_range(slices);
    let [input, output, truth] = epi_panels(slices, range, rows_per_frame)?;
    let stretch = match PanelScale::for_row(input.width(), 1) {
        PanelScale::Enlarge(k) => k,
        PanelScale::Shrink(_) => 1,
    };
    let panels = [
        Panel::new(INPUT_LABEL, stretch_columns(&input, stretch)),
        Panel::new(output_label, stretch_columns(&output, stretch)),
        Panel::new(TRUTH_LABEL, stretch_columns(&truth, stretch)),
    ];
    let (sheet, layout) = arrange(&panels, Direction::Column, &[range.scale()]);
    let first = format!("EPI of image row {}", slices.row());
    let second = format!(
        "x across, time down: {} frames, {} px each",
        slices.frames(),
        rows_per_frame.max(1)
    );
    let lines = [
        first.as_str(),
        second.as_str(),
        "smooth streaks = steady depth",
        "horizontal stripes = flicker",
    ];
    let titled = with_titles(&sheet, &lines);
    let rows = titled.height() - sheet.height();
    Ok((titled, shifted(layout, rows)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour_map::jet;

    #[test]
    fn bands_hold_the_chosen_row_over_time_in_the_depth_colours() {
        let depth = |t: usize| {
            Image::from_fn(6, 4, 1, |x, y, _| {
                if y == 2 {
                    1.0 + x as f32 + t as f32
                } else {
                    100.0
                }
            })
        };
        let mut slices = EpiSlices::new(2);
        for t in 0..3 {
            let mut output = depth(t);
            output.set(0, 2, 0, 0.0);
            slices.push(&depth(t), &output, &depth(0)).unwrap();
        }
        let range = epi_range(&slices);
        assert_eq!((range.near, range.far), (1.0, 6.0));
        let [input, output, truth] = epi_panels(&slices, range, 2).unwrap();
        assert_eq!(input.size(), (6, 6));
        // Input band, frame 1 (rows 2–3), x = 0: depth 2, a fifth of the range.
        assert_eq!(input.pixel(0, 3), &jet(0.2));
        // The output's hole is black; the truth band is static over time.
        assert_eq!(output.pixel(0, 0), &[0, 0, 0]);
        assert_eq!(truth.pixel(4, 0), truth.pixel(4, 5));
        let (picture, layout) = epi_picture(&slices, 2, "fused").unwrap();
        assert_eq!(layout.panels.len(), 3);
        assert!(picture.height() > 3 * 6);
        assert!(matches!(
            epi_panels(&EpiSlices::new(0), range, 1),
            Err(EpiError::NoFrames)
        ));
    }
}
