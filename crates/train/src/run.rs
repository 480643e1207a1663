//! One training run of Θ or Φ on burn-train, in a run folder:
//!
//! ```text
//! RUN/config.toml      the resolved recipe, every default written out
//! RUN/checkpoints/     model, optimiser and scheduler records of the last rounds (atomic writes)
//! RUN/log.jsonl        one line per step and per validation (see `run_log`)
//! RUN/final/           temporal.safetensors or spatial.safetensors: release key names, the
//!                      paper's α convention in the metadata
//! ```
//!
//! burn-train runs the loop (`SupervisedTraining` with its single-device strategy, the loss
//! metric, its dashboard or plain progress lines, checkpoints through [`AtomicCheckpointer`]);
//! its "epoch" is a round of `checkpoint_every` steps (see [`crate::schedule`]). `--resume`
//! continues from the last complete round and reproduces the uninterrupted run's batches.
//! Ctrl-C stops after the current step; the run resumes from its last round's checkpoint.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use burn::data::dataloader::DataLoader;
use burn::tensor::Device;
use burn::train::checkpoint::KeepLastNCheckpoints;
use burn::train::metric::{Adaptor, LossInput, LossMetric};
use burn::train::renderer::default_renderer;
use burn::train::{ExecutionStrategy, Interrupter, Learner, MultiDeviceOptim, SupervisedTraining};
use tcod_fusion::TemporalFusion;
use tcod_nets::FusionNetWeights;
use tcod_nets::{NormKind, SafetensorsOptions, SpatialFusionNet, TemporalFusionNet, Vgg16Features};

use tcod_data::formats::StagedFile;

use crate::checkpoint::{complete_rounds, steps_of_round, AtomicCheckpointer};
use crate::loader::SampleBatcher;
use crate::recipe::{Network, Recipe};
use crate::run_log::RunLog;
use crate::samples::phi::phi_sample;
use crate::samples::sources::open_sources;
use crate::samples::{PhiSample, SampleGenerator, ThetaSample};
use crate::schedule::{
    EpochDataset, Fixed, PositionedDataset, RoundLoader, SampleSchedule, Scheduled, StepCursor,
};
use crate::steps::{PhiLearner, ThetaLearner};

/// The file of the trained weights in `RUN/final/`.
pub fn final_weights(run: &Path, network: Network) -> PathBuf {
    run.join("final").join(match network {
        Network::Temporal => "temporal.safetensors",
        Network::Spatial => "spatial.safetensors",
    })
}

/// A weights file, or a run folder standing for its final weights.
pub fn resolve_weights(path: &Path, network: Network) -> Result<PathBuf, TrainError> {
    if path.is_dir() {
        let weights = final_weights(path, network);
        if !weights.is_file() {
            return Err(TrainError::Setup(format!(
                "{} is a folder without {}: not a finished run of this network",
                path.display(),
                weights.strip_prefix(path).unwrap_or(&weights).display()
            )));
        }
        return Ok(weights);
    }
    if !path.is_file() {
        return Err(TrainError::Setup(format!(
            "{}: no such file",
            path.display()
        )));
    }
    Ok(path.to_owned())
}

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

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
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
    pub resume: bool,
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
    let total = recipe
        .steps
        .unwrap_or_else(|| (recipe.epochs * samples).div_ceil(recipe.batch_size).max(1));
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
        device,
        devices,
        temporal,
    } = request;
    let shards = devices.len().max(1);
    recipe.validate().map_err(TrainError::Setup)?;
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

    // The run folder: a config that differs from this recipe is refused by key.
    let checkpoints = out.join("checkpoints");
    std::fs::create_dir_all(&checkpoints).map_err(io(&checkpoints))?;
    let config_path = out.join("config.toml");
    let resolved = recipe.to_toml();
    let done_rounds = complete_rounds(&checkpoints);
    if config_path.is_file() {
        let existing = std::fs::read_to_string(&config_path).map_err(io(&config_path))?;
        let differing = differing_keys(&existing, &resolved);
        if !differing.is_empty() {
            return Err(TrainError::Setup(format!(
                "{} was made by a different recipe (differing keys: {}); use another --out",
                out.display(),
                differing.join(", ")
            )));
        }
    }
    if !done_rounds.is_empty() && !resume {
        return Err(TrainError::Setup(format!(
            "{} already holds checkpoints: pass --resume to continue it, or choose another --out",
            out.display()
        )));
    }
    tcod_data::formats::write_staged(&config_path, resolved.as_bytes())
        .map_err(|e| TrainError::Setup(e.to_string()))?;
    let last_round = if resume {
        done_rounds.last().copied()
    } else {
        None
    };
    let first_step = last_round
        .and_then(|r| steps_of_round(&checkpoints, r))
        .unwrap_or(0);
    if first_step >= total_steps && final_weights(&out, recipe.network).is_file() {
        return Err(TrainError::Setup(format!(
            "{} is finished ({total_steps} steps); its weights are in {}",
            out.display(),
            final_weights(&out, recipe.network).display()
        )));
    }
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
    let cursor = StepCursor::resuming(last_round.unwrap_or(0), first_step, interrupter.clone());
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
    };
    let result = match recipe.network {
        Network::Temporal => {
            let vgg = vgg_path
                .map(|p| Vgg16Features::load(p, &train_device).map(Arc::new))
                .transpose()?;
            let net = match &init {
                Some(path) => TemporalFusionNet::load(
                    resolve_weights(path, Network::Temporal)?,
                    &train_device,
                )?,
                None => TemporalFusionNet::new(NormKind::Layer, &train_device),
            };
            let model = ThetaLearner {
                net,
                weights: recipe.temporal_loss.clone(),
                vgg,
                log: Some(log.clone()),
            };
            let validation_samples = crate::loader::ThetaDataset::new(
                validation.clone().unwrap_or_else(|| training.clone()),
                0,
            );
            let trained = context.launch(
                model,
                Scheduled {
                    schedule,
                    dataset: ThetaSource(training.clone()),
                },
                Fixed(validation_samples),
            )?;
            finish(&trained.0.net, trained.1, &out, Network::Temporal)
        }
        Network::Spatial => {
            let theta: Option<Arc<dyn TemporalFusion + Send + Sync>> = match recipe.data.phi_input {
                crate::samples::PhiInput::Depth => None,
                crate::samples::PhiInput::Fused => {
                    let path = temporal.as_ref().ok_or_else(|| {
                        TrainError::Setup(
                            "training Φ on d_f needs the trained Θ: pass --temporal RUN_OR_FILE \
                             (or set data.phi_input = \"depth\")"
                                .into(),
                        )
                    })?;
                    let net = TemporalFusionNet::load(
                        resolve_weights(path, Network::Temporal)?,
                        &device,
                    )?;
                    Some(Arc::new(net))
                }
            };
            let net = match &init {
                Some(path) => {
                    SpatialFusionNet::load(resolve_weights(path, Network::Spatial)?, &train_device)?
                }
                None => {
                    SpatialFusionNet::new(SpatialFusionNet::default_trained_norm(), &train_device)
                }
            };
            let model = PhiLearner {
                net,
                lambda_s: recipe.spatial_loss.lambda_s,
                log: Some(log.clone()),
            };
            let phi_source = |generator: Arc<SampleGenerator>| PhiSource {
                generator,
                input: recipe.data.phi_input,
                theta: theta.clone(),
                inverse_depth: recipe.inverse_depth,
            };
            let validation_samples = crate::loader::PhiDataset::new(
                validation.clone().unwrap_or_else(|| training.clone()),
                0,
                recipe.data.phi_input,
                theta.clone(),
                recipe.inverse_depth,
            );
            let trained = context.launch(
                model,
                Scheduled {
                    schedule,
                    dataset: phi_source(training.clone()),
                },
                Fixed(validation_samples),
            )?;
            finish(&trained.0.net, trained.1, &out, Network::Spatial)
        }
    };
    stop_watch.finish();
    log.finish();
    let (final_path, interrupted) = result?;
    if let Some(step) = log.diverged_at() {
        return Err(TrainError::Failed(format!(
            "the loss is not finite at step {step} (diverged: lower learning_rate); the run \
             stopped with a checkpoint of the steps before, and no final weights were written"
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

/// Θ samples as a schedule addresses them.
struct ThetaSource(Arc<SampleGenerator>);

impl EpochDataset<ThetaSample> for ThetaSource {
    fn sample(
        &self,
        epoch: u64,
        index: usize,
    ) -> Result<ThetaSample, burn::data::dataset::DatasetError> {
        self.0
            .theta_sample(epoch, index)
            .map_err(burn::data::dataset::DatasetError::new)
    }
}

/// Φ samples as a schedule addresses them.
struct PhiSource {
    generator: Arc<SampleGenerator>,
    input: crate::samples::PhiInput,
    theta: Option<Arc<dyn TemporalFusion + Send + Sync>>,
    inverse_depth: bool,
}

impl EpochDataset<PhiSample> for PhiSource {
    fn sample(
        &self,
        epoch: u64,
        index: usize,
    ) -> Result<PhiSample, burn::data::dataset::DatasetError> {
        let sample = self
            .generator
            .theta_sample(epoch, index)
            .map_err(burn::data::dataset::DatasetError::new)?;
        let theta = self.theta.as_deref().map(|t| t as &dyn TemporalFusion);
        phi_sample(sample, self.input, theta, self.inverse_depth)
            .map_err(burn::data::dataset::DatasetError::new)
    }
}

/// The trained module and whether the run was stopped before its end.
type Trained<M> = (M, bool);

/// What both networks' runs share once the run folder is set up.
struct RunContext<'a> {
    recipe: &'a Recipe,
    out: &'a Path,
    /// burn-train epochs in all (done and to do).
    rounds: usize,
    last_round: Option<usize>,
    per_round: usize,
    total_steps: usize,
    valid_batches: usize,
    batcher: SampleBatcher,
    interrupter: &'a Interrupter,
    cursor: &'a StepCursor,
    dashboard: &'a Interrupter,
    devices: &'a [Device],
    train_device: &'a Device,
    device: &'a Device,
}

impl RunContext<'_> {
    /// Runs burn-train on `model` with the training samples behind the run's schedule and a
    /// fixed validation set.
    fn launch<M, I, O>(
        &self,
        model: M,
        training: impl PositionedDataset<I> + 'static,
        validation: impl PositionedDataset<I> + 'static,
    ) -> Result<Trained<M>, TrainError>
    where
        M: burn::train::LearnerModel,
        M: burn::train::TrainStep<Input = O> + burn::train::InferenceStep<Input = O>,
        <M as burn::train::TrainStep>::Output: Adaptor<LossInput>,
        <M as burn::train::InferenceStep>::Output: Adaptor<LossInput>,
        I: Send + 'static,
        O: Send + 'static,
        SampleBatcher: burn::data::dataloader::batcher::Batcher<I, O>,
    {
        let recipe = self.recipe;
        let batch = recipe.batch_size;
        let train_loader = RoundLoader::training(
            Arc::new(training),
            Arc::new(self.batcher),
            batch,
            self.per_round,
            self.total_steps,
            self.cursor.clone(),
            self.train_device.clone(),
        )
        .with_devices(self.devices.len().max(1));
        let valid_loader = RoundLoader::fixed(
            Arc::new(validation),
            Arc::new(self.batcher),
            batch,
            self.valid_batches,
            self.device.clone(),
        );
        let checkpoints = self.out.join("checkpoints");
        let checkpointer =
            |name: &str| AtomicCheckpointer::new(&checkpoints, name).map_err(io(&checkpoints));
        let learner = Learner::new(model, recipe.adam().init(), recipe.learning_rate);
        let train_loader: Arc<dyn DataLoader<O>> = Arc::new(train_loader);
        let valid_loader: Arc<dyn DataLoader<O>> = Arc::new(valid_loader);
        let mut training = SupervisedTraining::new(self.out, train_loader, valid_loader)
            .metric_train_numeric(LossMetric::new())
            .metric_valid_numeric(LossMetric::new())
            .renderer(renderer(self.dashboard, self.last_round))
            .with_custom_checkpointers(
                checkpointer("model")?.with_steps(self.cursor.clone()),
                checkpointer("optim")?,
                checkpointer("scheduler")?,
            )
            .with_checkpointing_strategy(KeepLastNCheckpoints::new(2))
            .with_interrupter(self.interrupter.clone())
            .num_epochs(self.rounds);
        if let Some(round) = self.last_round {
            training = training.checkpoint(round);
        }
        if self.devices.len() > 1 {
            training = training.with_training_strategy(
                ExecutionStrategy::multi(self.devices.to_vec(), MultiDeviceOptim::OptimMainDevice)
                    .into(),
            );
        }
        let result = training.launch(learner);
        if let Some(error) = result.error {
            return Err(TrainError::Failed(error.to_string()));
        }
        Ok((
            result.model,
            result.interrupted.is_some() || self.cursor.stop_requested(),
        ))
    }
}

/// burn-train's dashboard in a terminal; one line per round and every 10 s otherwise (burn's
/// own plain renderer prints a debug dump at every step).
fn renderer(
    dashboard: &Interrupter,
    last_round: Option<usize>,
) -> Box<dyn burn::train::renderer::MetricsRenderer> {
    use std::io::IsTerminal;
    if std::io::stdout().is_terminal() {
        default_renderer(dashboard.clone(), last_round)
    } else {
        Box::new(crate::progress::PlainProgress::new(
            std::time::Duration::from_secs(10),
        ))
    }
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

/// Writes the final weights of a completed run.
fn finish<N: tcod_nets::weights::FusionNetWeights>(
    net: &N,
    interrupted: bool,
    out: &Path,
    network: Network,
) -> Result<(Option<PathBuf>, bool), TrainError> {
    if interrupted {
        return Ok((None, true));
    }
    let path = final_weights(out, network);
    let folder = path.parent().expect("final/ has a parent");
    std::fs::create_dir_all(folder).map_err(io(folder))?;
    // Written beside and renamed: a run killed here must not leave a truncated file that a
    // later `tcod demo` or `--init` would take for the finished weights.
    let staged = StagedFile::new(&path);
    tcod_nets::weights::save_safetensors(net, staged.path(), SafetensorsOptions::default())?;
    staged
        .commit()
        .map_err(|(file, error)| io(&file)(error))?;
    Ok((Some(path), false))
}

/// Dotted keys whose values differ between two TOML documents.
pub fn differing_keys(a: &str, b: &str) -> Vec<String> {
    fn flatten(prefix: &str, value: &toml::Value, out: &mut BTreeMap<String, String>) {
        match value {
            toml::Value::Table(table) => {
                for (key, value) in table {
                    let name = if prefix.is_empty() {
                        key.clone()
                    } else {
                        format!("{prefix}.{key}")
                    };
                    flatten(&name, value, out);
                }
            }
            other => {
                out.insert(prefix.to_owned(), other.to_string());
            }
        }
    }
    let parse = |text: &str| {
        let mut out = BTreeMap::new();
        if let Ok(value) = text.parse::<toml::Value>() {
            flatten("", &value, &mut out);
        }
        out
    };
    let (a, b) = (parse(a), parse(b));
    a.keys()
        .chain(b.keys())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect()
}
