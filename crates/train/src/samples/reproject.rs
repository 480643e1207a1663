//! The prior of a Θ sample (docs/method.md §3): the ground-truth depth and colour of frame `t − k`
//! reprojected into frame `t` with the known poses, through the very splat and splat settings
//! of the online prior (`fusion::prior::prior_splat_config`), hole filling included.

use rayon::prelude::*;
use tcod_fusion::prior::prior_splat_config;
use tcod_fusion::FusionConfig;
use tcod_geometry::nalgebra::Vector3;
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

thread_local! {
    /// One buffer of source points per thread, reused from sample to sample: a 960×540 frame
    /// gives 14 MB of points, and fresh pages for them cost more than filling them.
    static POOL: std::cell::RefCell<SourcePoints> = const {
        std::cell::RefCell::new(SourcePoints {
            positions: Vec::new(),
            colours: Vec::new(),
            confidences: Vec::new(),
        })
    };
}

/// Runs `f` on the points of `depth`/`rgb` (see [`SourcePoints::from_frame`]) built in this
/// thread's reused buffer (or a fresh one when that buffer is in use further up the stack).
pub fn with_source_points<R>(
    depth: &DepthMap,
    rgb: &Image<u8>,
    intrinsics: &Intrinsics,
    pose: &Pose,
    f: impl FnOnce(&SourcePoints) -> R,
) -> R {
    POOL.with(|pool| match pool.try_borrow_mut() {
        Ok(mut points) => {
            points.fill(depth, rgb, intrinsics, pose);
            f(&points)
        }
        // A rayon task of another sample stolen by this thread inside `f` (the splat is
        // parallel) finds the buffer in use: it builds its own.
        Err(_) => f(&SourcePoints::from_frame(depth, rgb, intrinsics, pose)),
    })
}

impl SourcePoints {
    pub fn from_frame(
        depth: &DepthMap,
        rgb: &Image<u8>,
        intrinsics: &Intrinsics,
        pose: &Pose,
    ) -> Self {
        let mut points = Self {
            positions: Vec::new(),
            colours: Vec::new(),
            confidences: Vec::new(),
        };
        points.fill(depth, rgb, intrinsics, pose);
        points
    }

    /// Replaces the points by those of a frame, keeping the buffers' memory.
    fn fill(&mut self, depth: &DepthMap, rgb: &Image<u8>, intrinsics: &Intrinsics, pose: &Pose) {
        let height = depth.height();
        // World point of pixel (x, y) at depth z: c + z·(r0(y) + x·rx), the camera ray
        // K⁻¹(x, y, 1) turned into the world; linear in x, so each row costs three
        // multiply-adds per pixel. f32, as the global point cloud stores points.
        let c2w = pose.camera_to_world();
        let rotation = c2w.fixed_view::<3, 3>(0, 0).into_owned();
        let centre = [c2w[(0, 3)], c2w[(1, 3)], c2w[(2, 3)]].map(|v| v as f32);
        let rx = rotation * Vector3::new(1.0 / intrinsics.fx, 0.0, 0.0);
        let ry = rotation * Vector3::new(0.0, 1.0 / intrinsics.fy, 0.0);
        let r0 = rotation
            * Vector3::new(
                -intrinsics.cx / intrinsics.fx,
                -intrinsics.cy / intrinsics.fy,
                1.0,
            );
        let counts: Vec<usize> = (0..height)
            .into_par_iter()
            .map(|y| depth.row(y).iter().filter(|&&z| is_valid_depth(z)).count())
            .collect();
        let count: usize = counts.iter().sum();
        // Every entry is overwritten below; resizing only zeroes what grows.
        self.positions.resize(count, [0.0; 3]);
        self.colours.resize(count, [0.0; 3]);
        self.confidences.clear();
        self.confidences.resize(count, 1.0);
        // Each row writes its own slice of the output.
        let mut slices = Vec::with_capacity(height);
        let (mut rest_p, mut rest_c) = (self.positions.as_mut_slice(), self.colours.as_mut_slice());
        for &n in &counts {
            let (p, tail_p) = rest_p.split_at_mut(n);
            let (c, tail_c) = rest_c.split_at_mut(n);
            slices.push((p, c));
            rest_p = tail_p;
            rest_c = tail_c;
        }
        slices
            .into_par_iter()
            .enumerate()
            .for_each(|(y, (out_p, out_c))| {
                let row_ray = (r0 + ry * y as f64).map(|v| v as f32);
                let step = rx.map(|v| v as f32);
                let (depths, colours) = (depth.row(y), rgb.row(y));
                let mut i = 0;
                for (x, &z) in depths.iter().enumerate() {
                    if !is_valid_depth(z) {
                        continue;
                    }
                    let xf = x as f32;
                    out_p[i] = [
                        centre[0] + z * (row_ray.x + xf * step.x),
                        centre[1] + z * (row_ray.y + xf * step.y),
                        centre[2] + z * (row_ray.z + xf * step.z),
                    ];
                    out_c[i] = [colours[3 * x], colours[3 * x + 1], colours[3 * x + 2]]
                        .map(|v| f32::from(v) / 255.0);
                    i += 1;
                }
            });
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
