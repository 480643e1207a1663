//! One training run of Θ or Φ on burn-train, in a run folder:
//!
//! ```text
//! RUN/config.toml      the resolved recipe, every default written out
//! RUN/record.json      the other inputs: --init, --temporal (by SHA-256), the sequences, devices
//! RUN/checkpoints/     model, optimiser and scheduler records of the last rounds (atomic writes),
//!                      each round sealed by its checksums (seal-N.txt) once complete
//! RUN/log.jsonl        one line per step and per validation (see `log`)
//! RUN/final/           temporal.safetensors or spatial.safetensors: release key names, the
//!                      paper's α convention in the metadata
//! ```
//!
//! burn-train runs the loop (`SupervisedTraining` with its single-device strategy, the loss
//! metric, its dashboard or plain progress lines, checkpoints through [`AtomicCheckpointer`](checkpoint::AtomicCheckpointer));
//! its "epoch" is a round of `checkpoint_every` steps (see [`crate::run::schedule`]). `--resume`
//! continues from the newest intact round (see [`seal`]) and reproduces the uninterrupted run's
//! batches; it refuses other inputs than the run's record names.
//! Ctrl-C stops after the current step; the run resumes from its last round's checkpoint.

mod budget;
pub mod checkpoint;
mod folder;
mod launch;
pub mod log;
mod phi;
pub mod progress;
pub mod record;
pub mod schedule;
pub mod seal;
pub mod steps;
mod theta;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::tensor::Device;
use burn::train::Interrupter;

use checkpoint::RoundSealer;
pub use folder::{differing_keys, final_weights, resolve_weights};
use folder::{RunFolder, Start};
use launch::RunContext;
use log::RunLog;
use phi::train_phi;
use schedule::{SampleSchedule, StepCursor};
use theta::train_theta;

use crate::loader::SampleBatcher;
use crate::recipe::{Network, Recipe};
use crate::samples::SampleGenerator;
use crate::sources::open_sources;
use record::{RunRecord, SourceIdentity, WeightsIdentity};

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Samples(#[from] crate::samples::SampleError),
    #[error(transparent)]
    Net(#[from] tcod_nets::NetError),
    // The cause is part of the message, so it is not also returned from `source()`.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("training failed: {0}")]
    Failed(String),
}

pub(super) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |error| TrainError::Io {
        path: path.to_owned(),
        error,
    }
}

/// What to train and where.
pub struct TrainRequest {
    pub recipe: Recipe,
    pub out: PathBuf,
    /// Initial weights (fine-tuning): a weights file or a run folder.
    pub init: Option<PathBuf>,
    /// Continue the run in `out` from its newest intact checkpoint.
    pub resume: bool,
    /// Replace the run in `out` (its checkpoints, log and final weights) by a new one.
    pub force: bool,
    /// The device to train on (its autodiff version is used).
    pub device: Device,
    /// Data-parallel devices (burn-train's multi-device strategy); empty or one: `device` alone.
    /// Each step then takes one batch per device.
    pub devices: Vec<Device>,
    /// For Φ on d_f: the trained Θ (weights file or run folder).
    pub temporal: Option<PathBuf>,
}

/// How a run went.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub steps: usize,
    /// The losses of the steps run by this call, in order.
    pub losses: Vec<f64>,
    /// The losses of the lines `log.jsonl` got from this call (means over `log_every` steps).
    pub logged_losses: Vec<f64>,
    pub validation: Option<serde_json::Map<String, serde_json::Value>>,
    pub final_weights: Option<PathBuf>,
    pub interrupted: bool,
    pub seconds: f64,
    pub resumed_from_step: usize,
}

/// Total steps and steps per round of a recipe with `samples` samples per epoch.
pub fn plan_steps(recipe: &Recipe, samples: usize) -> (usize, usize) {
    let total = recipe.steps.unwrap_or_else(|| {
        recipe
            .epochs
            .saturating_mul(samples)
            .div_ceil(recipe.batch_size.max(1))
            .max(1)
    });
    (total, recipe.checkpoint_every.min(total).max(1))
}

/// Trains the recipe's network. Every check that can fail (recipe, data, VGG weights, run
/// folder) runs before the first step.
pub fn train(request: TrainRequest) -> Result<TrainSummary, TrainError> {
    let TrainRequest {
        recipe,
        out,
        init,
        resume,
        force,
        device,
        devices,
        temporal,
    } = request;
    let shards = devices.len().max(1);
    recipe.validate().map_err(TrainError::Setup)?;
    let start = match (resume, force) {
        (true, true) => {
            return Err(TrainError::Setup(
                "--resume continues the run and --force replaces it: give one of them".into(),
            ))
        }
        (true, false) => Start::Resume,
        (false, true) => Start::Afresh,
        (false, false) => Start::New,
    };
    let uses_theta = recipe.network == Network::Spatial
        && recipe.data.phi_input == crate::samples::PhiInput::Fused;
    if let (Some(path), false) = (&temporal, uses_theta) {
        return Err(TrainError::Setup(format!(
            "--temporal {}: {}",
            path.display(),
            match recipe.network {
                Network::Temporal => "only `tcod train spatial` takes a trained Θ",
                Network::Spatial => "not used, since data.phi_input = \"depth\" trains Φ on d_t",
            }
        )));
    }
    let vgg_path = match recipe.network {
        Network::Temporal => recipe.vgg_weights_needed().map_err(TrainError::Setup)?,
        Network::Spatial => None,
    };
    // `estimator = "sgm"` sources cache the matcher's maps beside the run.
    let mut data = recipe.data.clone();
    for source in &mut data.sources {
        source.sgm_cache = Some(out.join("sgm-cache"));
    }
    let sources = open_sources(&data)?;
    let identities = |list: &[Arc<dyn crate::sources::sequence::SequenceSource>]| {
        list.iter()
            .map(|s| SourceIdentity::of(s.as_ref()))
            .collect::<Vec<_>>()
    };
    let (training_identity, validation_identity) = (
        identities(&sources.training),
        identities(&sources.validation),
    );
    // Before any sample is made: the generators size their buffers from the recipe.
    budget::check_memory(&recipe, &budget::FrameSizes::of(&sources), shards)?;
    let training = Arc::new(SampleGenerator::new(
        sources.training,
        recipe.sample_settings(true),
    )?);
    let validation = if sources.validation.is_empty() {
        None
    } else {
        Some(Arc::new(SampleGenerator::new(
            sources.validation,
            recipe.sample_settings(false),
        )?))
    };
    let (total_steps, per_round) = plan_steps(&recipe, training.len());

    let weights_identity = |path: &Option<PathBuf>, network| {
        path.as_ref()
            .map(|p| resolve_weights(p, network).and_then(|file| WeightsIdentity::of(&file)))
            .transpose()
    };
    let record = RunRecord {
        devices: shards,
        init: weights_identity(&init, recipe.network)?,
        temporal: weights_identity(&temporal, Network::Temporal)?,
        training: training_identity,
        validation: validation_identity,
    };
    let RunFolder {
        last_round,
        first_step,
    } = RunFolder::prepare(&out, &recipe, &record, start, total_steps)?;
    // burn-train's epochs are rounds: those done, and enough for the remaining steps.
    let rounds =
        last_round.unwrap_or(0) + total_steps.saturating_sub(first_step).div_ceil(per_round);
    let log = Arc::new(
        RunLog::open(
            &out.join("log.jsonl"),
            first_step,
            recipe.learning_rate,
            training.len(),
            recipe.batch_size,
        )
        .map_err(io(&out.join("log.jsonl")))?
        .with_devices(shards)
        .with_log_every(recipe.log_every)
        .with_validation_hook(curves_hook(&out, &recipe)),
    );

    device.seed(recipe.seed);
    let train_device = device.clone().autodiff();
    let started = Instant::now();
    let interrupter = Interrupter::new();
    let round_log = log.clone();
    let cursor = StepCursor::resuming(last_round.unwrap_or(0), first_step, interrupter.clone())
        .on_round_end(move |_| round_log.end_round());
    let seal_log = log.clone();
    let sealer = RoundSealer::new(
        &out.join("checkpoints"),
        cursor.clone(),
        Box::new(move |steps| seal_log.before_checkpoint(steps)),
    );
    // The dashboard's quit key stops this interrupter; the watcher makes it a graceful stop.
    let dashboard = Interrupter::new();
    let stop_watch = StopWatch::start(cursor.clone(), dashboard.clone(), log.clone());
    let batcher = SampleBatcher {
        inverse_depth: recipe.inverse_depth,
    };
    let schedule = SampleSchedule::new(training.len(), recipe.seed);
    let batch = recipe.batch_size;
    let valid_batches = validation
        .as_ref()
        .map(|v| v.len().div_ceil(batch))
        .unwrap_or(0);

    let context = RunContext {
        recipe: &recipe,
        out: &out,
        rounds,
        last_round,
        per_round,
        total_steps,
        valid_batches,
        batcher,
        interrupter: &interrupter,
        cursor: &cursor,
        dashboard: &dashboard,
        devices: &devices,
        train_device: &train_device,
        device: &device,
        sealer: &sealer,
    };
    let result = match recipe.network {
        Network::Temporal => train_theta(
            &context,
            &init,
            vgg_path,
            &training,
            &validation,
            schedule,
            &log,
        ),
        Network::Spatial => train_phi(
            &context,
            &init,
            &temporal,
            &training,
            &validation,
            schedule,
            &log,
        ),
    };
    stop_watch.finish();
    log.finish();
    let (final_path, interrupted) = result?;
    if let Some(step) = log.diverged_at() {
        let kept = match checkpoint::resume_point(&out.join("checkpoints")).intact {
            Some((round, steps)) => format!(
                "the newest checkpoint kept is round {round} at step {steps}, whose losses were \
                 all finite"
            ),
            None => "no checkpoint was kept (none had only finite losses)".to_string(),
        };
        return Err(TrainError::Failed(format!(
            "the loss is not finite at step {step} (diverged: lower learning_rate); the \
             checkpoint of the steps since was discarded, {kept}, and no final weights were \
             written"
        )));
    }
    // Every step of the budget trains, or the run says why not.
    if !interrupted && log.steps() != total_steps {
        return Err(TrainError::Failed(format!(
            "the run ended after {} of its {total_steps} steps, without being stopped",
            log.steps()
        )));
    }
    Ok(TrainSummary {
        steps: log.steps(),
        losses: log.losses(),
        logged_losses: log.logged_losses(),
        validation: log.last_validation(),
        final_weights: final_path,
        interrupted,
        seconds: started.elapsed().as_secs_f64(),
        resumed_from_step: first_step,
    })
}

/// Turns Ctrl-C, the dashboard's stop and a non-finite loss into a graceful stop of the run: the round in
/// progress ends after its current step, is validated and checkpointed, and the run ends.
struct StopWatch {
    done: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

static CTRL_C: std::sync::OnceLock<Arc<std::sync::atomic::AtomicBool>> = std::sync::OnceLock::new();

impl StopWatch {
    fn start(cursor: StepCursor, dashboard: Interrupter, log: Arc<RunLog>) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        // One signal handler per process; it raises a flag that every run's watcher reads.
        let ctrl_c = CTRL_C
            .get_or_init(|| {
                let flag = Arc::new(AtomicBool::new(false));
                let raised = flag.clone();
                let _ = ctrlc::set_handler(move || raised.store(true, Ordering::SeqCst));
                flag
            })
            .clone();
        ctrl_c.store(false, Ordering::SeqCst);
        let done = Arc::new(AtomicBool::new(false));
        let finished = done.clone();
        let thread = std::thread::spawn(move || {
            while !finished.load(Ordering::SeqCst) {
                let diverged = log.diverged_at().is_some();
                if ctrl_c.load(Ordering::SeqCst) || dashboard.should_stop() || diverged {
                    cursor.request_stop();
                    return;
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        });
        Self {
            done,
            thread: Some(thread),
        }
    }

    fn finish(mut self) {
        self.done.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Redraws `RUN/curves.png` after each validation; a failure is reported, never fatal.
fn curves_hook(out: &Path, recipe: &Recipe) -> impl Fn(&Path) + Send + Sync + 'static {
    let run = out.to_path_buf();
    let title = format!(
        "{} training: {}",
        match recipe.network {
            Network::Temporal => "Θ (temporal fusion)",
            Network::Spatial => "Φ (spatial fusion)",
        },
        run.display()
    );
    let space = if recipe.inverse_depth {
        "inverse depth, 1/m"
    } else {
        "depth, m"
    };
    move |_| {
        if let Err(error) = tcod_pictures::curves::write_curves(&run, &title, space) {
            eprintln!("warning: could not draw the training curves: {error}");
        }
    }
}
