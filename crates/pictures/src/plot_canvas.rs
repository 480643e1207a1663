//! A `plotters` drawing backend over an RGB [`Image<u8>`], whose text goes through the
//! pictures' own [`font`](crate::font): plots then need no font feature of plotters (which
//! would bring system font libraries) and read like the other pictures.

use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};
use tcod_geometry::Image;

use crate::font::{line_height, text_mask, text_width};

/// Never raised: drawing into memory cannot fail.
#[derive(Debug, thiserror::Error)]
#[error("plot canvas error")]
pub struct CanvasError;

/// An RGB image that plotters draws on (`plotters::prelude::IntoDrawingArea` makes it a
/// drawing area; the image holds the plot once the area is dropped).
pub struct PlotCanvas<'a> {
    image: &'a mut Image<u8>,
}

impl<'a> PlotCanvas<'a> {
    /// Draws into `image`, which must be RGB.
    pub fn new(image: &'a mut Image<u8>) -> Self {
        assert_eq!(image.channels(), 3, "plots are drawn into RGB images");
        Self { image }
    }

    fn blend(&mut self, (x, y): BackendCoord, colour: BackendColor, weight: f64) {
        let (width, height) = self.image.size();
        if x < 0 || y < 0 || x as usize >= width || y as usize >= height {
            return;
        }
        let a = (colour.alpha * weight).clamp(0.0, 1.0) as f32;
        if a <= 0.0 {
            return;
        }
        let pixel = self.image.pixel_mut(x as usize, y as usize);
        for (channel, &target) in pixel
            .iter_mut()
            .zip(&[colour.rgb.0, colour.rgb.1, colour.rgb.2])
        {
            *channel = (*channel as f32 * (1.0 - a) + target as f32 * a).round() as u8;
        }
    }
}

impl DrawingBackend for PlotCanvas<'_> {
    type ErrorType = CanvasError;

    fn get_size(&self) -> (u32, u32) {
        (self.image.width() as u32, self.image.height() as u32)
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<CanvasError>> {
        Ok(())
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<CanvasError>> {
        Ok(())
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        colour: BackendColor,
    ) -> Result<(), DrawingErrorKind<CanvasError>> {
        self.blend(point, colour, 1.0);
        Ok(())
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<CanvasError>> {
        let colour = style.color();
        let mask = text_mask(text, style.size() as f32);
        let (width, height) = (mask.width as i32, mask.height as i32);
        // As plotters' own text: anchor in the text's frame, then the rotation.
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let transform = style.transform();
        for my in 0..height {
            for mx in 0..width {
                let coverage = mask.coverage[(my * width + mx) as usize];
                if coverage > 0.0 {
                    let (x, y) = transform.transform(mx + dx, my + dy);
                    self.blend((pos.0 + x, pos.1 + y), colour, coverage as f64);
                }
            }
        }
        Ok(())
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<CanvasError>> {
        let size = style.size() as f32;
        Ok((text_width(text, size) as u32, line_height(size) as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::prelude::*;

    #[test]
    fn plotters_draws_lines_and_text_on_the_canvas() {
        let mut image = Image::filled(200, 120, 3, 255u8);
        {
            let area = PlotCanvas::new(&mut image).into_drawing_area();
            let mut chart = ChartBuilder::on(&area)
                .caption("Θ loss", ("sans-serif", 16))
                .x_label_area_size(20)
                .y_label_area_size(30)
                .build_cartesian_2d(0f64..10.0, 0f64..1.0)
                .unwrap();
            chart.configure_mesh().draw().unwrap();
            chart
                .draw_series(LineSeries::new(
                    (0..=10).map(|x| (x as f64, x as f64 / 10.0)),
                    &RED,
                ))
                .unwrap();
            area.present().unwrap();
        }
        let red = image
            .data()
            .chunks_exact(3)
            .filter(|p| p[0] > 200 && p[1] < 60 && p[2] < 60)
            .count();
        assert!(red > 60, "the line is drawn: {red} red pixels");
        // The caption is dark text in the top rows.
        let dark_top = (0..200)
            .flat_map(|x| (0..18).map(move |y| (x, y)))
            .filter(|&(x, y)| image.pixel(x, y)[0] < 100)
            .count();
        assert!(dark_top > 20, "the caption is drawn: {dark_top}");
    }
}
