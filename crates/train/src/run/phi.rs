//! Φ's run: the network (new, or `--init` weights), its aleatoric loss, and Φ samples made
//! from Θ samples — on `d_f` through the trained Θ of `--temporal`, or on `d_t`.

use std::path::PathBuf;
use std::sync::Arc;

use tcod_fusion::TemporalFusion;
use tcod_nets::{FusionNetWeights, SpatialFusionNet, TemporalFusionNet};

use super::folder::{finish, resolve_weights};
use super::launch::RunContext;
use super::log::RunLog;
use super::schedule::{EpochDataset, Fixed, SampleSchedule, Scheduled};
use super::steps::PhiLearner;
use super::TrainError;
use crate::recipe::Network;
use crate::samples::phi::phi_sample;
use crate::samples::{PhiSample, SampleGenerator};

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

/// Trains Φ; the final weights' path (none when stopped early) and whether it was stopped.
pub(super) fn train_phi(
    context: &RunContext,
    init: &Option<PathBuf>,
    temporal: &Option<PathBuf>,
    training: &Arc<SampleGenerator>,
    validation: &Option<Arc<SampleGenerator>>,
    schedule: SampleSchedule,
    log: &Arc<RunLog>,
) -> Result<(Option<PathBuf>, bool), TrainError> {
    let theta: Option<Arc<dyn TemporalFusion + Send + Sync>> = match context.recipe.data.phi_input {
        crate::samples::PhiInput::Depth => None,
        crate::samples::PhiInput::Fused => {
            let path = temporal.as_ref().ok_or_else(|| {
                TrainError::Setup(
                    "training Φ on d_f needs the trained Θ: pass --temporal RUN_OR_FILE \
                         (or set data.phi_input = \"depth\")"
                        .into(),
                )
            })?;
            let net =
                TemporalFusionNet::load(resolve_weights(path, Network::Temporal)?, context.device)?;
            Some(Arc::new(net))
        }
    };
    let net = match &init {
        Some(path) => SpatialFusionNet::load(
            resolve_weights(path, Network::Spatial)?,
            context.train_device,
        )?,
        None => SpatialFusionNet::new(
            SpatialFusionNet::default_trained_norm(),
            context.train_device,
        ),
    };
    let model = PhiLearner {
        net,
        lambda_s: context.recipe.spatial_loss.lambda_s,
        loss_from_inverse: context.recipe.inverse_depth
            && context.recipe.spatial_loss.space == crate::recipe::SpatialLossSpace::Depth,
        log: Some(log.clone()),
    };
    let phi_source = |generator: Arc<SampleGenerator>| PhiSource {
        generator,
        input: context.recipe.data.phi_input,
        theta: theta.clone(),
        inverse_depth: context.recipe.inverse_depth,
    };
    let validation_samples = crate::loader::PhiDataset::new(
        validation.clone().unwrap_or_else(|| training.clone()),
        0,
        context.recipe.data.phi_input,
        theta.clone(),
        context.recipe.inverse_depth,
    );
    let trained = context.launch(
        model,
        Scheduled {
            schedule,
            dataset: phi_source(training.clone()),
        },
        Fixed(validation_samples),
    )?;
    finish(&trained.0.net, trained.1, context.out, Network::Spatial)
}
