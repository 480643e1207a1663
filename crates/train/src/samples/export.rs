//! Samples as files a person can inspect (`tcod samples`): the maps as `.npy` (metres, after
//! augmentation) and PNG, `meta.json`, and the contact sheet `tcod_pictures::sample_sheet`
//! draws.

use std::path::Path;

use tcod_data::formats::npy::write_npy;
use tcod_data::formats::rgb::{write_mask, write_rgb, write_rgb8};
use tcod_geometry::Image;
use tcod_pictures::sample_sheet::{theta_sample_sheet, ThetaSampleMaps};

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

/// The sample's contact sheet ([`theta_sample_sheet`]) under a title naming where it came from.
pub fn sample_sheet(sample: &ThetaSample) -> Image<u8> {
    let meta = &sample.meta;
    let title = format!(
        "{}  t = {}  k = {}  crop {:?}  scale {:.2}{}",
        meta.sequence,
        meta.t,
        meta.k,
        meta.crop,
        meta.depth_scale,
        if meta.flip { "  flipped" } else { "" }
    );
    let maps = ThetaSampleMaps {
        rgb: &sample.rgb,
        prior_rgb: &sample.prior_rgb,
        depth: &sample.depth,
        prior_depth: &sample.prior_depth,
        gt: &sample.gt,
        valid: &sample.valid,
        k: meta.k,
    };
    theta_sample_sheet(&maps, &title)
}
