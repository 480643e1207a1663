//! `RUN/curves.png`, the run's progress at a glance, drawn from `log.jsonl` (see
//! `tcod_train::run::log`) with plotters: on top the training loss and each of its terms against
//! steps (log scale: the terms differ by orders of magnitude) with the validation loss as
//! dots; below, the validation L1 of each depth against steps (Θ: d_f, Θ's blend, against the
//! input d_t and the prior d_p it blends; Φ: its input). Rewritten after every validation.

use std::path::{Path, PathBuf};

use crate::font::{draw_text, line_height, text_width};
use crate::plot_canvas::PlotCanvas;
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;
use serde_json::Value;
use tcod_data::formats::StagedFile;
use tcod_geometry::Image;

/// The picture's file name in a run folder.
pub const CURVES_FILE: &str = "curves.png";

const WIDTH: usize = 1120;
/// The column right of the charts that holds their legends.
const LEGEND_WIDTH: usize = 230;
const CHART_HEIGHT: usize = 380;
const BACKGROUND: [u8; 3] = [255, 255, 255];
/// Distinct colours, in the order series are drawn.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Why the curves could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum CurvesError {
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: line {line} is not a JSON object: {what}", .path.display())]
    BadLine {
        path: PathBuf,
        line: usize,
        what: String,
    },
    #[error("{}: no training step logged yet", .0.display())]
    Empty(PathBuf),
    #[error("{}: {0}", .path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: tcod_data::DataError,
    },
    #[error("drawing the curves: {0}")]
    Draw(String),
}

/// One named series of (step, value) points.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
}

/// The series of a run's log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Curves {
    /// `loss` first, then each loss term, in the order the log first names them.
    pub training: Vec<Series>,
    /// `val_loss`.
    pub validation_loss: Option<Series>,
    /// `val_l1_*`, one per depth.
    pub validation_l1: Vec<Series>,
}

/// Keys of a step line that are not loss terms.
const NOT_TERMS: [&str; 4] = ["step", "epoch", "lr", "samples_per_s"];

fn push(series: &mut Vec<Series>, name: &str, point: (f64, f64)) {
    match series.iter_mut().find(|s| s.name == name) {
        Some(s) => s.points.push(point),
        None => series.push(Series {
            name: name.to_string(),
            points: vec![point],
        }),
    }
}

/// Reads the series of `log.jsonl`; non-finite values (logged as null) are left out.
pub fn read_log(path: &Path) -> Result<Curves, CurvesError> {
    let text = std::fs::read_to_string(path).map_err(|source| CurvesError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut curves = Curves::default();
    let mut validation = Vec::new();
    for (index, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |what: String| CurvesError::BadLine {
            path: path.to_path_buf(),
            line: index + 1,
            what,
        };
        let value: Value = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        let object = value
            .as_object()
            .ok_or_else(|| bad("not an object".into()))?;
        let step = object
            .get("step")
            .and_then(Value::as_f64)
            .ok_or_else(|| bad("no step".into()))?;
        let is_step_line = object.contains_key("loss");
        for (key, value) in object {
            let Some(value) = value.as_f64().filter(|v| v.is_finite()) else {
                continue;
            };
            if is_step_line && !NOT_TERMS.contains(&key.as_str()) {
                push(&mut curves.training, key, (step, value));
            } else if !is_step_line && key.starts_with("val_") {
                push(&mut validation, key, (step, value));
            }
        }
    }
    if curves.training.is_empty() {
        return Err(CurvesError::Empty(path.to_path_buf()));
    }
    // The loss itself first.
    curves
        .training
        .sort_by_key(|s| if s.name == "loss" { 0 } else { 1 });
    // Θ's output first, then what it blends.
    let order = ["val_l1_fused", "val_l1_depth", "val_l1_prior"];
    validation.sort_by_key(|s| {
        order
            .iter()
            .position(|&o| o == s.name)
            .unwrap_or(order.len())
    });
    for series in validation {
        if series.name == "val_loss" {
            curves.validation_loss = Some(series);
        } else if series.name.starts_with("val_l1_") {
            curves.validation_l1.push(series);
        }
    }
    Ok(curves)
}

/// What a validation L1 series measures, for the legend.
fn l1_legend(name: &str) -> String {
    match name {
        "val_l1_fused" => "d_f (Θ's output)".into(),
        "val_l1_depth" => "d_t (input)".into(),
        "val_l1_prior" => "d_p (prior)".into(),
        "val_l1_input" => "input depth".into(),
        other => other.trim_start_matches("val_l1_").into(),
    }
}

/// The range of a set of series' values, padded so lines do not touch the frame; `log`
/// ranges stay positive.
fn value_range(series: &[&Series], log: bool) -> (f64, f64) {
    let values = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .filter(|v| !log || *v > 0.0);
    let (low, high) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !low.is_finite() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        (low / 1.5, high * 1.5)
    } else {
        let pad = ((high - low) * 0.08).max(high.abs() * 0.05).max(1e-6);
        ((low - pad).max(0.0), high + pad)
    }
}

fn step_range(curves: &Curves) -> (f64, f64) {
    let steps = curves
        .training
        .iter()
        .chain(&curves.validation_l1)
        .chain(&curves.validation_loss)
        .flat_map(|s| s.points.iter().map(|p| p.0));
    let (low, high) = steps.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if high > low {
        (low, high)
    } else {
        (low - 1.0, low + 1.0)
    }
}

/// A legend box in the chart's top-right corner: a coloured line and the name of each entry.
/// An entry: its text, the colour of its line (none: a note) and whether the line is dotted.
type LegendEntry = (String, Option<RGBColor>, bool);

fn legend(image: &mut Image<u8>, top: usize, entries: &[LegendEntry]) {
    let size = 13.0;
    let row = line_height(size) + 4;
    let width = (entries
        .iter()
        .map(|e| text_width(&e.0, size))
        .max()
        .unwrap_or(0)
        + 40)
        .min(LEGEND_WIDTH - 12);
    let (left, top) = (WIDTH - LEGEND_WIDTH, top + 44);
    let height = row * entries.len() + 8;
    for y in top..top + height {
        for x in left..left + width {
            let edge = y == top || y + 1 == top + height || x == left || x + 1 == left + width;
            image.pixel_mut(x, y).copy_from_slice(if edge {
                &[160, 160, 160]
            } else {
                &[255, 255, 255]
            });
        }
    }
    for (i, (name, colour, dots)) in entries.iter().enumerate() {
        let y = top + 4 + i * row + row / 2;
        let Some(colour) = colour else {
            draw_text(
                image,
                (left + 6) as i64,
                (y - row / 2 + 2) as i64,
                name,
                [90, 90, 90],
                size,
            );
            continue;
        };
        for x in left + 6..left + 30 {
            if !dots || (x - left) % 6 < 3 {
                for dy in 0..2 {
                    image
                        .pixel_mut(x, y - 1 + dy)
                        .copy_from_slice(&[colour.0, colour.1, colour.2]);
                }
            }
        }
        draw_text(
            image,
            (left + 34) as i64,
            (y - row / 2 + 2) as i64,
            name,
            [20, 20, 20],
            size,
        );
    }
}

fn draw_error(e: impl std::fmt::Display) -> CurvesError {
    CurvesError::Draw(e.to_string())
}

/// Draws the curves: the training chart above the validation chart, under `title`.
pub fn render_curves(
    curves: &Curves,
    title: &str,
    depth_space: &str,
) -> Result<Image<u8>, CurvesError> {
    let mut image = Image::from_fn(WIDTH, 2 * CHART_HEIGHT, 3, |_, _, c| BACKGROUND[c]);
    let (first_step, last_step) = step_range(curves);
    let mut training_legend = Vec::new();
    let mut validation_legend = Vec::new();
    {
        let root = PlotCanvas::new(&mut image).into_drawing_area();
        let (charts, _legends) = root.split_horizontally((WIDTH - LEGEND_WIDTH) as u32);
        let (top, bottom) = charts.split_vertically(CHART_HEIGHT as u32);
        let step_label = |step: &f64| format!("{step:.0}");

        // Training loss and terms, log scale.
        let mut shown: Vec<&Series> = curves.training.iter().collect();
        shown.extend(&curves.validation_loss);
        let (low, high) = value_range(&shown, true);
        let mut chart = ChartBuilder::on(&top)
            .caption(title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(first_step..last_step, (low..high).log_scale())
            .map_err(draw_error)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .x_label_formatter(&step_label)
            .y_desc("training loss (log scale)")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_error)?;
        for (i, series) in curves.training.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            let width = if series.name == "loss" { 3 } else { 1 };
            chart
                .draw_series(LineSeries::new(
                    series.points.iter().copied().filter(|p| p.1 > 0.0),
                    colour.stroke_width(width),
                ))
                .map_err(draw_error)?;
            let name = if series.name == "loss" {
                "loss (weighted sum)".to_string()
            } else {
                format!("term: {}", series.name)
            };
            training_legend.push((name, Some(colour), false));
        }
        if curves.training.len() > 1 {
            training_legend.push(("(terms before weighting)".into(), None, false));
        }
        if let Some(series) = &curves.validation_loss {
            let colour = RGBColor(0, 0, 0);
            chart
                .draw_series(
                    series
                        .points
                        .iter()
                        .filter(|p| p.1 > 0.0)
                        .map(|&p| Circle::new(p, 4, colour.filled())),
                )
                .map_err(draw_error)?;
            training_legend.push(("validation loss".into(), Some(colour), true));
        }

        // Validation L1 of each depth.
        let shown: Vec<&Series> = curves.validation_l1.iter().collect();
        let (low, high) = value_range(&shown, false);
        let mut chart = ChartBuilder::on(&bottom)
            .caption(
                format!("validation L1 against the ground truth ({depth_space})"),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(first_step..last_step, low..high)
            .map_err(draw_error)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .x_label_formatter(&step_label)
            .y_desc("mean |depth - truth|")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_error)?;
        for (i, series) in curves.validation_l1.iter().enumerate() {
            let colour = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    series.points.iter().copied(),
                    colour.stroke_width(2),
                ))
                .map_err(draw_error)?;
            chart
                .draw_series(
                    series
                        .points
                        .iter()
                        .map(|&p| Circle::new(p, 3, colour.filled())),
                )
                .map_err(draw_error)?;
            validation_legend.push((l1_legend(&series.name), Some(colour), false));
        }
        root.present().map_err(draw_error)?;
    }
    legend(&mut image, 0, &training_legend);
    if validation_legend.is_empty() {
        draw_text(
            &mut image,
            120,
            (CHART_HEIGHT + CHART_HEIGHT / 2) as i64,
            "no validation yet: it runs at the end of every round of checkpoint_every steps",
            [90, 90, 90],
            15.0,
        );
    } else {
        legend(&mut image, CHART_HEIGHT, &validation_legend);
    }
    Ok(image)
}

/// Draws `RUN/curves.png` from `RUN/log.jsonl` (written beside and renamed, so a viewer never
/// sees half a picture).
pub fn write_curves(run: &Path, title: &str, depth_space: &str) -> Result<PathBuf, CurvesError> {
    let curves = read_log(&run.join("log.jsonl"))?;
    let picture = render_curves(&curves, title, depth_space)?;
    let path = run.join(CURVES_FILE);
    let staged = StagedFile::new(&path);
    tcod_data::formats::rgb::write_rgb8(staged.path(), &picture).map_err(|source| {
        CurvesError::Write {
            path: path.clone(),
            source,
        }
    })?;
    staged
        .commit()
        .map_err(|(path, source)| CurvesError::Io { path, source })?;
    Ok(path)
}
