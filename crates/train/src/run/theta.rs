//! Θ's run: the network (new, or `--init` weights), its learner with the recipe's loss
//! weights and the VGG features when the perceptual term is on, and Θ samples behind the run's
//! schedule.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tcod_nets::{FusionNetWeights, NormKind, TemporalFusionNet, Vgg16Features};

use super::folder::{finish, resolve_weights};
use super::launch::RunContext;
use super::log::RunLog;
use super::schedule::{EpochDataset, Fixed, SampleSchedule, Scheduled};
use super::steps::ThetaLearner;
use super::TrainError;
use crate::recipe::Network;
use crate::samples::{SampleGenerator, ThetaSample};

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

/// Trains Θ; the final weights' path (none when stopped early) and whether it was stopped.
pub(super) fn train_theta(
    context: &RunContext,
    init: &Option<PathBuf>,
    vgg_path: Option<&Path>,
    training: &Arc<SampleGenerator>,
    validation: &Option<Arc<SampleGenerator>>,
    schedule: SampleSchedule,
    log: &Arc<RunLog>,
) -> Result<(Option<PathBuf>, bool), TrainError> {
    let vgg = vgg_path
        .map(|p| Vgg16Features::load(p, context.train_device).map(Arc::new))
        .transpose()?;
    let net = match &init {
        Some(path) => TemporalFusionNet::load(
            resolve_weights(path, Network::Temporal)?,
            context.train_device,
        )?,
        None => TemporalFusionNet::new(NormKind::Layer, context.train_device),
    };
    let model = ThetaLearner {
        net,
        weights: context.recipe.temporal_loss.clone(),
        vgg,
        log: Some(log.clone()),
    };
    let validation_samples =
        crate::loader::ThetaDataset::new(validation.clone().unwrap_or_else(|| training.clone()), 0);
    let trained = context.launch(
        model,
        Scheduled {
            schedule,
            dataset: ThetaSource(training.clone()),
        },
        Fixed(validation_samples),
    )?;
    finish(&trained.0.net, trained.1, context.out, Network::Temporal)
}
