//! Samples as files a person can inspect (`tcod samples`): the maps as `.npy` (metres, after
//! augmentation) and PNG, `meta.json`, and a contact sheet with labelled panels.

use std::path::Path;

use tcod_data::formats::npy::write_npy;
use tcod_data::formats::rgb::{to_rgb8, write_mask, write_rgb, write_rgb8};
use tcod_pictures::colour_bar::colour_bar;
use tcod_pictures::contact_sheet::{
    blit, contact_sheet, filled_rgb, titled, CAPTION_HEIGHT, SHEET_COLOUR,
};
use tcod_pictures::panels::{colourise_depth, DepthRange};
use tcod_geometry::{is_valid_depth, Image};

use super::theta::ThetaSample;
use super::SampleError;

/// Writes `sample` into `dir` (created): `depth.npy`, `prior_depth.npy`, `gt.npy`, `rgb.png`,
/// `prior_rgb.png`, `valid.png`, `meta.json`, `sheet.png`. Returns the sheet.
pub fn write_sample(dir: &Path, sample: &ThetaSample) -> Result<Image<u8>, SampleError> {
    std::fs::create_dir_all(dir).map_err(|e| tcod_data::DataError::io(dir, e))?;
    write_npy(dir.join("depth.npy"), &sample.depth)?;
    write_npy(dir.join("prior_depth.npy"), &sample.prior_depth)?;
    write_npy(dir.join("gt.npy"), &sample.gt)?;
    write_rgb(dir.join("rgb.png"), &sample.rgb)?;
    write_rgb(dir.join("prior_rgb.png"), &sample.prior_rgb)?;
    write_mask(
        dir.join("valid.png"),
        &sample.valid.map(|&v| v.saturating_mul(255)),
    )?;
    let meta = serde_json::to_string_pretty(&sample.meta).expect("plain data serialises");
    let meta_path = dir.join("meta.json");
    std::fs::write(&meta_path, meta + "\n").map_err(|e| tcod_data::DataError::io(&meta_path, e))?;
    let sheet = sample_sheet(sample);
    write_rgb8(dir.join("sheet.png"), &sheet)?;
    Ok(sheet)
}

/// The sample's panels, one depth colour range for all three depth maps (its colour bar, in
/// metres, on the right): c_t, c_p, d_t, d_p, g, the valid mask, and the BCE target
/// `1[|d_t − g| < |d_p − g|]` (white: trust d_t).
pub fn sample_sheet(sample: &ThetaSample) -> Image<u8> {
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
    let meta = &sample.meta;
    let panels = vec![
        ("c_t".to_string(), to_rgb8(&sample.rgb)),
        (format!("c_p (k = {})", meta.k), to_rgb8(&sample.prior_rgb)),
        ("g valid".to_string(), valid),
        ("d_t".to_string(), colourise_depth(&sample.depth, range)),
        (
            "d_p".to_string(),
            colourise_depth(&sample.prior_depth, range),
        ),
        ("g".to_string(), colourise_depth(&sample.gt, range)),
        ("BCE target: white = d_t".to_string(), target),
    ];
    let title = format!(
        "{}  t = {}  k = {}  crop {:?}  scale {:.2}{}",
        meta.sequence,
        meta.t,
        meta.k,
        meta.crop,
        meta.depth_scale,
        if meta.flip { "  flipped" } else { "" }
    );
    titled(&with_bar_beside(&contact_sheet(&panels, 4), &range), &title)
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
    use tcod_pictures::colour_bar::{colour_bar_width, strip_placement};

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
