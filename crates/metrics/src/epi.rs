//! The data of an epipolar-plane image (EPI), as in the paper's Figs. 5–7: for one image row,
//! the x–t slices of the input depth, the output depth and the ground truth, collected frame by
//! frame. `tcod_pictures::epi` draws them (time downwards: a temporally consistent video gives
//! smooth streaks, flicker shows as horizontal banding).

use tcod_geometry::DepthMap;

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

    /// The image row the slices were taken from.
    pub fn row(&self) -> usize {
        self.row
    }

    /// Frames collected so far.
    pub fn frames(&self) -> usize {
        self.input.len()
    }

    /// Width of the slices (`None` before the first frame).
    pub fn width(&self) -> Option<usize> {
        self.width
    }

    /// The slices of input, output and ground truth, one row per frame in time order.
    pub fn panels(&self) -> [&[Vec<f32>]; 3] {
        [&self.input, &self.output, &self.truth]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tcod_geometry::Image;

    #[test]
    fn slices_hold_the_chosen_row_over_time() {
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
            slices.push(&depth(t), &depth(t + 1), &depth(0)).unwrap();
        }
        assert_eq!((slices.frames(), slices.width()), (3, Some(6)));
        let [input, output, truth] = slices.panels();
        assert_eq!(input[1], vec![2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
        assert_eq!(output[2][0], 4.0);
        assert_eq!(truth[0], truth[2]);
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
    }
}
