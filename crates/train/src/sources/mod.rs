//! The training and validation sources a recipe's `[data]` section names: native folders,
//! synthetic scenes and the data sets of `[[data.sources]]`.
//!
//! - [`config`]: the `[data]` section itself.
//! - [`sequence`]: one sequence as a source of training frames (native folder, synthetic scene),
//!   and the frame cache.
//! - [`dataset`]: the data sets of `[[data.sources]]` in their published layouts.

pub mod config;
pub mod dataset;
pub mod sequence;

use std::path::PathBuf;
use std::sync::Arc;

use tcod_data::synth::estimator::Estimator;
use tcod_data::synth::generate::{Preset, SynthOptions};
use tcod_data::synth::render::RenderSettings;

use crate::samples::SampleError;
use config::{DataConfig, SyntheticData};
use dataset::open_dataset_sources;
use sequence::{expand_sequence_paths, FrameCache, NativeSource, SequenceSource, SyntheticSource};

/// Training sources and the held-out validation sources (whole sequences).
pub struct Sources {
    pub training: Vec<Arc<dyn SequenceSource>>,
    pub validation: Vec<Arc<dyn SequenceSource>>,
}

/// Opens every source of `data`; a missing folder or a pattern that matches nothing is an error
/// naming it, before any sample is made. A folder listed both for training and validation is
/// refused: validation must never see frames it trained on.
pub fn open_sources(data: &DataConfig) -> Result<Sources, SampleError> {
    let training_paths = expand_sequence_paths(&data.sequences)?;
    let validation_paths = expand_sequence_paths(&data.validation_sequences)?;
    if let Some(shared) = training_paths
        .iter()
        .find(|p| validation_paths.iter().any(|v| same_folder(v, p)))
    {
        return Err(SampleError::Config(format!(
            "{} is both a training and a validation sequence",
            shared.display()
        )));
    }
    // One frame cache for all the run's sequences: `cache_frames` is a memory budget.
    let cache = FrameCache::new(data.cache_frames);
    let open = |paths: Vec<PathBuf>| -> Result<Vec<Arc<dyn SequenceSource>>, SampleError> {
        paths
            .iter()
            .map(|p| {
                NativeSource::open(p, cache.clone()).map(|s| Arc::new(s) as Arc<dyn SequenceSource>)
            })
            .collect()
    };
    let mut sources = Sources {
        training: open(training_paths)?,
        validation: open(validation_paths)?,
    };
    if let Some(synthetic) = &data.synthetic {
        let (training, validation) = synthetic_sources(synthetic, &cache)?;
        sources.training.extend(training);
        sources.validation.extend(validation);
    }
    for config in &data.sources {
        let opened = open_dataset_sources(config, &cache)?;
        if config.validation {
            sources.validation.extend(opened);
        } else {
            sources.training.extend(opened);
        }
    }
    Ok(sources)
}

fn same_folder(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

type SourceList = Vec<Arc<dyn SequenceSource>>;

/// The synthetic scenes: the first `sequences` train, the next `validation_sequences` validate
/// (different scenes of the same seed space).
pub fn synthetic_sources(
    synthetic: &SyntheticData,
    cache: &Arc<FrameCache>,
) -> Result<(SourceList, SourceList), SampleError> {
    synthetic.validate().map_err(SampleError::Config)?;
    let preset = Preset::from_name(&synthetic.preset).expect("validated");
    let options = SynthOptions {
        sequences: synthetic.sequences + synthetic.validation_sequences,
        frames: synthetic.frames,
        width: synthetic.width,
        height: synthetic.height,
        seed: synthetic.seed,
        estimator: Estimator::preset(&synthetic.estimator).expect("validated"),
        render: RenderSettings::default(),
        ..SynthOptions::from_preset(preset)
    };
    let mut all = SyntheticSource::all(&options, cache)
        .into_iter()
        .map(|s| Arc::new(s) as Arc<dyn SequenceSource>);
    let training = all.by_ref().take(synthetic.sequences).collect();
    let validation = all.collect();
    Ok((training, validation))
}
