//! The prior of a Θ sample (SPEC §3): the ground-truth depth and colour of frame `t − k`
//! reprojected into frame `t` with the known poses, through the very splat and splat settings
//! of the online prior (`fusion::prior::prior_splat_config`), hole filling included.

use rayon::prelude::*;
use tcod_fusion::prior::prior_splat_config;
use tcod_fusion::FusionConfig;
use tcod_geometry::{is_valid_depth, splat, DepthMap, Image, Intrinsics, Pose, SplatPoints};

use super::SampleError;

/// The reprojected prior `(d_p, c_p)`, 0 where nothing projects.
#[derive(Clone, Debug, PartialEq)]
pub struct ReprojectedPrior {
    pub depth: DepthMap,
    pub colour: Image<f32>,
}

/// A view to render into: a camera and its image size (a crop of a frame is the frame's camera
/// with the principal point moved, [`Intrinsics::cropped`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub intrinsics: Intrinsics,
    pub pose: Pose,
    pub width: usize,
    pub height: usize,
}

/// World points (f32, as the global point cloud stores them) and colours of every valid pixel
/// of `depth` seen from `pose` (world-to-camera), each of confidence one: the weight of one observation, as a fresh point of the
/// cloud has.
pub struct SourcePoints {
    pub positions: Vec<[f32; 3]>,
    pub colours: Vec<[f32; 3]>,
    pub confidences: Vec<f32>,
}

impl SourcePoints {
    pub fn from_frame(
        depth: &DepthMap,
        rgb: &Image<f32>,
        intrinsics: &Intrinsics,
        pose: &Pose,
    ) -> Self {
        let width = depth.width();
        let c2w = pose.camera_to_world();
        let rows: Vec<Vec<([f32; 3], [f32; 3])>> = (0..depth.height())
            .into_par_iter()
            .map(|y| {
                let row = depth.row(y);
                (0..width)
                    .filter(|&x| is_valid_depth(row[x]))
                    .map(|x| {
                        let z = row[x] as f64;
                        let cam = intrinsics.unproject(x as f64, y as f64, z);
                        let w = c2w * cam.push(1.0);
                        let rgb = rgb.pixel(x, y);
                        (
                            [w.x as f32, w.y as f32, w.z as f32],
                            [rgb[0], rgb[1], rgb[2]],
                        )
                    })
                    .collect()
            })
            .collect();
        let count = rows.iter().map(Vec::len).sum();
        let mut positions = Vec::with_capacity(count);
        let mut colours = Vec::with_capacity(count);
        for (p, c) in rows.into_iter().flatten() {
            positions.push(p);
            colours.push(c);
        }
        Self {
            confidences: vec![1.0; count],
            positions,
            colours,
        }
    }
}

/// Renders `points` into `view` as the online prior would be rendered.
pub fn reproject(
    points: &SourcePoints,
    view: &View,
    fusion: &FusionConfig,
) -> Result<ReprojectedPrior, SampleError> {
    let points = SplatPoints::new(&points.positions, &points.colours, &points.confidences)
        .map_err(|e| SampleError::Config(format!("reprojection: {e}")))?;
    let config = prior_splat_config(fusion);
    config
        .validate()
        .map_err(|e| SampleError::Config(format!("fusion settings of the prior render: {e}")))?;
    let rendered = splat(
        &points,
        &view.intrinsics,
        &view.pose,
        view.width,
        view.height,
        &config,
    );
    Ok(ReprojectedPrior {
        depth: rendered.depth,
        colour: rendered.colour,
    })
}
