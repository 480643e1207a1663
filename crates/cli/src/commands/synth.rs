//! `tcod synth`: writes synthetic native sequences with exact ground truth.

use crate::commands::args::{bounded_count, parse_size, require_memory, Size, MAX_COUNT};
use crate::commands::output::StagedOutput;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use tcod_data::synth::estimator::Estimator;
use tcod_data::synth::generate::{generate, Preset, SynthOptions, STEREO_BASELINE};
use tcod_data::DepthFormat;

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PresetArg {
    /// 4 sequences × 24 frames at 160x128: a first run in seconds.
    Quickstart,
    /// 48 sequences × 32 frames at 320x256, for training.
    Train,
    /// 8 sequences × 48 frames at 320x256, for evaluation; never shares a scene with `train`.
    Eval,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum EstimatorArg {
    /// Stereo-like: error σ = k·z², low-frequency flicker per frame, edge bleeding, small holes.
    Stereo,
    /// Monocular-like: per-frame scale and shift of inverse depth, smooth distortion, blur.
    Mono,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum DepthFormatArg {
    /// OpenEXR, one float channel `Z`.
    Exr,
    /// NumPy float32 H×W.
    Npy,
    /// 16-bit PNG, millimetres.
    Png,
}

/// What each sequence folder holds, shown after `--help`.
const LAYOUT: &str = "\
Each sequence goes to <out>/<preset>_<iiii>/ (docs/method.md §4 native format): a textured room with moving \
boxes, spheres and cylinders, ray cast exactly.
  sequence.json   size, intrinsics (fx = 0.8·width), world-to-camera poses (OpenCV axes)
  rgb/            8-bit colour, anti-aliased (--samples² rays per pixel)
  depth/          the simulated estimate (--estimator), metres, 0 = hole
  gt/             exact z-depth, metres
  flow/           forward flow t→t+1 in pixels (.flo; none for the last frame); pixels whose point
                  is occluded or leaves the view in frame t+1 hold 1e10 (Middlebury's unknown)
  dynamic/        255 where the pixel's 3-D point moves between t and t+1, else 0
With --stereo the right camera (0.1 m along the left camera's x axis) is a second sequence \
<name>_right/. The same options always give identical files. Existing non-empty sequence \
folders are never overwritten.";

#[derive(clap::Args)]
#[command(after_long_help = LAYOUT)]
pub struct Args {
    /// Folder to write into (created when missing); sequence i goes to <out>/<preset>_<iiii>/.
    /// An existing, non-empty folder is refused unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace an existing --out folder (only once the new sequences are completely written).
    #[arg(long)]
    pub force: bool,
    /// Defaults for --sequences, --frames and --size, and the seed space: `train` and `eval`
    /// never produce the same scene.
    #[arg(long, value_enum, default_value = "quickstart")]
    pub preset: PresetArg,
    /// Number of sequences (default: the preset's).
    #[arg(long)]
    pub sequences: Option<usize>,
    /// Frames per sequence (default: the preset's).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Image size as WIDTHxHEIGHT, e.g. 160x128 (default: the preset's).
    #[arg(long, value_parser = synth_size)]
    pub size: Option<Size>,
    /// Seed of the whole data set; sequence i's scene depends only on (preset, seed, i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which kind of depth estimator depth/ imitates.
    #[arg(long, value_enum, default_value = "stereo")]
    pub estimator: EstimatorArg,
    /// Also render a right camera 0.1 m to the right, as a second sequence <name>_right/.
    #[arg(long)]
    pub stereo: bool,
    /// Encoding of depth/ and gt/.
    #[arg(long, value_enum, default_value = "npy")]
    pub depth_format: DepthFormatArg,
    /// Rays per pixel along each axis for the colour (anti-aliasing; ground truth uses the
    /// pixel centre).
    #[arg(long, default_value_t = 3)]
    pub samples: usize,
}

/// A [`parse_size`] with the renderer's bounds: sides between 8 and 8192.
fn synth_size(text: &str) -> Result<Size, String> {
    let size = parse_size(text)?;
    if !(8..=8192).contains(&size.width) || !(8..=8192).contains(&size.height) {
        return Err(format!(
            "size {size}: width and height must be between 8 and 8192"
        ));
    }
    Ok(size)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let preset = match args.preset {
        PresetArg::Quickstart => Preset::Quickstart,
        PresetArg::Train => Preset::Train,
        PresetArg::Eval => Preset::Eval,
    };
    let mut options = SynthOptions::from_preset(preset);
    if let Some(sequences) = args.sequences {
        options.sequences = sequences;
    }
    if let Some(frames) = args.frames {
        options.frames = frames;
    }
    if let Some(Size { width, height }) = args.size {
        options.width = width;
        options.height = height;
    }
    options.seed = args.seed;
    options.stereo = args.stereo;
    options.estimator = Estimator::preset(match args.estimator {
        EstimatorArg::Stereo => "stereo",
        EstimatorArg::Mono => "mono",
    })
    .expect("both estimator presets exist");
    options.depth_format = match args.depth_format {
        DepthFormatArg::Exr => DepthFormat::Exr,
        DepthFormatArg::Npy => DepthFormat::Npy,
        DepthFormatArg::Png => DepthFormat::Png16,
    };
    bounded_count("--sequences", options.sequences, MAX_COUNT)?;
    bounded_count("--frames", options.frames, MAX_COUNT)?;
    // Each frame being rendered holds about ten float planes (colour, depth, truth, flow,
    // masks) and the renderer runs one frame per worker thread.
    let frame_bytes = (options.width * options.height * 4 * 10) as u64;
    require_memory(
        &format!(
            "--size {}x{} on {} threads",
            options.width,
            options.height,
            rayon::current_num_threads()
        ),
        frame_bytes * rayon::current_num_threads() as u64,
    )?;
    anyhow::ensure!(
        (1..=16).contains(&args.samples),
        "--samples must be between 1 and 16"
    );
    options.render.samples_per_axis = args.samples;

    let cameras = if options.stereo { 2 } else { 1 };
    let total = (options.sequences * options.frames * cameras) as u64;
    let progress = ProgressBar::new(total);
    progress.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    progress.set_message("synth");
    let start = Instant::now();
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let written = generate(&options, staged.dir(), &progress)
        .with_context(|| format!("writing sequences to {}", args.out.display()))?;
    let written: Vec<PathBuf> = written
        .iter()
        .map(|path| match path.strip_prefix(staged.dir()) {
            Ok(relative) => args.out.join(relative),
            Err(_) => path.clone(),
        })
        .collect();
    staged.commit()?;
    progress.finish_and_clear();
    println!(
        "wrote {} sequence(s) of {} frames at {}x{} ({} estimate{}) to {} in {:.1} s",
        written.len(),
        options.frames,
        options.width,
        options.height,
        options.estimator.name(),
        if options.stereo {
            format!(", right camera {STEREO_BASELINE} m")
        } else {
            String::new()
        },
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    for path in &written {
        println!("  {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
