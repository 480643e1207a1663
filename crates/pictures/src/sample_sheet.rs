//! The contact sheet of one Θ training sample (`tcod samples`): labelled panels c_t, c_p, the
//! valid mask, d_t, d_p, g on one depth colour range, and the BCE target, with the depth colour
//! bar beside them.

use tcod_geometry::{is_valid_depth, DepthMap, Image};

use crate::colour_bar::colour_bar;
use crate::contact_sheet::{blit, contact_sheet, filled_rgb, titled, CAPTION_HEIGHT, SHEET_COLOUR};
use crate::panels::{colourise_depth, rgb8, DepthRange};

/// The maps of a Θ sample, as its sheet shows them (depth in metres, RGB in [0, 1]).
#[derive(Clone, Copy, Debug)]
pub struct ThetaSampleMaps<'a> {
    /// `c_t`.
    pub rgb: &'a Image<f32>,
    /// `c_p`, frame `t − k` reprojected.
    pub prior_rgb: &'a Image<f32>,
    /// `d_t`.
    pub depth: &'a DepthMap,
    /// `d_p`.
    pub prior_depth: &'a DepthMap,
    /// The ground truth `g`.
    pub gt: &'a DepthMap,
    /// 1 where `g` is valid.
    pub valid: &'a Image<u8>,
    /// The offset `k` of the prior's frame.
    pub k: i64,
}

/// The sample's panels, one depth colour range for all three depth maps (its colour bar, in
/// metres, on the right): c_t, c_p, d_t, d_p, g, the valid mask, and the BCE target
/// `1[|d_t − g| < |d_p − g|]` (white: trust d_t); `title` above.
pub fn theta_sample_sheet(sample: &ThetaSampleMaps, title: &str) -> Image<u8> {
    let range = DepthRange::from_samples(
        sample
            .gt
            .data()
            .iter()
            .chain(sample.depth.data())
            .copied()
            .collect(),
    )
    .unwrap_or(DepthRange {
        near: 0.1,
        far: 10.0,
    });
    let target = Image::from_fn(sample.gt.width(), sample.gt.height(), 3, |x, y, _| {
        let (g, d, p) = (
            sample.gt.get(x, y, 0),
            sample.depth.get(x, y, 0),
            sample.prior_depth.get(x, y, 0),
        );
        if !is_valid_depth(g) {
            40
        } else if (d - g).abs() < (p - g).abs() || !is_valid_depth(p) {
            255
        } else {
            0
        }
    });
    let valid = Image::from_fn(sample.valid.width(), sample.valid.height(), 3, |x, y, _| {
        sample.valid.get(x, y, 0).saturating_mul(255)
    });
    let panels = vec![
        ("c_t".to_string(), rgb8(sample.rgb)),
        (format!("c_p (k = {})", sample.k), rgb8(sample.prior_rgb)),
        ("g valid".to_string(), valid),
        ("d_t".to_string(), colourise_depth(sample.depth, range)),
        (
            "d_p".to_string(),
            colourise_depth(sample.prior_depth, range),
        ),
        ("g".to_string(), colourise_depth(sample.gt, range)),
        ("BCE target: white = d_t".to_string(), target),
    ];
    titled(&with_bar_beside(&contact_sheet(&panels, 4), &range), title)
}

/// `sheet` with the depth colour bar of `range` to its right, as tall as the sheet.
fn with_bar_beside(sheet: &Image<u8>, range: &DepthRange) -> Image<u8> {
    let bar = colour_bar(&range.scale(), sheet.height(), CAPTION_HEIGHT);
    let mut out = filled_rgb(
        sheet.width() + bar.width(),
        sheet.height().max(bar.height()),
        SHEET_COLOUR,
    );
    blit(&mut out, sheet, 0, 0);
    blit(&mut out, &bar, sheet.width(), 0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::colour_bar::{colour_bar_width, strip_placement};

    #[test]
    fn the_sheet_carries_the_depth_bar_whose_ends_are_the_ranges_colours() {
        let sheet = filled_rgb(300, 200, [1, 2, 3]);
        let range = DepthRange {
            near: 0.5,
            far: 6.0,
        };
        let scale = range.scale();
        let out = with_bar_beside(&sheet, &range);
        assert_eq!(out.width(), 300 + colour_bar_width(&scale));
        assert_eq!(out.pixel(10, 10), &[1, 2, 3], "the sheet is kept");
        let strip = strip_placement(&scale, out.height(), CAPTION_HEIGHT);
        let x = 300 + strip.left + strip.width / 2;
        assert_eq!(out.pixel(x, strip.top), &scale.colour(6.0));
        assert_eq!(
            out.pixel(x, strip.top + strip.height - 1),
            &scale.colour(0.5)
        );
    }
}
