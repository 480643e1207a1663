//! `tcod convert`: a data set as users have it (FlyingThings3D, MPI Sintel, ScanNet, COLMAP,
//! TUM RGB-D) → a native sequence, then the reprojection check of `tcod check` on the result;
//! `--align sparse` scales a monocular estimate to the data set's sparse points on the way.

use anyhow::{bail, Context};

use crate::commands::args::{parse_size, require_memory, Size};
use crate::commands::output::{refuse_aliasing, StagedOutput};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use tcod_data::check::{check_sequence_with_progress, CheckOptions, PoseHypothesis};
use tcod_data::datasets::colmap::{Colmap, ColmapOptions, DenseMaps};
use tcod_data::datasets::estimated::{DepthEncoding, EstimatedDepth, EstimatedFolder};
use tcod_data::datasets::flyingthings3d::{
    FlyingThings3D, FlyingThingsOptions, PoseConvention, FOCAL_35MM,
};
use tcod_data::datasets::scannet::{ScanNet, ScanNetOptions};
use tcod_data::datasets::sintel::{Camera, Pass, Sintel};
use tcod_data::datasets::sparse_alignment::{
    BelowMinimum, FrameStatus, SparseAlignOptions, SparsePoints, SparselyAligned, REPORT_FILE,
};
use tcod_data::datasets::tum::{Tum, TumOptions, DEFAULT_TOLERANCE, TUM_DEPTH_FACTOR};
use tcod_data::datasets::write::write_native;
use tcod_data::datasets::DatasetSequence;
use tcod_data::{DepthFormat, Sequence};
use tcod_geometry::robust_fit::RobustFitOptions;
use tcod_geometry::Intrinsics;

/// Exit status when the conversion is written but the check warns (as `tcod check`'s).
const EXIT_CHECK_WARNINGS: u8 = 3;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Dataset {
    /// FlyingThings3D (Scene Flow): --input is the data set root, --scene TRAIN/A/0000.
    Flyingthings3d,
    /// MPI Sintel depth/flow training set: --input is the root (holding training/), --scene alley_1.
    Sintel,
    /// A ScanNet export (color/, depth/, pose/, intrinsic/): --input is the scene folder.
    Scannet,
    /// A COLMAP sparse model with images/ and depth/, or a dense workspace (WS/dense, with stereo/depth_maps/): --input is the scene folder (lens distortion is rejected: run colmap image_undistorter first).
    Colmap,
    /// TUM RGB-D (rgb.txt, depth.txt, groundtruth.txt), or rgb/ and depth/ named by timestamp with a --poses trajectory: --input is the folder; needs --intrinsics.
    Tum,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DenseMapsArg {
    /// Filtered by geometric consistency (COLMAP's input to fusion).
    Geometric,
    /// The raw photometric estimate.
    Photometric,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlignArg {
    /// A robust scale and shift of each frame's inverse depth to the sparse points it observes.
    Sparse,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BelowMinimumArg {
    /// Keep the frame with its estimate unscaled.
    Keep,
    /// Leave the frame out.
    Drop,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PassArg {
    /// Flat shading, no motion blur or atmospheric effects.
    Clean,
    /// With blur, defocus and atmospheric effects.
    Final,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraArg {
    /// The left camera of the stereo rig.
    Left,
    /// The right camera.
    Right,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ConventionArg {
    /// Camera-to-world matrices in Blender axes (y up, z backward).
    C2wBlender,
    /// World-to-camera matrices in Blender axes.
    W2cBlender,
    /// Camera-to-world matrices in OpenCV axes.
    C2wOpencv,
    /// World-to-camera matrices in OpenCV axes.
    W2cOpencv,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EstimatorArg {
    /// Stereo-like errors (σ ∝ z², flicker, edge fattening, holes).
    Stereo,
    /// Monocular-like errors (per-frame scale and shift in inverse depth, blur).
    Mono,
    /// tcod's semi-global matcher on the data set's stereo pairs (FlyingThings3D's right camera,
    /// Sintel's stereo layout), left camera only.
    Sgm,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DepthFormatArg {
    /// NumPy float32 (any range).
    Npy,
    /// OpenEXR, one float channel Z.
    Exr,
    /// 16-bit PNG in millimetres (up to 65.535 m).
    Png,
}

const LAYOUTS: &str = "Layouts read:\n\
  flyingthings3d  ROOT/frames_{clean,final}pass/SPLIT/X/NNNN/{left,right}/FFFF.png, ROOT/disparity/…/FFFF.pfm,\n\
                  ROOT/camera_data/SPLIT/X/NNNN/camera_data.txt, ROOT/optical_flow/…/into_future/… (optional).\n\
                  depth = focal × 1.0 / disparity (focal 1050 px; --dataset-focal 450 for Driving's 15 mm).\n\
                  The pose direction and axes of camera_data.txt are decided by reprojection consistency of\n\
                  the first frames (printed; a warning when no reading is clearly best) unless --pose-convention.\n\
  sintel          ROOT/training/{clean,final}/SCENE/frame_NNNN.png, training/depth/SCENE/*.dpt,\n\
                  training/camdata_left/SCENE/*.cam, training/flow/SCENE/*.flo (left camera only).\n\
  scannet         SCENE/color/N.jpg, SCENE/depth/N.png (mm), SCENE/pose/N.txt (camera-to-world),\n\
                  SCENE/intrinsic/intrinsic_depth.txt. Frames with non-finite poses are skipped (named).\n\
                  Colour is resized to the depth resolution (or --size), intrinsics scaled. The sensor depth\n\
                  is the ground truth and, unless --estimated/--estimator, the estimated depth.\n\
  tum             DIR/rgb.txt, DIR/depth.txt (16-bit PNG, value / --depth-factor metres), DIR/groundtruth.txt
                  or --poses FILE: `timestamp tx ty tz qx qy qz qw`, camera-to-world, OpenCV axes (what
                  SLAM systems write). Without the lists, DIR/rgb/ and DIR/depth/ named TIMESTAMP.png.
                  Nearest timestamps within --tolerance seconds; frames without depth or pose are named
                  and left out. --intrinsics FX,FY,CX,CY (pixel centres at integers, as TUM states them).
                  The sensor depth is the ground truth and, unless --estimated, the estimate.
  colmap          A dense workspace WS/dense (images/, sparse/, stereo/depth_maps/IMAGE.geometric.bin, as
                  image_undistorter + patch_match_stereo write it; --depth-maps photometric for the other maps), or
                  SCENE/sparse/0|sparse|. with cameras.txt+images.txt or cameras.bin+images.bin,\n\
                  SCENE/images/, SCENE/depth/STEM.EXT (the estimated depth, or --estimated DIR), SCENE/gt/ optional.\n\
                  PINHOLE, SIMPLE_PINHOLE and OPENCV cameras; lens distortion is REJECTED, not undistorted:\n\
                  run `colmap image_undistorter` first. The model's arbitrary scale is aligned to the depth\n\
                  maps (translations rescaled by reprojection consistency) unless --no-scale-alignment.\n\n\
Estimated depth d_t: --estimated DIR holds DIR/<frame name>.{exr,npy,pfm,dpt,png} of any estimator\n\
(depth in metres; --inverse for inverse depth; --disparity --baseline B --focal F for disparity),\n\
or --estimator stereo|mono simulates an estimate from the ground truth, or --estimator sgm runs\n\
tcod's stereo matcher on the right images (FlyingThings3D, Sintel's stereo layout).\n\n\
--align sparse: each frame's estimate gets the robust least-squares scale and shift in inverse depth that\n\
fits the sparse points it observes (the COLMAP model's points3D tracks, or --points FILE in world\n\
coordinates: points3D.{txt,bin}, .ply or `X Y Z` lines, projected into every frame); no ground truth\n\
is read. Frames with fewer than --min-points are named and kept unscaled or dropped (--below-min);\n\
--smooth N takes a moving median over ±N frames. The fits and residuals go to SEQ/sparse_alignment.json.\n\n\
Exit status: 0 when written and the check has no warnings, 3 when written with warnings or with frames of the data set left out (each named), 1 on an error.";

/// Arguments of `tcod convert`.
#[derive(clap::Args)]
#[command(
    after_help = "The layouts read, the estimated-depth options and the exit status: see --help.",
    after_long_help = LAYOUTS
)]
pub struct Args {
    /// The data set's layout.
    #[arg(long = "from", value_enum)]
    pub from: Dataset,
    /// The data set root (flyingthings3d, sintel) or the scene folder (scannet, colmap).
    #[arg(long)]
    pub input: PathBuf,
    /// The scene: TRAIN/A/0000 for FlyingThings3D, a scene name such as alley_1 for Sintel.
    #[arg(long)]
    pub scene: Option<String>,
    /// Rendering pass (FlyingThings3D, Sintel). Default: clean for FlyingThings3D, final for Sintel.
    #[arg(long = "pass", value_enum)]
    pub pass: Option<PassArg>,
    /// Camera of the stereo pair (FlyingThings3D; Sintel's depth set has the left one only).
    #[arg(long, value_enum, default_value_t = CameraArg::Left)]
    pub camera: CameraArg,
    /// A folder of precomputed estimated maps, DIR/<frame name>.{exr,npy,pfm,dpt,png}.
    #[arg(long, conflicts_with = "estimator")]
    pub estimated: Option<PathBuf>,
    /// The maps of --estimated are disparities in pixels (needs --baseline and --focal).
    #[arg(long, requires_all = ["estimated", "baseline", "focal"], conflicts_with = "inverse")]
    pub disparity: bool,
    /// Stereo baseline of --disparity, in metres.
    #[arg(long, requires = "disparity")]
    pub baseline: Option<f64>,
    /// Focal length of --disparity, in pixels.
    #[arg(long, requires = "disparity")]
    pub focal: Option<f64>,
    /// The maps of --estimated are inverse depth (1/m).
    #[arg(long, requires = "estimated")]
    pub inverse: bool,
    /// Simulate the estimated depth from the ground truth instead.
    #[arg(long, value_enum)]
    pub estimator: Option<EstimatorArg>,
    /// Seed of --estimator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output size WIDTHxHEIGHT (ScanNet; default: the depth resolution, 640x480).
    #[arg(long, value_parser = parse_size)]
    pub size: Option<Size>,
    /// Focal length of the FlyingThings3D cameras, pixels (1050; 450 for the 15 mm Driving subset).
    #[arg(long, default_value_t = FOCAL_35MM)]
    pub dataset_focal: f64,
    /// How FlyingThings3D's camera_data.txt matrices are meant, instead of deciding it from the data.
    #[arg(long, value_enum)]
    pub pose_convention: Option<ConventionArg>,
    /// COLMAP: the images folder (default SCENE/images).
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// COLMAP: keep the model's own scale instead of aligning it to the depth maps.
    #[arg(long)]
    pub no_scale_alignment: bool,
    /// COLMAP dense workspace: which depth maps of stereo/depth_maps/ (--estimated replaces them).
    #[arg(long, value_enum, default_value_t = DenseMapsArg::Geometric)]
    pub depth_maps: DenseMapsArg,
    /// TUM: the camera, FX,FY,CX,CY in pixels.
    #[arg(long, value_parser = parse_intrinsics)]
    pub intrinsics: Option<Intrinsics>,
    /// TUM: the trajectory (timestamp tx ty tz qx qy qz qw, camera-to-world); default DIR/groundtruth.txt.
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// TUM: depth PNG units per metre.
    #[arg(long, default_value_t = TUM_DEPTH_FACTOR)]
    pub depth_factor: f64,
    /// TUM: the largest timestamp difference of an association, seconds.
    #[arg(long, default_value_t = DEFAULT_TOLERANCE)]
    pub tolerance: f64,
    /// Scale and shift the estimate to sparse points (see --help).
    #[arg(long, value_enum)]
    pub align: Option<AlignArg>,
    /// --align sparse: a point file in world coordinates instead of the COLMAP model's tracks.
    #[arg(long, requires = "align")]
    pub points: Option<PathBuf>,
    /// --align sparse: the fewest points (and inliers) a frame's fit rests on.
    #[arg(long, default_value_t = 10, requires = "align")]
    pub min_points: usize,
    /// --align sparse: what becomes of a frame with fewer points.
    #[arg(long, value_enum, default_value_t = BelowMinimumArg::Keep, requires = "align")]
    pub below_min: BelowMinimumArg,
    /// --align sparse: half-width in frames of a moving median of the fits (0 = per frame).
    #[arg(long, default_value_t = 0, requires = "align")]
    pub smooth: usize,
    /// --align sparse: points beyond this many robust standard deviations are outliers.
    #[arg(long, default_value_t = 3.0, requires = "align")]
    pub outlier_threshold: f64,
    /// Encoding of the written depth/ and gt/.
    #[arg(long, value_enum, default_value_t = DepthFormatArg::Npy)]
    pub depth_format: DepthFormatArg,
    /// The native sequence folder to write. An existing, non-empty folder is refused unless
    /// --force; it is written beside and moved into place only when complete.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out folder.
    #[arg(long)]
    pub force: bool,
}

fn parse_intrinsics(text: &str) -> Result<Intrinsics, String> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{text:?} is not FX,FY,CX,CY"))?;
    match values[..] {
        [fx, fy, cx, cy] => Intrinsics::new(fx, fy, cx, cy).map_err(|e| e.to_string()),
        _ => Err(format!("{text:?} is not FX,FY,CX,CY (four numbers)")),
    }
}

fn estimated_folder(args: &Args) -> anyhow::Result<Option<EstimatedFolder>> {
    let Some(dir) = &args.estimated else {
        return Ok(None);
    };
    let encoding = if args.disparity {
        DepthEncoding::Disparity {
            baseline: args.baseline.context("--disparity needs --baseline")?,
            focal: args.focal.context("--disparity needs --focal")?,
        }
    } else if args.inverse {
        DepthEncoding::Inverse
    } else {
        DepthEncoding::Depth
    };
    Ok(Some(EstimatedFolder::new(dir, encoding)?))
}

/// The stereo pairs `--estimator sgm` matches, and the disparity range for the data set (its
/// nearest objects: FlyingThings3D's flying things come close to the camera).
fn sgm_pairs(args: &Args) -> anyhow::Result<(tcod_data::datasets::pairs::StereoPairs, usize)> {
    use tcod_data::datasets::pairs::{flyingthings3d_pairs, sintel_pairs};
    if args.camera != CameraArg::Left {
        bail!("--estimator sgm matches the left camera against the right one: use --camera left");
    }
    let scene = args
        .scene
        .clone()
        .with_context(|| format!("--from {:?} needs --scene", args.from))?;
    let pass = |default: Pass| match args.pass {
        Some(PassArg::Clean) => Pass::Clean,
        Some(PassArg::Final) => Pass::Final,
        None => default,
    };
    Ok(match args.from {
        Dataset::Flyingthings3d => (
            flyingthings3d_pairs(&args.input, &scene, pass(Pass::Clean), args.dataset_focal)?,
            256,
        ),
        Dataset::Sintel => (sintel_pairs(&args.input, &scene, pass(Pass::Final))?, 160),
        other => bail!(
            "--estimator sgm needs a stereo data set (flyingthings3d or sintel), not {other:?};              for two native sequences run `tcod stereo`"
        ),
    })
}

fn open_reader(args: &Args) -> anyhow::Result<Box<dyn DatasetSequence>> {
    let scene = || {
        args.scene
            .clone()
            .with_context(|| format!("--from {:?} needs --scene", args.from))
    };
    let pass = |default: Pass| match args.pass {
        Some(PassArg::Clean) => Pass::Clean,
        Some(PassArg::Final) => Pass::Final,
        None => default,
    };
    let camera = match args.camera {
        CameraArg::Left => Camera::Left,
        CameraArg::Right => Camera::Right,
    };
    Ok(match args.from {
        Dataset::Flyingthings3d => {
            let options = FlyingThingsOptions {
                pass: pass(Pass::Clean),
                camera,
                focal: args.dataset_focal,
                convention: args.pose_convention.map(|c| match c {
                    ConventionArg::C2wBlender => PoseConvention::CameraToWorldBlender,
                    ConventionArg::W2cBlender => PoseConvention::WorldToCameraBlender,
                    ConventionArg::C2wOpencv => PoseConvention::CameraToWorldOpenCv,
                    ConventionArg::W2cOpencv => PoseConvention::WorldToCameraOpenCv,
                }),
            };
            Box::new(FlyingThings3D::open(&args.input, &scene()?, options)?)
        }
        Dataset::Sintel => Box::new(Sintel::open(
            &args.input,
            &scene()?,
            pass(Pass::Final),
            camera,
        )?),
        Dataset::Scannet => Box::new(ScanNet::open(
            &args.input,
            ScanNetOptions {
                size: args.size.map(|size| (size.width, size.height)),
            },
        )?),
        Dataset::Colmap => Box::new(Colmap::open(
            &args.input,
            ColmapOptions {
                images: args.images.clone(),
                depth: estimated_folder(args)?,
                dense_maps: match args.depth_maps {
                    DenseMapsArg::Geometric => DenseMaps::Geometric,
                    DenseMapsArg::Photometric => DenseMaps::Photometric,
                },
                gt: None,
                // The scale alignment reads ground truth where the scene has it; the sparse
                // points fix the scale instead.
                align_scale: !args.no_scale_alignment && args.align.is_none(),
            },
        )?),
        Dataset::Tum => Box::new(Tum::open(
            &args.input,
            TumOptions {
                intrinsics: args
                    .intrinsics
                    .context("--from tum needs --intrinsics FX,FY,CX,CY")?,
                poses: args.poses.clone(),
                depth_factor: args.depth_factor,
                tolerance: args.tolerance,
            },
        )?),
    })
}

/// The sparse fit of every frame, and the notes and warnings it adds, on stderr.
fn print_fits(aligned: &SparselyAligned) {
    eprintln!("  sparse alignment (1/d' = scale/d + shift):");
    eprintln!("    frame                points  inliers     scale     shift  residual");
    for fit in &aligned.report().frames {
        let number = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".to_string(), f);
        eprintln!(
            "    {:<20} {:>6} {:>8} {:>9} {:>9} {:>9}{}",
            fit.name,
            fit.points,
            fit.inliers,
            number(fit.applied.map(|a| a.scale), &|v| format!("{v:.4}")),
            number(fit.applied.map(|a| a.shift), &|v| format!("{v:.4}")),
            number(fit.median_relative_residual, &|v| format!(
                "{:.2}%",
                100.0 * v
            )),
            match fit.status {
                FrameStatus::Aligned => "",
                FrameStatus::Unscaled => "  (too few points: unscaled)",
                FrameStatus::Dropped => "  (too few points: dropped)",
            }
        );
    }
    let summary = aligned.summary();
    for note in summary
        .notes
        .iter()
        .filter(|n| n.starts_with("sparse alignment"))
    {
        eprintln!("  note: {note}");
    }
    for warning in summary
        .warnings
        .iter()
        .filter(|w| w.starts_with("sparse alignment"))
    {
        eprintln!("  warning: {warning}");
    }
}

/// Float planes of the frame size one converted frame holds: colour, depth, ground truth,
/// flow, the dynamic mask, and the data set's own frame beside a resized one.
const CONVERT_PLANES: u64 = 12;

/// Fails when converting frames of `size` would need more memory than is free, saying `asked`.
fn require_frame_memory(asked: &str, (width, height): (usize, usize)) -> anyhow::Result<()> {
    require_memory(
        asked,
        (width as u64)
            .saturating_mul(height as u64)
            .saturating_mul(4 * CONVERT_PLANES),
    )
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.size.is_some() && args.from != Dataset::Scannet {
        bail!("--size applies to --from scannet only");
    }
    if let Some(size) = args.size {
        require_frame_memory(&format!("--size {size}"), (size.width, size.height))?;
    }
    let mut inputs: Vec<(&str, &std::path::Path)> = vec![("--input", args.input.as_path())];
    if let Some(dir) = &args.estimated {
        inputs.push(("--estimated", dir.as_path()));
    }
    if let Some(dir) = &args.images {
        inputs.push(("--images", dir.as_path()));
    }
    if args.from == Dataset::Tum && args.intrinsics.is_none() {
        bail!("--from tum needs --intrinsics FX,FY,CX,CY");
    }
    if args.from != Dataset::Tum && (args.intrinsics.is_some() || args.poses.is_some()) {
        bail!("--intrinsics and --poses apply to --from tum only");
    }
    refuse_aliasing(&args.out, "--out", &inputs)?;
    let reader = open_reader(&args).with_context(|| {
        format!(
            "cannot read {:?} data in {}",
            args.from,
            args.input.display()
        )
    })?;
    // A data set's own frames size the conversion too (ScanNet at --size, checked above).
    let (width, height) = reader.size();
    require_frame_memory(
        &format!(
            "converting {width}x{height} frames of {}",
            args.input.display()
        ),
        (width, height),
    )?;
    eprint!("{}", reader.summary());
    // Frames of a data set known to have gaps: named by the summary, and they make the exit
    // status the warnings one, so no script takes a shortened sequence for the whole.
    let dropped = reader.summary().dropped.clone();
    // The matcher's maps live in a temporary folder until the sequence is written.
    let mut _sgm_scratch = None;
    let estimated = match (args.estimator, args.from) {
        (Some(EstimatorArg::Sgm), _) => {
            let (pairs, max_disparity) = sgm_pairs(&args)?;
            let (scratch, folder) =
                crate::commands::stereo::estimate_folder(&pairs, max_disparity)?;
            _sgm_scratch = Some(scratch);
            EstimatedDepth::Folder(folder)
        }
        (Some(estimator), _) => EstimatedDepth::simulator(
            match estimator {
                EstimatorArg::Stereo => "stereo",
                EstimatorArg::Mono => "mono",
                EstimatorArg::Sgm => unreachable!("--estimator sgm is matched above"),
            },
            args.seed,
        )
        .map_err(anyhow::Error::msg)?,
        // COLMAP reads --estimated itself (its depth maps), ScanNet has its sensor.
        (None, Dataset::Colmap | Dataset::Scannet | Dataset::Tum) if args.estimated.is_none() => {
            EstimatedDepth::Own
        }
        (None, Dataset::Colmap) => EstimatedDepth::Own,
        (None, _) => match estimated_folder(&args)? {
            Some(folder) => EstimatedDepth::Folder(folder),
            None => bail!(
                "{:?} has no estimated depth of its own: give --estimated DIR (maps of any estimator) or --estimator stereo|mono",
                args.from
            ),
        },
    };
    eprintln!("  estimated depth: {}", estimated.describe());
    let (reader, estimated, alignment) = match args.align {
        None => (reader, estimated, None),
        Some(AlignArg::Sparse) => {
            if args.estimator.is_some() {
                bail!("--align sparse scales an estimate without ground truth; --estimator simulates one from the ground truth: give --estimated DIR");
            }
            let points = match &args.points {
                Some(path) => SparsePoints::read_world(path)?,
                None => SparsePoints::Observed(reader.observed_points().with_context(|| {
                    format!(
                        "{:?} data has no sparse points of its own: give --points FILE (world coordinates)",
                        args.from
                    )
                })?),
            };
            let options = SparseAlignOptions {
                fit: RobustFitOptions {
                    threshold: args.outlier_threshold,
                    min_samples: args.min_points.max(2),
                    ..RobustFitOptions::default()
                },
                below_minimum: match args.below_min {
                    BelowMinimumArg::Keep => BelowMinimum::Keep,
                    BelowMinimumArg::Drop => BelowMinimum::Drop,
                },
                smoothing: args.smooth,
            };
            let aligned = SparselyAligned::new(reader, estimated, &points, options)
                .context("sparse alignment failed")?;
            print_fits(&aligned);
            let report = aligned.report().clone();
            (
                Box::new(aligned) as Box<dyn DatasetSequence>,
                EstimatedDepth::Own,
                Some(report),
            )
        }
    };
    let depth_format = match args.depth_format {
        DepthFormatArg::Npy => DepthFormat::Npy,
        DepthFormatArg::Exr => DepthFormat::Exr,
        DepthFormatArg::Png => DepthFormat::Png16,
    };
    let progress = ProgressBar::new(reader.frame_count() as u64).with_message("converting");
    progress.set_style(
        ProgressStyle::with_template("{msg} {bar:30} {pos}/{len} frames ({eta})")
            .expect("the progress template is valid"),
    );
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    write_native(
        reader.as_ref(),
        &estimated,
        staged.dir(),
        depth_format,
        &progress,
    )
    .with_context(|| format!("cannot write {}", args.out.display()))?;
    progress.finish_and_clear();
    if let Some(report) = &alignment {
        report
            .write(&staged.dir().join(REPORT_FILE))
            .with_context(|| format!("cannot write {}", args.out.display()))?;
    }
    staged.commit()?;
    let sequence = Sequence::open(&args.out)
        .with_context(|| format!("cannot reopen the written {}", args.out.display()))?;
    println!(
        "wrote       {} ({} frames of {}x{})",
        args.out.display(),
        sequence.frame_count(),
        sequence.width(),
        sequence.height()
    );

    let check_progress = ProgressBar::new(0).with_message("checking");
    let report = check_sequence_with_progress(&sequence, &CheckOptions::default(), &check_progress)
        .with_context(|| format!("cannot check {}", args.out.display()))?;
    check_progress.finish_and_clear();
    let percent = |e: Option<f64>| e.map_or("n/a".to_string(), |e| format!("{:.3}%", e * 100.0));
    println!(
        "check       median relative reprojection error {} over {} frame pairs, {} points (depth source: {})",
        percent(report.median_reprojection_error),
        report.pairs_used,
        report.points_compared,
        report.depth_source
    );
    let others: Vec<String> = report
        .hypotheses
        .iter()
        .filter(|h| h.hypothesis != PoseHypothesis::AsStored)
        .map(|h| {
            format!(
                "{:?} {}",
                h.hypothesis,
                percent(h.median_reprojection_error)
            )
        })
        .collect();
    println!("            (poses reinterpreted: {})", others.join(", "));
    if !dropped.is_empty() {
        println!(
            "warning     {} frame(s) of the data set left out: {}",
            dropped.len(),
            dropped.join(", ")
        );
    }
    if report.warnings.is_empty() && dropped.is_empty() {
        println!("warnings    none");
        Ok(ExitCode::SUCCESS)
    } else {
        for warning in &report.warnings {
            println!("warning     {warning}");
        }
        Ok(ExitCode::from(EXIT_CHECK_WARNINGS))
    }
}
