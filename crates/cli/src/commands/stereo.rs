//! `tcod stereo`: depth from rectified stereo pairs with the built-in semi-global matcher
//! (tcod-stereo). Three inputs: one pair of image files, two folders of pairs, or a left and a
//! right native sequence (tcod synth's `<name>` and `<name>_right`, a Blender render's `left/`
//! and `right/`), which becomes a native sequence whose `depth/` is the matcher's.

use crate::commands::args::require_memory;
use crate::commands::output::{refuse_aliasing, StagedOutput};
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use tcod_data::formats::npy::write_npy;
use tcod_data::formats::rgb::read_rgb8;
use tcod_data::{DepthFormat, FrameData, Sequence, SequenceWriter};
use tcod_geometry::Image;
use tcod_pictures::disparity::{disparity_picture, DisparityMaps};
use tcod_stereo::{Census, Config, Matcher, Paths, Prefilter, StereoError};

const ABOUT: &str = "\
Inputs, told apart by what --left and --right name:
  two image files      one pair: OUT/disparity.npy (float32, left-image pixels, 0 = invalid) and
                       OUT/disparity.png (disparity with its colour bar and invalid mask); with
                       --focal and --baseline also OUT/depth.npy (z-depth, metres)
  two folders          every image of --left with a namesake in --right: OUT/<stem>.npy and
                       OUT/<stem>.png
  two native sequences a native sequence OUT/: the left sequence's rgb/, gt/, flow/, dynamic/ and
                       poses, and depth/ (npy) from the matcher, z = focal·baseline/disparity,
                       the baseline read from the two cameras' poses (they must be a rectified
                       pair); OUT/stereo/<frame>.png pictures with --pictures
The images must be rectified (rows aligned, the right camera on the left one's +x axis); the
match of left pixel x is right pixel x − d for 0 ≤ d < --max-disparity. Without --max-disparity,
a sequence with ground truth gets the range that covers its nearest depth, anything else 64.";

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PathsArg {
    /// Left→right, right→left and the two downward diagonals, in one pass (faster).
    #[value(name = "4")]
    Four,
    /// The 8 paths of Hirschmüller's SGM, in two passes.
    #[value(name = "8")]
    Eight,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum CensusArg {
    #[value(name = "5")]
    Five,
    #[value(name = "7")]
    Seven,
}

/// The matcher's settings on the command line (shared with `tcod bench stereo`).
#[derive(clap::Args, Clone, Debug)]
pub struct MatcherArgs {
    /// Disparities searched: 0 ≤ d < N pixels.
    #[arg(long, value_name = "N")]
    pub max_disparity: Option<usize>,
    /// Aggregation paths.
    #[arg(long, value_enum, default_value = "8")]
    pub paths: PathsArg,
    /// Census window side (the matching cost).
    #[arg(long, value_enum, default_value = "7")]
    pub census: CensusArg,
    /// Penalty of a ±1 px disparity step between neighbours (census units).
    #[arg(long, default_value_t = Config::default().p1)]
    pub p1: u16,
    /// Penalty of a larger jump on flat intensity; lower across image edges.
    #[arg(long, default_value_t = Config::default().p2)]
    pub p2: u16,
    /// Uniqueness margin in percent (0 turns it off): a pixel is kept only if its best cost
    /// beats every cost more than 1 px away by this much.
    #[arg(long, default_value_t = Config::default().uniqueness)]
    pub uniqueness: u16,
    /// Uniqueness margin on pairs the prefilter smooths (the larger of the two applies): the
    /// blur leaves near-ties at depth edges, and the stricter margin drops them.
    #[arg(long, default_value_t = Config::default().smoothed_uniqueness)]
    pub smoothed_uniqueness: u16,
    /// P1 on pairs the prefilter smooths (the larger of this and --p1, at most --p2): the blur
    /// leaves neighbouring disparities' costs nearly equal, and a stiffer step keeps surfaces
    /// from wandering by a pixel.
    #[arg(long, default_value_t = Config::default().smoothed_p1)]
    pub smoothed_p1: u16,
    /// Pixels invalidated on smoothed pairs beside each hole at a depth edge, on the nearer
    /// surface's side, where the blur carries its disparity onto the background (0: off).
    #[arg(long, default_value_t = Config::default().smoothed_edge_erosion)]
    pub smoothed_edge_erosion: usize,
    /// Largest left–right disagreement in pixels before a pixel is invalid.
    #[arg(long, default_value_t = 1)]
    pub lr_max_diff: u16,
    /// Turn the left–right consistency check off.
    #[arg(long)]
    pub no_lr_check: bool,
    /// Regions smaller than this many pixels are invalidated (0: off).
    #[arg(long, default_value_t = Config::default().speckle_size)]
    pub speckle_size: usize,
    /// Smoothing before the census: `auto` (a Gaussian of σ 2 px where the pair's noise
    /// would decide the census, e.g. path-traced renders; measured per pair), `off`, or a σ in
    /// pixels (above 0, at most 8).
    #[arg(long, default_value = "auto", value_parser = parse_prefilter)]
    pub prefilter: Prefilter,
}

/// `auto`, `off` or a σ in pixels.
fn parse_prefilter(text: &str) -> Result<Prefilter, String> {
    match text.trim().to_ascii_lowercase().as_str() {
        "auto" => Ok(Prefilter::Auto),
        "off" | "none" | "0" => Ok(Prefilter::Off),
        number => number
            .parse::<f32>()
            .ok()
            .filter(|sigma| *sigma > 0.0 && *sigma <= tcod_stereo::prefilter::MAX_SIGMA)
            .map(Prefilter::Gaussian)
            .ok_or_else(|| {
                format!("`{text}` is not auto, off or a σ in pixels above 0 and at most 8")
            }),
    }
}

impl MatcherArgs {
    /// The matcher configuration with `max_disparity` (the argument, else `fallback`).
    pub fn config(&self, fallback: usize) -> anyhow::Result<Config> {
        let config = Config {
            max_disparity: self.max_disparity.unwrap_or(fallback),
            paths: match self.paths {
                PathsArg::Four => Paths::Four,
                PathsArg::Eight => Paths::Eight,
            },
            census: match self.census {
                CensusArg::Five => Census::Five,
                CensusArg::Seven => Census::Seven,
            },
            p1: self.p1,
            p2: self.p2,
            uniqueness: self.uniqueness,
            smoothed_uniqueness: self.smoothed_uniqueness,
            smoothed_p1: self.smoothed_p1,
            smoothed_edge_erosion: self.smoothed_edge_erosion,
            lr_max_diff: (!self.no_lr_check).then_some(self.lr_max_diff),
            speckle_size: self.speckle_size,
            prefilter: self.prefilter,
            ..Config::default()
        };
        config.validate().map_err(|error| match error {
            StereoError::EmptyDisparityRange => {
                anyhow::anyhow!(
                    "--max-disparity must be at least 1 (the disparities searched are 0 ≤ d < N)"
                )
            }
            other => anyhow::anyhow!("matcher settings: {other}"),
        })?;
        Ok(config)
    }
}

#[derive(clap::Args)]
#[command(after_long_help = ABOUT)]
pub struct Args {
    /// The left image, folder of left images, or left native sequence.
    #[arg(long)]
    pub left: PathBuf,
    /// The right image, folder, or native sequence (same kind as --left).
    #[arg(long)]
    pub right: PathBuf,
    /// Output folder (refused if it exists and is not empty, unless --force).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub matcher: MatcherArgs,
    /// Focal length in pixels (one pair): also write OUT/depth.npy.
    #[arg(long)]
    pub focal: Option<f64>,
    /// Baseline in metres: for one pair with --focal; for sequences it overrides the poses'.
    #[arg(long)]
    pub baseline: Option<f64>,
    /// Sequences: also write a disparity picture per frame to OUT/stereo/.
    #[arg(long)]
    pub pictures: bool,
}

/// The default range where the data say nothing.
const DEFAULT_MAX_DISPARITY: usize = 64;

/// Fails when matching `width`x`height` pairs with `config` would need more memory than is
/// free, naming the size and the disparity range asked for.
fn require_matcher_memory(config: &Config, width: usize, height: usize) -> anyhow::Result<()> {
    let paths = match config.paths {
        Paths::Four => 4,
        Paths::Eight => 8,
    };
    require_memory(
        &format!(
            "matching {width}x{height} pairs over 0 ≤ d < {} ({paths} paths; fewer disparities \
             or --paths 4 need less)",
            config.max_disparity
        ),
        config.memory_bytes(width, height),
    )
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    refuse_aliasing(
        &args.out,
        "--out",
        &[("--left", &args.left), ("--right", &args.right)],
    )?;
    for (what, path) in [("--left", &args.left), ("--right", &args.right)] {
        if !path.exists() {
            bail!("{what} {} does not exist", path.display());
        }
    }
    let is_sequence = |p: &Path| p.join(tcod_data::sequence::SEQUENCE_FILE).is_file();
    match (args.left.is_dir(), args.right.is_dir()) {
        (false, false) => run_pair(&args),
        (true, true) if is_sequence(&args.left) && is_sequence(&args.right) => run_sequences(&args),
        (true, true) => run_folders(&args),
        _ => bail!(
            "--left {} and --right {} must both be image files, both folders or both native \
             sequences",
            args.left.display(),
            args.right.display()
        ),
    }
}

/// Matches one pair, naming both files when their sizes differ.
pub fn match_files(
    matcher: &mut Matcher,
    left_path: &Path,
    right_path: &Path,
    left: &Image<u8>,
    right: &Image<u8>,
) -> anyhow::Result<Image<f32>> {
    matcher.match_pair(left, right).map_err(|error| match error {
        StereoError::SizeMismatch { .. } => anyhow::anyhow!(
            "the left image {} is {}x{} but the right image {} is {}x{}: a rectified pair has one size",
            left_path.display(),
            left.width(),
            left.height(),
            right_path.display(),
            right.width(),
            right.height()
        ),
        other => anyhow::anyhow!(
            "matching {} with {}: {other}",
            left_path.display(),
            right_path.display()
        ),
    })
}

fn read_image(path: &Path, what: &str) -> anyhow::Result<Image<u8>> {
    read_rgb8(path).with_context(|| format!("{what} {}", path.display()))
}

/// What the summary says of the pairs smoothed before the census (nothing when none was).
fn smoothing_note(smoothed: usize, pairs: usize, sigma: Option<f32>) -> String {
    match (smoothed, sigma) {
        (0, _) => String::new(),
        (_, Some(sigma)) if pairs == 1 => {
            format!(" (smoothed by σ {sigma} px before the census: a noisy pair)")
        }
        _ => format!(" ({smoothed} of {pairs} pairs smoothed before the census: noisy)"),
    }
}

fn valid_share(disparity: &Image<f32>) -> f64 {
    let valid = disparity.data().iter().filter(|&&d| d > 0.0).count();
    100.0 * valid as f64 / disparity.data().len().max(1) as f64
}

fn run_pair(args: &Args) -> anyhow::Result<ExitCode> {
    let config = args.matcher.config(DEFAULT_MAX_DISPARITY)?;
    let rig = match (args.focal, args.baseline) {
        (Some(focal), Some(baseline)) => Some((focal, baseline)),
        (None, None) => None,
        _ => bail!("--focal and --baseline go together (depth = focal·baseline/disparity)"),
    };
    let left = read_image(&args.left, "--left")?;
    let right = read_image(&args.right, "--right")?;
    require_matcher_memory(&config, left.width(), left.height())?;
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let mut matcher = Matcher::new(config.clone());
    let start = Instant::now();
    let disparity = match_files(&mut matcher, &args.left, &args.right, &left, &right)?;
    let elapsed = start.elapsed();
    write_npy(staged.dir().join("disparity.npy"), &disparity)?;
    let title = format!(
        "{}: {:.1} % valid, 0 ≤ d < {}",
        args.left.display(),
        valid_share(&disparity),
        config.max_disparity
    );
    let maps = DisparityMaps {
        left: Some(&left),
        disparity: &disparity,
        truth: None,
    };
    let picture = disparity_picture(&maps, config.max_disparity as f32, &title);
    tcod_pictures::write_png(&staged.dir().join("disparity.png"), &picture)?;
    if let Some((focal, baseline)) = rig {
        let depth = tcod_stereo::disparity_to_depth(&disparity, focal, baseline)
            .map_err(|e| anyhow::anyhow!("--focal/--baseline: {e}"))?;
        write_npy(staged.dir().join("depth.npy"), &depth)?;
    }
    staged.commit()?;
    let sigma = matcher.last_prefilter_sigma();
    println!(
        "matched {}x{} with {} disparities in {:.1} ms{}: {:.1} % valid; wrote {}/disparity.npy and disparity.png{}",
        left.width(),
        left.height(),
        config.max_disparity,
        elapsed.as_secs_f64() * 1e3,
        smoothing_note(usize::from(sigma.is_some()), 1, sigma),
        valid_share(&disparity),
        args.out.display(),
        if rig.is_some() { " and depth.npy" } else { "" }
    );
    Ok(ExitCode::SUCCESS)
}

fn is_image(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
}

fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let progress = ProgressBar::new(total);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} pairs, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message(what.to_string());
    progress
}

fn run_folders(args: &Args) -> anyhow::Result<ExitCode> {
    let config = args.matcher.config(DEFAULT_MAX_DISPARITY)?;
    let mut lefts: Vec<PathBuf> = std::fs::read_dir(&args.left)
        .with_context(|| format!("--left {}: cannot list it", args.left.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| is_image(p))
        .collect();
    lefts.sort();
    if lefts.is_empty() {
        bail!("--left {} holds no PNG or JPEG images", args.left.display());
    }
    for left in &lefts {
        let name = left.file_name().expect("a listed file has a name");
        if !args.right.join(name).is_file() {
            bail!(
                "{} has no namesake in --right {} (pairs are matched by file name)",
                left.display(),
                args.right.display()
            );
        }
    }
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let mut matcher = Matcher::new(config.clone());
    let progress = progress_bar(lefts.len() as u64, "stereo");
    let mut matching = Duration::ZERO;
    let mut smoothed = 0;
    for left_path in &lefts {
        let right_path = args.right.join(left_path.file_name().expect("named"));
        let left = read_image(left_path, "left image")?;
        let right = read_image(&right_path, "right image")?;
        // The buffers only grow, so the check is against the largest pair yet.
        require_matcher_memory(&config, left.width(), left.height())?;
        let start = Instant::now();
        let disparity = match_files(&mut matcher, left_path, &right_path, &left, &right)?;
        matching += start.elapsed();
        smoothed += usize::from(matcher.last_prefilter_sigma().is_some());
        let stem = left_path
            .file_stem()
            .expect("named")
            .to_string_lossy()
            .into_owned();
        write_npy(staged.dir().join(format!("{stem}.npy")), &disparity)?;
        let title = format!("{stem}: {:.1} % valid", valid_share(&disparity));
        let maps = DisparityMaps {
            left: Some(&left),
            disparity: &disparity,
            truth: None,
        };
        let picture = disparity_picture(&maps, config.max_disparity as f32, &title);
        tcod_pictures::write_png(&staged.dir().join(format!("{stem}.png")), &picture)?;
        progress.inc(1);
    }
    staged.commit()?;
    progress.finish_and_clear();
    println!(
        "matched {} pairs ({:.1} ms per pair in the matcher{}) into {}",
        lefts.len(),
        matching.as_secs_f64() * 1e3 / lefts.len() as f64,
        smoothing_note(smoothed, lefts.len(), None),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The range covering the nearest ground-truth depth of the first frame (plus a margin), when
/// the sequence has ground truth.
fn range_from_truth(
    sequence: &Sequence,
    focal: f64,
    baseline: f64,
) -> anyhow::Result<Option<usize>> {
    let Some(truth) = sequence.read_gt(0)? else {
        return Ok(None);
    };
    let nearest = truth
        .data()
        .iter()
        .copied()
        .filter(|&z| z.is_finite() && z > 0.0)
        .fold(f32::INFINITY, f32::min);
    if !nearest.is_finite() {
        return Ok(None);
    }
    let range = tcod_stereo::disparity_range_for(focal, baseline, nearest as f64 * 0.9)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(Some(range.min(tcod_stereo::MAX_DISPARITY_RANGE)))
}

fn run_sequences(args: &Args) -> anyhow::Result<ExitCode> {
    let left =
        Sequence::open(&args.left).with_context(|| format!("--left {}", args.left.display()))?;
    let right =
        Sequence::open(&args.right).with_context(|| format!("--right {}", args.right.display()))?;
    if left.size() != right.size() || left.frame_count() != right.frame_count() {
        bail!(
            "--left {} ({}x{}, {} frames) and --right {} ({}x{}, {} frames) are not one stereo sequence",
            args.left.display(),
            left.width(),
            left.height(),
            left.frame_count(),
            args.right.display(),
            right.width(),
            right.height(),
            right.frame_count()
        );
    }
    let intrinsics = *left.intrinsics();
    let focal = intrinsics.fx;
    let baseline = match args.baseline {
        Some(b) => b,
        None => tcod_stereo::baseline_from_poses(left.pose(0), right.pose(0)).map_err(|e| {
            anyhow::anyhow!(
                "{} and {} (frame {}): {e}; pass --baseline for a rig without usable poses",
                args.left.display(),
                args.right.display(),
                left.frame_name(0)
            )
        })?,
    };
    let fallback = range_from_truth(&left, focal, baseline)?.unwrap_or(DEFAULT_MAX_DISPARITY);
    let config = args.matcher.config(fallback)?;
    require_matcher_memory(&config, left.width(), left.height())?;
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let mut writer = SequenceWriter::create(
        staged.dir(),
        left.width(),
        left.height(),
        intrinsics,
        DepthFormat::Npy,
    )?;
    if args.pictures {
        std::fs::create_dir_all(staged.dir().join("stereo"))?;
    }
    println!(
        "{} frames at {}x{}: focal {:.2} px, baseline {:.4} m, 0 ≤ d < {} ({} paths)",
        left.frame_count(),
        left.width(),
        left.height(),
        focal,
        baseline,
        config.max_disparity,
        match config.paths {
            Paths::Four => 4,
            Paths::Eight => 8,
        }
    );
    let mut matcher = Matcher::new(config.clone());
    let progress = progress_bar(left.frame_count() as u64, "stereo");
    let mut matching = Duration::ZERO;
    let mut valid = 0.0;
    let mut smoothed = 0;
    for i in 0..left.frame_count() {
        let left_rgb = left.read_rgb8(i)?;
        let right_rgb = right.read_rgb8(i)?;
        let start = Instant::now();
        let disparity = match_files(
            &mut matcher,
            &left.rgb_path(i),
            &right.rgb_path(i),
            &left_rgb,
            &right_rgb,
        )?;
        matching += start.elapsed();
        smoothed += usize::from(matcher.last_prefilter_sigma().is_some());
        valid += valid_share(&disparity);
        let depth = tcod_stereo::disparity_to_depth(&disparity, focal, baseline)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let gt = left.read_gt(i)?;
        if args.pictures {
            let truth = gt
                .as_ref()
                .map(|gt| tcod_stereo::depth_to_disparity(gt, focal, baseline))
                .transpose()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let maps = DisparityMaps {
                left: Some(&left_rgb),
                disparity: &disparity,
                truth: truth.as_ref(),
            };
            let title = format!(
                "frame {}: {:.1} % valid",
                left.frame_name(i),
                valid_share(&disparity)
            );
            let picture = disparity_picture(&maps, config.max_disparity as f32, &title);
            let path = staged
                .dir()
                .join("stereo")
                .join(format!("{}.png", left.frame_name(i)));
            tcod_pictures::write_png(&path, &picture)?;
        }
        let rgb = left.read_rgb(i)?;
        let flow = left.read_flow(i)?;
        let dynamic = left.read_dynamic(i)?;
        writer.write_frame(FrameData {
            name: left.frame_name(i),
            pose: *left.pose(i),
            rgb: &rgb,
            depth: &depth,
            gt: gt.as_ref(),
            flow: flow.as_ref(),
            dynamic: dynamic.as_ref(),
        })?;
        progress.inc(1);
    }
    writer.finish()?;
    staged.commit()?;
    progress.finish_and_clear();
    let frames = left.frame_count();
    println!(
        "wrote {} ({} frames, {:.1} % valid on average, {:.1} ms per frame in the matcher{})",
        args.out.display(),
        frames,
        valid / frames as f64,
        matching.as_secs_f64() * 1e3 / frames as f64,
        smoothing_note(smoothed, frames, None)
    );
    Ok(ExitCode::SUCCESS)
}

/// The matcher's disparity of every pair, as `<frame name>.npy` in a temporary folder that
/// lives as long as the returned handle: `tcod convert --estimator sgm` reads it as
/// `--estimated` disparity (so the data set itself is never written to).
pub fn estimate_folder(
    pairs: &tcod_data::datasets::pairs::StereoPairs,
    max_disparity: usize,
) -> anyhow::Result<(
    tempfile::TempDir,
    tcod_data::datasets::estimated::EstimatedFolder,
)> {
    use tcod_data::datasets::estimated::{DepthEncoding, EstimatedFolder};
    let scratch = tempfile::tempdir().context("a temporary folder for the matcher's output")?;
    let config = Config::with_max_disparity(max_disparity);
    config.validate().map_err(|error| {
        anyhow::anyhow!("the stereo matcher for {}: {error}", pairs.description)
    })?;
    let mut matcher = Matcher::new(config.clone());
    eprintln!(
        "  stereo matcher: {} (0 ≤ d < {max_disparity}, 8 paths)",
        pairs.description
    );
    let progress = progress_bar(pairs.frames.len() as u64, "matching");
    let start = Instant::now();
    for frame in &pairs.frames {
        let left = read_image(&frame.left, "left image")?;
        let right = read_image(&frame.right, "right image")?;
        // The buffers only grow, so the check is against the largest pair yet.
        require_matcher_memory(&config, left.width(), left.height())?;
        let disparity = match_files(&mut matcher, &frame.left, &frame.right, &left, &right)?;
        write_npy(
            scratch.path().join(format!("{}.npy", frame.name)),
            &disparity,
        )?;
        progress.inc(1);
    }
    progress.finish_and_clear();
    eprintln!(
        "  matched {} pairs in {:.1} s",
        pairs.frames.len(),
        start.elapsed().as_secs_f64()
    );
    let folder = EstimatedFolder::new(
        scratch.path(),
        DepthEncoding::Disparity {
            baseline: pairs.baseline,
            focal: pairs.focal,
        },
    )?;
    Ok((scratch, folder))
}
