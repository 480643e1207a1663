//! The speed of Θ's training samples, for `tcod bench samples`: samples per second through the
//! parallel loader as training consumes them, and where one sample's time goes (loading,
//! back-projection, the splat, augmentation), timed one at a time on the calling thread.

use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::loader::{theta_loader, LoaderOptions};
use crate::samples::{SampleError, SampleGenerator, SampleTimings};

/// What [`bench_samples`] measured.
#[derive(Clone, Debug)]
pub struct SamplesBench {
    /// Samples drawn through the loader.
    pub drawn: usize,
    /// Wall time of drawing them.
    pub elapsed: Duration,
    /// Samples one at a time on one thread, for the split.
    pub profiled: usize,
    /// Their times added up.
    pub split: SampleTimings,
}

impl SamplesBench {
    /// Samples per second through the loader.
    pub fn per_second(&self) -> f64 {
        self.drawn as f64 / self.elapsed.as_secs_f64()
    }

    /// Mean milliseconds per profiled sample of one part of [`SamplesBench::split`].
    pub fn mean_ms(&self, part: Duration) -> f64 {
        part.as_secs_f64() * 1e3 / self.profiled as f64
    }
}

/// Draws at least `samples` samples of `generator` through a loader with `workers` workers
/// (batch 1, inverse depth, as training does), then times up to 24 samples one at a time.
pub fn bench_samples(
    generator: &Arc<SampleGenerator>,
    samples: usize,
    workers: usize,
) -> Result<SamplesBench, SampleError> {
    let options = LoaderOptions {
        batch_size: 1,
        workers,
        shuffle: Some(0),
        inverse_depth: true,
        device: tcod_nets::default_device(),
    };
    let started = Instant::now();
    let mut drawn = 0usize;
    let mut epoch = 0u64;
    while drawn < samples {
        let loader = theta_loader(generator.clone(), epoch, &options);
        for batch in loader.iter() {
            let batch = batch.map_err(|e| SampleError::Loader(e.to_string()))?;
            drawn += batch.depth.dims()[0];
            if drawn >= samples {
                break;
            }
        }
        epoch += 1;
    }
    let elapsed = started.elapsed();
    let profiled = generator.len().min(24);
    let mut split = SampleTimings::default();
    for index in 0..profiled {
        let (_, t) = generator.theta_sample_timed(1000, index)?;
        split.load += t.load;
        split.backproject += t.backproject;
        split.splat += t.splat;
        split.augment += t.augment;
    }
    Ok(SamplesBench {
        drawn,
        elapsed,
        profiled,
        split,
    })
}
