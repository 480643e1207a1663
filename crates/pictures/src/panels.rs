//! Pictures of a fused frame for people, every panel named and every colour explained by a
//! colour bar: RGB | input depth | prior | output depth (| ground truth) with one depth scale
//! for the whole sequence, so colours change only where the depth does; α | β | γ on a 0–1
//! scale; and the frames of the side-by-side comparison video.
//!
//! Small frames are enlarged (nearest neighbour, by an integer factor) so captions fit and a
//! person can see the pixels; large ones are shrunk (box average) to keep a row under
//! [`MAX_ROW_WIDTH`].

use tcod_geometry::{is_valid_depth, DepthMap, Image};

use crate::colour_bar::{colour_bar, colour_bar_width, ColourScale};
use crate::contact_sheet::{
    blit, filled_rgb, labelled, titled, titled_with_sizes, CAPTION_HEIGHT, GAP, SHEET_COLOUR,
};
use crate::file::write_png;
use crate::font::text_width;

/// Panels narrower than this are enlarged (up to [`MAX_ENLARGEMENT`]×).
pub const MIN_PANEL_WIDTH: usize = 224;
/// Largest enlargement of small panels.
pub const MAX_ENLARGEMENT: usize = 4;
/// Rows of panels wider than this are shrunk.
pub const MAX_ROW_WIDTH: usize = 1800;

/// The colour range of the depth panels, fixed for a sequence.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthRange {
    pub near: f32,
    pub far: f32,
}

impl DepthRange {
    /// The 2nd to 98th percentile of the valid depths seen (robust to outliers); `None`
    /// without valid depths.
    pub fn from_samples(mut samples: Vec<f32>) -> Option<Self> {
        samples.retain(|&d| is_valid_depth(d));
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f32::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        let (near, far) = (at(0.02), at(0.98));
        Some(Self {
            near,
            far: if far > near { far } else { near * 1.01 + 1e-3 },
        })
    }

    /// The colour scale of depth panels over this range (jet, metres).
    pub fn scale(&self) -> ColourScale {
        ColourScale::depth(self.near, self.far)
    }

    /// Every `stride`-th valid depth of a map, for [`DepthRange::from_samples`].
    pub fn sample(depth: &DepthMap, stride: usize) -> impl Iterator<Item = f32> + '_ {
        depth
            .data()
            .iter()
            .step_by(stride.max(1))
            .copied()
            .filter(|&d| is_valid_depth(d))
    }
}

/// A one-channel map in jet colours over `[low, high]`; invalid (non-finite) values are black.
pub fn colourise(map: &Image<f32>, low: f32, high: f32) -> Image<u8> {
    let mut scale = ColourScale::depth(low, high);
    scale.title.clear();
    scale.colourise(map)
}

/// A depth map in jet colours, near = blue, far = red; invalid depths are black. The same
/// colours as [`DepthRange::scale`]'s colour bar.
pub fn colourise_depth(depth: &DepthMap, range: DepthRange) -> Image<u8> {
    let masked = depth.map(|&d| if is_valid_depth(d) { d } else { f32::NAN });
    range.scale().colourise(&masked)
}

/// RGB in [0, 1] as 8-bit, as the sequences' PNGs store it.
pub fn rgb8(rgb: &Image<f32>) -> Image<u8> {
    tcod_data::formats::rgb::to_rgb8(rgb)
}

/// Images of one height side by side, left to right.
pub fn side_by_side(panels: &[Image<u8>]) -> Image<u8> {
    let height = panels.first().map_or(0, Image::height);
    let channels = panels.first().map_or(3, Image::channels);
    assert!(
        panels
            .iter()
            .all(|p| p.height() == height && p.channels() == channels),
        "panels differ in height or channels"
    );
    let width = panels.iter().map(Image::width).sum();
    let mut out = Image::new(width, height, channels);
    let mut left = 0;
    for panel in panels {
        for y in 0..height {
            let start = out.index(left, y, 0);
            out.data_mut()[start..start + panel.width() * channels].copy_from_slice(panel.row(y));
        }
        left += panel.width();
    }
    out
}

/// How panels are resampled for display: by an integer factor, so pixels stay square and
/// colours stay those of the colour bar (enlarging copies them; shrinking averages them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PanelScale {
    Enlarge(usize),
    Shrink(usize),
}

impl PanelScale {
    /// For a row of `count` panels `width` pixels wide: enlarged until each is at least
    /// [`MIN_PANEL_WIDTH`] wide (at most [`MAX_ENLARGEMENT`]×), shrunk until the row fits
    /// [`MAX_ROW_WIDTH`], else unchanged.
    pub fn for_row(width: usize, count: usize) -> Self {
        let width = width.max(1);
        let row = width * count.max(1);
        if row > MAX_ROW_WIDTH {
            return PanelScale::Shrink(row.div_ceil(MAX_ROW_WIDTH));
        }
        let enlarge = MIN_PANEL_WIDTH
            .div_ceil(width)
            .clamp(1, MAX_ENLARGEMENT)
            .min((MAX_ROW_WIDTH / row).max(1));
        PanelScale::Enlarge(enlarge)
    }

    /// The size of a `(width, height)` panel after resampling.
    pub fn size(self, (width, height): (usize, usize)) -> (usize, usize) {
        match self {
            PanelScale::Enlarge(k) => (width * k, height * k),
            PanelScale::Shrink(k) => (width.div_ceil(k), height.div_ceil(k)),
        }
    }

    /// Resamples an 8-bit image.
    pub fn apply(self, image: &Image<u8>) -> Image<u8> {
        let (width, height) = self.size(image.size());
        let channels = image.channels();
        match self {
            PanelScale::Enlarge(1) | PanelScale::Shrink(1) => image.clone(),
            PanelScale::Enlarge(k) => Image::from_fn(width, height, channels, |x, y, c| {
                image.get(x / k, y / k, c)
            }),
            PanelScale::Shrink(k) => Image::from_fn(width, height, channels, |x, y, c| {
                let (x0, y0) = (x * k, y * k);
                let (x1, y1) = ((x0 + k).min(image.width()), (y0 + k).min(image.height()));
                let mut sum = 0u32;
                for yy in y0..y1 {
                    for xx in x0..x1 {
                        sum += image.get(xx, yy, c) as u32;
                    }
                }
                let n = ((x1 - x0) * (y1 - y0)) as u32;
                ((sum + n / 2) / n) as u8
            }),
        }
    }
}

/// A picture panel and its caption.
#[derive(Clone, Debug)]
pub struct Panel {
    pub label: String,
    pub image: Image<u8>,
}

impl Panel {
    pub fn new(label: impl Into<String>, image: Image<u8>) -> Self {
        Self {
            label: label.into(),
            image,
        }
    }
}

/// Where [`arrange`] put things: the top-left corner of each panel's image (below its
/// caption) and of each colour bar, and the picture's size.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Layout {
    pub panels: Vec<(usize, usize)>,
    pub bars: Vec<(usize, usize)>,
    pub size: (usize, usize),
}

/// Which way [`arrange`] lines panels up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Left to right (frame pictures).
    Row,
    /// Top to bottom (EPI bands).
    Column,
}

/// Labelled panels (caption above each) in a row or column, [`GAP`] apart on a dark grey
/// sheet, with the colour bars of `bars` to their right, as tall as the whole arrangement
/// and lined up with the first panel's image. Panels may differ in size.
pub fn arrange(
    panels: &[Panel],
    direction: Direction,
    bars: &[ColourScale],
) -> (Image<u8>, Layout) {
    let cells: Vec<Image<u8>> = panels
        .iter()
        .map(|p| labelled(&p.image, &p.label))
        .collect();
    let (mut x, mut y) = (GAP, GAP);
    let mut origins = Vec::with_capacity(cells.len());
    let (mut right, mut bottom) = (GAP, GAP);
    for cell in &cells {
        origins.push((x, y));
        right = right.max(x + cell.width());
        bottom = bottom.max(y + cell.height());
        match direction {
            Direction::Row => x += cell.width() + GAP,
            Direction::Column => y += cell.height() + GAP,
        }
    }
    let bar_height = bottom - GAP;
    let bar_images: Vec<Image<u8>> = bars
        .iter()
        .map(|scale| colour_bar(scale, bar_height, CAPTION_HEIGHT))
        .collect();
    let mut bar_origins = Vec::with_capacity(bars.len());
    let mut bar_x = right + GAP;
    for (scale, bar) in bars.iter().zip(&bar_images) {
        bar_origins.push((bar_x, GAP));
        bottom = bottom.max(GAP + bar.height());
        bar_x += colour_bar_width(scale) + GAP;
    }
    let width = if bars.is_empty() { right + GAP } else { bar_x };
    let height = bottom + GAP;
    let mut sheet = filled_rgb(width, height, SHEET_COLOUR);
    for (cell, &(x, y)) in cells.iter().zip(&origins) {
        blit(&mut sheet, cell, x, y);
    }
    for (bar, &(x, y)) in bar_images.iter().zip(&bar_origins) {
        blit(&mut sheet, bar, x, y);
    }
    let layout = Layout {
        panels: origins
            .into_iter()
            .map(|(x, y)| (x, y + CAPTION_HEIGHT))
            .collect(),
        bars: bar_origins,
        size: (width, height),
    };
    (sheet, layout)
}

/// Text size of the pieces of a title line too long for its picture.
const WRAPPED_TITLE_SIZE: f32 = 14.0;

/// `picture` under title bars, one per line, the first line on top; a line too long for the
/// picture's width at `WRAPPED_TITLE_SIZE` is wrapped at spaces, its pieces all at that size.
pub fn with_titles(picture: &Image<u8>, lines: &[&str]) -> Image<u8> {
    let room = picture.width().saturating_sub(8);
    let mut bars: Vec<(String, bool)> = Vec::new();
    for line in lines {
        if text_width(line, WRAPPED_TITLE_SIZE) <= room {
            bars.push((line.to_string(), false));
            continue;
        }
        let mut current = String::new();
        for word in line.split(' ') {
            let candidate = if current.is_empty() {
                word.to_string()
            } else {
                format!("{current} {word}")
            };
            if !current.is_empty() && text_width(&candidate, WRAPPED_TITLE_SIZE) > room {
                bars.push((std::mem::replace(&mut current, word.to_string()), true));
            } else {
                current = candidate;
            }
        }
        bars.push((current, true));
    }
    bars.iter()
        .rev()
        .fold(picture.clone(), |picture, (line, wrapped)| {
            if *wrapped {
                titled_with_sizes(&picture, line, &[WRAPPED_TITLE_SIZE, 12.0, 10.0])
            } else {
                titled(&picture, line)
            }
        })
}

/// Moves every origin of `layout` down by `rows` (title bars added above).
pub(crate) fn shifted(mut layout: Layout, rows: usize) -> Layout {
    for origin in layout.panels.iter_mut().chain(layout.bars.iter_mut()) {
        origin.1 += rows;
    }
    layout.size.1 += rows;
    layout
}

/// The maps of one fused frame shown by [`depth_picture`].
#[derive(Clone, Copy, Debug)]
pub struct DepthMaps<'a> {
    /// `c_t`, RGB in [0, 1].
    pub rgb: &'a Image<f32>,
    /// `d_t`, the input estimate.
    pub input: &'a DepthMap,
    /// `d_p`, the prior rendered from the point cloud (none on a sequence's first frame).
    pub prior: Option<&'a DepthMap>,
    /// `d_o`, the fused output.
    pub output: &'a DepthMap,
    pub truth: Option<&'a DepthMap>,
}

/// Captions of the depth panels.
pub const RGB_LABEL: &str = "RGB c_t";
pub const INPUT_LABEL: &str = "input depth d_t";
pub const PRIOR_LABEL: &str = "prior d_p (from the cloud)";
pub const OUTPUT_LABEL: &str = "fused depth d_o";
pub const TRUTH_LABEL: &str = "ground truth";

/// RGB | input depth | prior | fused depth (| ground truth) with the depth colour bar, under
/// `title`; one colour scale (`range`) for every depth panel.
pub fn depth_picture(maps: &DepthMaps, range: DepthRange, title: &str) -> (Image<u8>, Layout) {
    let mut panels = vec![
        (RGB_LABEL, rgb8(maps.rgb)),
        (INPUT_LABEL, colourise_depth(maps.input, range)),
    ];
    if let Some(prior) = maps.prior {
        panels.push((PRIOR_LABEL, colourise_depth(prior, range)));
    }
    panels.push((OUTPUT_LABEL, colourise_depth(maps.output, range)));
    if let Some(truth) = maps.truth {
        panels.push((TRUTH_LABEL, colourise_depth(truth, range)));
    }
    let scale = PanelScale::for_row(maps.rgb.width(), panels.len());
    let panels: Vec<Panel> = panels
        .into_iter()
        .map(|(label, image)| Panel::new(label, scale.apply(&image)))
        .collect();
    let (sheet, layout) = arrange(&panels, Direction::Row, &[range.scale()]);
    let titled = with_titles(&sheet, &[title]);
    let rows = titled.height() - sheet.height();
    (titled, shifted(layout, rows))
}

/// α | β | γ with their colour bar(s): one 0–1 bar when β's bound is 1, else one for α and
/// γ and one for β (0 to `beta_max`).
pub fn weights_picture(
    alpha: &Image<f32>,
    beta: &Image<f32>,
    gamma: &Image<f32>,
    beta_max: f32,
    title: &str,
) -> (Image<u8>, Layout) {
    let shared = beta_max == 1.0;
    let unit = ColourScale::weight(
        if shared {
            "weight (0–1)"
        } else {
            "α, γ (0–1)"
        },
        1.0,
    );
    let beta_scale = if shared {
        unit.clone()
    } else {
        ColourScale::weight(format!("β (0–{beta_max})"), beta_max)
    };
    let scale = PanelScale::for_row(alpha.width(), 3);
    let panels = [
        Panel::new(
            "α: weight of d_t in d_f",
            scale.apply(&unit.colourise(alpha)),
        ),
        Panel::new(
            "β: weight of d_f in d_o",
            scale.apply(&beta_scale.colourise(beta)),
        ),
        Panel::new(
            "γ: weight of d_t in d_o",
            scale.apply(&unit.colourise(gamma)),
        ),
    ];
    let bars = if shared {
        vec![unit]
    } else {
        vec![unit, beta_scale]
    };
    let (sheet, layout) = arrange(&panels, Direction::Row, &bars);
    let titled = with_titles(&sheet, &[title]);
    let rows = titled.height() - sheet.height();
    (titled, shifted(layout, rows))
}

/// What the fusion made of one frame, as its pictures show it.
#[derive(Clone, Copy, Debug)]
pub struct FusedMaps<'a> {
    /// The prior rendered from the point cloud.
    pub prior: &'a DepthMap,
    /// The fused output depth.
    pub fused: &'a DepthMap,
    /// Θ's weight of the input, and Φ's confidences.
    pub alpha: &'a Image<f32>,
    pub beta: &'a Image<f32>,
    pub gamma: &'a Image<f32>,
}

/// Writes `DIR/NAME.png` (RGB | input | prior | fused (| ground truth), depth bar) and
/// `DIR/NAME_weights.png` (α | β | γ, weight bars) of frame `index` of `count`.
#[allow(clippy::too_many_arguments)]
pub fn write_frame_pictures(
    dir: &std::path::Path,
    name: &str,
    (index, count): (usize, usize),
    rgb: &Image<f32>,
    input: &DepthMap,
    out: FusedMaps,
    truth: Option<&DepthMap>,
    range: DepthRange,
    beta_max: f32,
) -> Result<(), crate::error::PictureError> {
    let maps = DepthMaps {
        rgb,
        input,
        prior: Some(out.prior),
        output: out.fused,
        truth,
    };
    let title = format!(
        "frame {name} ({} of {count}): depth in metres, one colour scale for the whole sequence",
        index + 1
    );
    let (depths, _) = depth_picture(&maps, range, &title);
    write_png(&dir.join(format!("{name}.png")), &depths)?;
    let title = format!(
        "frame {name}: α = Θ's weight of the input (1 = moved or no prior); β, γ = Φ's confidences"
    );
    let (weights, _) = weights_picture(out.alpha, out.beta, out.gamma, beta_max, &title);
    write_png(&dir.join(format!("{name}_weights.png")), &weights)
}

/// Per-frame temporal consistency shown in a comparison frame's caption: OPW (metres) of
/// the pair (previous frame → this one), `None` on the first frame or an empty mask.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameConsistency {
    pub input: Option<f64>,
    pub output: Option<f64>,
}

/// One frame of the side-by-side comparison: RGB | input depth | `output_label` (| ground
/// truth) with the depth colour bar, under two caption lines: which frame, and the OPW of
/// input and output for this frame's pair. `scale` resamples the panels (the same for every
/// frame of a video, so all frames have one size).
#[allow(clippy::too_many_arguments)]
pub fn comparison_frame(
    rgb: &Image<f32>,
    input: &DepthMap,
    output: &DepthMap,
    truth: Option<&DepthMap>,
    range: DepthRange,
    scale: PanelScale,
    output_label: &str,
    (index, count): (usize, usize),
    consistency: FrameConsistency,
) -> (Image<u8>, Layout) {
    let mut panels = vec![
        Panel::new(RGB_LABEL, scale.apply(&rgb8(rgb))),
        Panel::new(INPUT_LABEL, scale.apply(&colourise_depth(input, range))),
        Panel::new(output_label, scale.apply(&colourise_depth(output, range))),
    ];
    if let Some(truth) = truth {
        panels.push(Panel::new(
            TRUTH_LABEL,
            scale.apply(&colourise_depth(truth, range)),
        ));
    }
    let (sheet, layout) = arrange(&panels, Direction::Row, &[range.scale()]);
    let counter = format!("frame {} of {count}", index + 1);
    let opw = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.4} m"));
    let caption = if index == 0 {
        "OPW (change from the previous frame, lower = steadier): first frame".to_string()
    } else {
        format!(
            "OPW (lower = steadier): input {}, {} {}",
            opw(consistency.input),
            output_label
                .split([' ', ':'])
                .next()
                .filter(|word| !word.is_empty())
                .unwrap_or("output"),
            opw(consistency.output)
        )
    };
    let titled = with_titles(&sheet, &[counter.as_str(), caption.as_str()]);
    let rows = titled.height() - sheet.height();
    (titled, shifted(layout, rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour_map::jet;

    #[test]
    fn range_ignores_outliers_and_invalid_depths() {
        let mut samples: Vec<f32> = (0..100).map(|i| 1.0 + i as f32 / 99.0).collect();
        samples.extend([0.0, f32::NAN, 1000.0]);
        let range = DepthRange::from_samples(samples).unwrap();
        assert!(
            (range.near - 1.02).abs() < 0.02 && range.far < 2.1,
            "{range:?}"
        );
        assert_eq!(DepthRange::from_samples(vec![0.0]), None);
    }

    #[test]
    fn panels_are_placed_left_to_right() {
        let depth = Image::from_vec(2, 1, 1, vec![1.0, 0.0]).unwrap();
        let coloured = colourise_depth(
            &depth,
            DepthRange {
                near: 1.0,
                far: 2.0,
            },
        );
        assert_eq!(coloured.pixel(0, 0), &jet(0.0));
        assert_eq!(coloured.pixel(1, 0), &[0, 0, 0]);
        let white = Image::filled(1, 1, 3, 255u8);
        let both = side_by_side(&[coloured.clone(), white]);
        assert_eq!(both.size(), (3, 1));
        assert_eq!(both.pixel(2, 0), &[255, 255, 255]);
        assert_eq!(both.pixel(0, 0), coloured.pixel(0, 0));
    }
}
