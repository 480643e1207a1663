//! `tcod samples`: Θ training samples written as files a person can inspect.

use crate::commands::output::{refuse_aliasing, StagedOutput};

/// The most samples one run writes (each is a folder of pictures).
const MAX_SAMPLES: usize = 100_000;
use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use tcod_data::formats::rgb::write_rgb8;
use tcod_pictures::contact_sheet::contact_sheet;
use tcod_train::samples::export::write_sample;
use tcod_train::samples::SampleGenerator;
use tcod_train::sources::open_sources;
use tcod_train::Recipe;

use super::args::{parse_size_once_height_first, require_memory, Size};

/// Bytes per pixel of one sample: depth, prior depth, ground truth, valid mask, two colour
/// images (float32) and its contact-sheet panels (8-bit), while it is built and written.
const SAMPLE_BYTES_PER_PIXEL: u64 = 4 * 10 + 3 * 8;

/// Samples shown in `DIR/contact_sheet.png` (each sample also has its own `sheet.png`).
const SHEET_SAMPLES: usize = 6;

#[derive(clap::Args)]
#[command(
    long_about = "Write Θ training samples as files a person can inspect.\n\n\
        Each sample is frame t of a sequence with the ground truth of frame t-k reprojected \
        into it through the splat of the online prior (d_p, c_p), the estimated depth d_t, \
        c_t, the ground truth g and its validity mask, after the recipe's augmentation. \
        DIR/<i>/ holds depth.npy, prior_depth.npy, gt.npy (metres, after augmentation), \
        rgb.png, prior_rgb.png, valid.png, meta.json (sequence, t, k, crop [x, y, width, \
        height], depth_scale, flip) and sheet.png; DIR/contact_sheet.png shows the first few."
)]
pub struct Args {
    /// Training recipe (TOML); its [data] section names the sequences, its crop, offsets and
    /// [augmentation] apply.
    #[arg(
        long,
        required_unless_present = "sequence",
        conflicts_with = "sequence"
    )]
    config: Option<PathBuf>,
    /// Native sequence folders with gt/ (instead of a recipe; the paper's augmentation, no crop
    /// unless --crop).
    #[arg(long, num_args = 1..)]
    sequence: Vec<PathBuf>,
    /// Number of samples to write.
    #[arg(long, default_value_t = 8)]
    count: usize,
    /// Seed of the samples (default: the recipe's).
    #[arg(long)]
    seed: Option<u64>,
    /// No augmentation: the whole frame, depth scale 1, colours as recorded.
    #[arg(long)]
    no_augment: bool,
    /// Crop size WIDTHxHEIGHT with --sequence (a recipe has its own `crop`). A portrait size is
    /// written width=W,height=H (this command read HEIGHTxWIDTH before).
    #[arg(long, value_parser = parse_size_once_height_first, conflicts_with = "config")]
    crop: Option<Size>,
    /// Output folder (an existing, non-empty one is refused unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing --out folder (only once the new samples are completely written).
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !(1..=MAX_SAMPLES).contains(&args.count) {
        bail!("--count {} must be between 1 and {MAX_SAMPLES}", args.count);
    }
    for (name, input) in args
        .sequence
        .iter()
        .map(|p| ("--sequence", p))
        .chain(args.config.iter().map(|p| ("--config", p)))
    {
        refuse_aliasing(&args.out, "--out", &[(name, input)])?;
    }
    let staged = StagedOutput::begin(&args.out, "--out", args.force)?;
    let out_dir = staged.dir().to_path_buf();
    let (recipe, crop) = match &args.config {
        Some(path) => {
            let recipe = Recipe::load(path)?;
            let crop = recipe.crop;
            (recipe, Some(crop))
        }
        None => {
            let mut recipe = Recipe::paper_temporal();
            recipe.data.sequences = args
                .sequence
                .iter()
                .map(|p| p.display().to_string())
                .collect();
            (recipe, args.crop.map(|size| [size.height, size.width]))
        }
    };
    // Samples are written one at a time, so --count multiplies the disk used, not the memory;
    // one sample and the sheets kept for the contact sheet are held at once.
    if let Some([height, width]) = crop.filter(|_| !args.no_augment) {
        let pixels = (width as u64).saturating_mul(height as u64);
        require_memory(
            &match &args.config {
                Some(path) => format!("crop = [{height}, {width}] of {}", path.display()),
                None => format!("--crop {width}x{height}"),
            },
            pixels.saturating_mul(SAMPLE_BYTES_PER_PIXEL * (1 + SHEET_SAMPLES as u64)),
        )?;
    }
    let mut settings = recipe.sample_settings(!args.no_augment);
    settings.crop = if args.no_augment { None } else { crop };
    if let Some(seed) = args.seed {
        settings.seed = seed;
    }
    let sources = open_sources(&recipe.data)?;
    let generator = SampleGenerator::new(sources.training, settings.clone())?;

    // A seeded choice of frames, so a handful of samples spreads over the sequences.
    let mut order: Vec<usize> = (0..generator.len()).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed));
    let progress = ProgressBar::new(args.count as u64).with_style(
        ProgressStyle::with_template("samples {bar:30} {pos}/{len} {elapsed}").expect("valid"),
    );
    let generator = Arc::new(generator);
    let mut sheets = Vec::new();
    let (mut valid, mut covered, mut pixels) = (0usize, 0usize, 0usize);
    for i in 0..args.count {
        let epoch = (i / order.len()) as u64;
        let index = order[i % order.len()];
        let sample = generator.theta_sample(epoch, index)?;
        let sheet = write_sample(&out_dir.join(i.to_string()), &sample)?;
        valid += sample.valid.data().iter().filter(|&&v| v > 0).count();
        covered += sample
            .prior_depth
            .data()
            .iter()
            .filter(|&&d| d > 0.0)
            .count();
        pixels += sample.valid.pixel_count();
        if sheets.len() < SHEET_SAMPLES {
            sheets.push((format!("sample {i}"), sheet));
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    write_rgb8(
        out_dir.join("contact_sheet.png"),
        &contact_sheet(&sheets, 1),
    )?;
    staged.commit()?;
    let sheet_path = args.out.join("contact_sheet.png");
    println!(
        "wrote {} samples to {} (valid ground truth {:.1} % of pixels, prior coverage {:.1} %); \
         contact sheet: {}",
        args.count,
        args.out.display(),
        100.0 * valid as f64 / pixels.max(1) as f64,
        100.0 * covered as f64 / pixels.max(1) as f64,
        sheet_path.display()
    );
    Ok(ExitCode::SUCCESS)
}
