//! Epipolar-plane-image (EPI) pictures, as in the paper's Figs. 5–7: for one image row, the
//! x–t slice of the input depth, the output depth and the ground truth, stacked top to bottom.
//! Time runs downwards; a temporally consistent video gives smooth streaks, flicker shows as
//! horizontal banding.
//!
//! Colour map: jet (blue → cyan → yellow → red, piecewise linear in each channel) over one depth
//! range shared by the three panels — the 2nd to 98th percentile of the valid ground truth in
//! the slice. Jet's hue changes fast everywhere, so small depth changes between frames are
//! visible, which is what these pictures are for. Invalid depths are black; panels are
//! separated by white bars.

use std::path::{Path, PathBuf};
use tcod_geometry::{is_valid_depth, DepthMap, Image};

/// Height in pixels of the white bar between panels.
const SEPARATOR: usize = 2;

/// Errors of EPI pictures.
#[derive(Debug, thiserror::Error)]
pub enum EpiError {
    #[error("EPI row {row} is outside frame {frame}, which has {height} rows")]
    RowOutside {
        row: usize,
        frame: usize,
        height: usize,
    },
    #[error("EPI frame {frame}: the {panel} is {found} px wide, the first frame {expected}")]
    WidthMismatch {
        frame: usize,
        panel: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("an EPI picture needs at least one frame")]
    NoFrames,
    #[error("{}: cannot write the EPI picture: {source}", .path.display())]
    Write {
        path: PathBuf,
        source: image::ImageError,
    },
}

/// The jet colour of `t` in [0, 1] (clamped), as 8-bit RGB.
pub fn jet(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let channel =
        |centre: f32| ((1.5 - (4.0 * t - centre).abs()).clamp(0.0, 1.0) * 255.0).round() as u8;
    [channel(3.0), channel(2.0), channel(1.0)]
}

/// Rows of one image row collected over time for the three panels.
#[derive(Clone, Debug)]
pub struct EpiSlices {
    row: usize,
    width: Option<usize>,
    input: Vec<Vec<f32>>,
    output: Vec<Vec<f32>>,
    truth: Vec<Vec<f32>>,
}

impl EpiSlices {
    pub fn new(row: usize) -> Self {
        Self {
            row,
            width: None,
            input: vec![],
            output: vec![],
            truth: vec![],
        }
    }

    /// Adds the next frame's input, output and ground-truth depth.
    pub fn push(
        &mut self,
        input: &DepthMap,
        output: &DepthMap,
        truth: &DepthMap,
    ) -> Result<(), EpiError> {
        let frame = self.input.len();
        let width = *self.width.get_or_insert(input.width());
        for (panel, map) in [
            ("input", input),
            ("output", output),
            ("ground truth", truth),
        ] {
            if self.row >= map.height() {
                return Err(EpiError::RowOutside {
                    row: self.row,
                    frame,
                    height: map.height(),
                });
            }
            if map.width() != width {
                return Err(EpiError::WidthMismatch {
                    frame,
                    panel,
                    expected: width,
                    found: map.width(),
                });
            }
        }
        let row = |map: &DepthMap| map.channel(0).row(self.row).to_vec();
        self.input.push(row(input));
        self.output.push(row(output));
        self.truth.push(row(truth));
        Ok(())
    }

    /// The colour range: 2nd–98th percentile of the valid ground truth (of every panel when
    /// the ground truth has none).
    pub fn depth_range(&self) -> Option<(f32, f32)> {
        let collect = |panels: &[&Vec<Vec<f32>>]| -> Vec<f32> {
            panels
                .iter()
                .flat_map(|p| p.iter().flatten())
                .copied()
                .filter(|&d| is_valid_depth(d))
                .collect()
        };
        let mut values = collect(&[&self.truth]);
        if values.is_empty() {
            values = collect(&[&self.input, &self.output]);
        }
        if values.is_empty() {
            return None;
        }
        values.sort_unstable_by(f32::total_cmp);
        let at = |q: f32| values[((values.len() - 1) as f32 * q).round() as usize];
        let (low, high) = (at(0.02), at(0.98));
        Some(if high > low {
            (low, high)
        } else {
            (low, low + 1.0)
        })
    }

    /// The image row the slices were taken from.
    pub fn row(&self) -> usize {
        self.row
    }

    /// Frames collected so far.
    pub fn frames(&self) -> usize {
        self.input.len()
    }

    /// The three panels (input, output, ground truth), each frame `rows_per_frame` pixels
    /// tall, coloured over [`EpiSlices::depth_range`].
    pub fn render_panels(&self, rows_per_frame: usize) -> Result<[Image<u8>; 3], EpiError> {
        let width = self.width.ok_or(EpiError::NoFrames)?;
        let rows_per_frame = rows_per_frame.max(1);
        let (low, high) = self.depth_range().unwrap_or((0.0, 1.0));
        let render = |panel: &Vec<Vec<f32>>| {
            let mut picture = Image::new(width, panel.len() * rows_per_frame, 3);
            for (t, values) in panel.iter().enumerate() {
                for (x, &d) in values.iter().enumerate() {
                    let colour = if is_valid_depth(d) {
                        jet((d - low) / (high - low))
                    } else {
                        [0, 0, 0]
                    };
                    for r in 0..rows_per_frame {
                        picture
                            .pixel_mut(x, t * rows_per_frame + r)
                            .copy_from_slice(&colour);
                    }
                }
            }
            picture
        };
        Ok([
            render(&self.input),
            render(&self.output),
            render(&self.truth),
        ])
    }

    /// Renders the picture, each frame `rows_per_frame` pixels tall: the three panels of
    /// [`EpiSlices::render_panels`] stacked, white bars between them.
    pub fn render(&self, rows_per_frame: usize) -> Result<Image<u8>, EpiError> {
        let panels = self.render_panels(rows_per_frame)?;
        let (width, panel_height) = panels[0].size();
        let height = 3 * panel_height + 2 * SEPARATOR;
        let mut picture = Image::filled(width, height, 3, 255u8);
        for (p, panel) in panels.iter().enumerate() {
            let top = p * (panel_height + SEPARATOR);
            let start = picture.index(0, top, 0);
            picture.data_mut()[start..start + panel.data().len()].copy_from_slice(panel.data());
        }
        Ok(picture)
    }
}

/// Writes an 8-bit RGB picture as PNG.
pub fn write_png(path: &Path, picture: &Image<u8>) -> Result<(), EpiError> {
    assert_eq!(picture.channels(), 3, "an EPI picture is RGB");
    image::save_buffer(
        path,
        picture.data(),
        picture.width() as u32,
        picture.height() as u32,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|source| EpiError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jet_runs_from_blue_to_red() {
        assert_eq!(jet(0.0), [0, 0, 128]);
        assert_eq!(jet(0.5), [128, 255, 128]);
        assert_eq!(jet(1.0), [128, 0, 0]);
        assert_eq!(jet(-3.0), jet(0.0));
    }

    #[test]
    fn panels_hold_the_chosen_row_over_time() {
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
        let picture = slices.render(2).unwrap();
        assert_eq!(picture.size(), (6, 3 * 6 + 2 * SEPARATOR));
        let (low, high) = slices.depth_range().unwrap();
        assert_eq!((low, high), (1.0, 6.0));
        // Input panel, frame 1 (rows 2–3), x = 0: depth 2.
        assert_eq!(picture.pixel(0, 3), &jet(0.2));
        // The output's hole is black; the separator is white; the truth panel is static.
        assert_eq!(picture.pixel(0, 6 + SEPARATOR), &[0, 0, 0]);
        assert_eq!(picture.pixel(3, 6), &[255, 255, 255]);
        let truth_top = 2 * (6 + SEPARATOR);
        assert_eq!(picture.pixel(4, truth_top), picture.pixel(4, truth_top + 5));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("epi.png");
        write_png(&path, &picture).unwrap();
        let back = image::open(&path).unwrap().to_rgb8();
        assert_eq!(back.as_raw(), picture.data());
    }

    #[test]
    fn bad_rows_and_widths_are_errors() {
        let map = Image::filled(5, 3, 1, 1.0f32);
        let mut slices = EpiSlices::new(3);
        assert!(matches!(
            slices.push(&map, &map, &map),
            Err(EpiError::RowOutside {
                row: 3,
                height: 3,
                ..
            })
        ));
        let mut slices = EpiSlices::new(0);
        slices.push(&map, &map, &map).unwrap();
        let wide = Image::filled(6, 3, 1, 1.0f32);
        assert!(matches!(
            slices.push(&map, &wide, &map),
            Err(EpiError::WidthMismatch {
                panel: "output",
                ..
            })
        ));
        assert!(matches!(
            EpiSlices::new(0).render(1),
            Err(EpiError::NoFrames)
        ));
    }
}
