//! The loop on burn-train that both networks' runs share: the round loaders, the atomic
//! checkpointers (sealed, see [`super::seal`]), the dashboard or plain progress lines, resuming
//! from a round, and the multi-device strategy.

use std::path::Path;
use std::sync::Arc;

use burn::data::dataloader::DataLoader;
use burn::tensor::Device;
use burn::train::checkpoint::KeepLastNCheckpoints;
use burn::train::metric::{Adaptor, LossInput, LossMetric};
use burn::train::renderer::default_renderer;
use burn::train::{ExecutionStrategy, Interrupter, Learner, MultiDeviceOptim, SupervisedTraining};

use super::checkpoint::{AtomicCheckpointer, RoundSealer};
use super::schedule::{PositionedDataset, RoundLoader, StepCursor};
use super::{io, TrainError};
use crate::loader::SampleBatcher;
use crate::recipe::Recipe;

/// The trained module and whether the run was stopped before its end.
type Trained<M> = (M, bool);

/// What both networks' runs share once the run folder is set up.
pub(super) struct RunContext<'a> {
    pub(super) recipe: &'a Recipe,
    pub(super) out: &'a Path,
    /// burn-train epochs in all (done and to do).
    pub(super) rounds: usize,
    pub(super) last_round: Option<usize>,
    pub(super) per_round: usize,
    pub(super) total_steps: usize,
    pub(super) valid_batches: usize,
    pub(super) batcher: SampleBatcher,
    pub(super) interrupter: &'a Interrupter,
    pub(super) cursor: &'a StepCursor,
    pub(super) dashboard: &'a Interrupter,
    pub(super) devices: &'a [Device],
    pub(super) train_device: &'a Device,
    pub(super) device: &'a Device,
    /// Seals each round's checkpoint once its three records are written.
    pub(super) sealer: &'a Arc<RoundSealer>,
}

impl RunContext<'_> {
    /// Runs burn-train on `model` with the training samples behind the run's schedule and a
    /// fixed validation set.
    pub(super) fn launch<M, I, O>(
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
        let checkpointer = |part: &'static str| {
            AtomicCheckpointer::new(self.sealer, part).map_err(io(&checkpoints))
        };
        let learner = Learner::new(model, recipe.adam().init(), recipe.learning_rate);
        let train_loader: Arc<dyn DataLoader<O>> = Arc::new(train_loader);
        let valid_loader: Arc<dyn DataLoader<O>> = Arc::new(valid_loader);
        let mut training = SupervisedTraining::new(self.out, train_loader, valid_loader)
            .metric_train_numeric(LossMetric::new())
            .metric_valid_numeric(LossMetric::new())
            .renderer(renderer(self.dashboard, self.last_round))
            .with_custom_checkpointers(
                checkpointer("model")?,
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
        Box::new(crate::run::progress::PlainProgress::new(
            std::time::Duration::from_secs(10),
        ))
    }
}
