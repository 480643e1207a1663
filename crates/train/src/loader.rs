//! The samples as burn datasets and batches, for `burn::data`'s multi-worker
//! `DataLoaderBuilder` (workers make samples ahead of the training step, so the networks do not
//! wait on the splat).
//!
//! A dataset is one epoch of a [`SampleGenerator`]: what is random about item `i` depends on
//! `(seed, epoch, i)` only, whichever worker makes it. Errors (an unreadable file) come out of
//! the loader's iterator as `Err`, naming the file, instead of panicking a worker.

use std::sync::Arc;

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataloader::{DataLoader, DataLoaderBuilder};
use burn::data::dataset::{Dataset, DatasetError};
use burn::tensor::{Device, Tensor, TensorData};
use tcod_fusion::TemporalFusion;
use tcod_geometry::{DepthMap, Image};
use tcod_nets::input::inverse_depth;

use crate::samples::phi::{phi_sample, PhiInput, PhiSample};
use crate::samples::{SampleGenerator, ThetaSample};

/// One epoch of Θ samples.
pub struct ThetaDataset {
    generator: Arc<SampleGenerator>,
    epoch: u64,
}

impl ThetaDataset {
    pub fn new(generator: Arc<SampleGenerator>, epoch: u64) -> Self {
        Self { generator, epoch }
    }
}

impl Dataset<ThetaSample> for ThetaDataset {
    fn get(&self, index: usize) -> Result<ThetaSample, DatasetError> {
        self.generator
            .theta_sample(self.epoch, index)
            .map_err(DatasetError::new)
    }

    fn len(&self) -> usize {
        self.generator.len()
    }
}

/// Θ as the Φ dataset's workers call it.
pub type SharedTemporal = Arc<dyn TemporalFusion + Send + Sync>;

/// One epoch of Φ samples: Θ samples turned into `(d, c, g)` by a frozen Θ (or `d_t`).
pub struct PhiDataset {
    generator: Arc<SampleGenerator>,
    epoch: u64,
    input: PhiInput,
    theta: Option<SharedTemporal>,
    inverse_depth: bool,
}

impl PhiDataset {
    pub fn new(
        generator: Arc<SampleGenerator>,
        epoch: u64,
        input: PhiInput,
        theta: Option<SharedTemporal>,
        inverse_depth: bool,
    ) -> Self {
        Self {
            generator,
            epoch,
            input,
            theta,
            inverse_depth,
        }
    }
}

impl Dataset<PhiSample> for PhiDataset {
    fn get(&self, index: usize) -> Result<PhiSample, DatasetError> {
        let sample = self
            .generator
            .theta_sample(self.epoch, index)
            .map_err(DatasetError::new)?;
        let theta = self.theta.as_deref().map(|t| t as &dyn TemporalFusion);
        phi_sample(sample, self.input, theta, self.inverse_depth).map_err(DatasetError::new)
    }

    fn len(&self) -> usize {
        self.generator.len()
    }
}

/// A batch of Θ samples, `[B, C, H, W]`; depths as the networks see them (inverse depth when
/// the recipe trains in inverse depth, else metres), `mask` 1 where `g` is valid.
#[derive(Clone, Debug)]
pub struct ThetaBatch {
    pub depth: Tensor<4>,
    pub rgb: Tensor<4>,
    pub prior_depth: Tensor<4>,
    pub prior_rgb: Tensor<4>,
    pub gt: Tensor<4>,
    pub mask: Tensor<4>,
}

/// A batch of Φ samples.
#[derive(Clone, Debug)]
pub struct PhiBatch {
    pub depth: Tensor<4>,
    pub rgb: Tensor<4>,
    pub gt: Tensor<4>,
    pub mask: Tensor<4>,
}

/// Stacks samples into tensors. All samples of a batch must have one size (a recipe's crop).
#[derive(Clone, Copy, Debug)]
pub struct SampleBatcher {
    /// Convert depths to inverse depth (docs/method.md §3: the paper trains there).
    pub inverse_depth: bool,
}

impl SampleBatcher {
    /// A depth map as the networks see it, written into `out`.
    fn write_depth(&self, depth: &DepthMap, out: &mut [f32]) {
        for (o, &d) in out.iter_mut().zip(depth.data()) {
            *o = if self.inverse_depth {
                inverse_depth(d)
            } else if tcod_geometry::is_valid_depth(d) {
                d
            } else {
                0.0
            };
        }
    }
}

/// A `[B, C, H, W]` tensor whose sample `b` is written by `fill(item b, its C·H·W values)`:
/// straight into the tensor's buffer (intermediate per-sample vectors made the batcher cost
/// half as much as making the sample).
fn stack<S>(
    items: &[S],
    channels: usize,
    height: usize,
    width: usize,
    device: &Device,
    fill: impl Fn(&S, &mut [f32]),
) -> Tensor<4> {
    let plane = channels * height * width;
    let mut data = vec![0.0f32; items.len() * plane];
    for (item, out) in items.iter().zip(data.chunks_exact_mut(plane)) {
        fill(item, out);
    }
    Tensor::from_data(
        TensorData::new(data, [items.len(), channels, height, width]),
        device,
    )
}

/// Interleaved RGB to planar, into `out`.
fn write_colour(rgb: &Image<f32>, out: &mut [f32]) {
    let pixels = rgb.pixel_count();
    let (r, rest) = out.split_at_mut(pixels);
    let (g, b) = rest.split_at_mut(pixels);
    for (i, px) in rgb.data().chunks_exact(3).enumerate() {
        r[i] = px[0];
        g[i] = px[1];
        b[i] = px[2];
    }
}

fn write_mask(valid: &Image<u8>, out: &mut [f32]) {
    for (o, &v) in out.iter_mut().zip(valid.data()) {
        *o = f32::from(v.min(1));
    }
}

impl Batcher<ThetaSample, ThetaBatch> for SampleBatcher {
    fn batch(&self, items: Vec<ThetaSample>, device: &Device) -> ThetaBatch {
        let (width, height) = items[0].gt.size();
        let map = |channels, fill: &dyn Fn(&ThetaSample, &mut [f32])| {
            stack(&items, channels, height, width, device, fill)
        };
        ThetaBatch {
            depth: map(1, &|s, out| self.write_depth(&s.depth, out)),
            rgb: map(3, &|s, out| write_colour(&s.rgb, out)),
            prior_depth: map(1, &|s, out| self.write_depth(&s.prior_depth, out)),
            prior_rgb: map(3, &|s, out| write_colour(&s.prior_rgb, out)),
            gt: map(1, &|s, out| self.write_depth(&s.gt, out)),
            mask: map(1, &|s, out| write_mask(&s.valid, out)),
        }
    }
}

impl Batcher<PhiSample, PhiBatch> for SampleBatcher {
    fn batch(&self, items: Vec<PhiSample>, device: &Device) -> PhiBatch {
        let (width, height) = items[0].gt.size();
        let map = |channels, fill: &dyn Fn(&PhiSample, &mut [f32])| {
            stack(&items, channels, height, width, device, fill)
        };
        PhiBatch {
            depth: map(1, &|s, out| self.write_depth(&s.depth, out)),
            rgb: map(3, &|s, out| write_colour(&s.rgb, out)),
            gt: map(1, &|s, out| self.write_depth(&s.gt, out)),
            mask: map(1, &|s, out| write_mask(&s.valid, out)),
        }
    }
}

/// How the loader runs.
#[derive(Clone, Debug)]
pub struct LoaderOptions {
    pub batch_size: usize,
    /// Worker threads making samples ahead (0: samples are made on the calling thread).
    pub workers: usize,
    /// Shuffle the order of the items with this seed (`None`: in order).
    pub shuffle: Option<u64>,
    pub inverse_depth: bool,
    pub device: Device,
}

/// The Θ loader of one epoch.
pub fn theta_loader(
    generator: Arc<SampleGenerator>,
    epoch: u64,
    options: &LoaderOptions,
) -> Arc<dyn DataLoader<ThetaBatch>> {
    builder(options).build(ThetaDataset::new(generator, epoch))
}

/// The Φ loader of one epoch.
pub fn phi_loader(dataset: PhiDataset, options: &LoaderOptions) -> Arc<dyn DataLoader<PhiBatch>> {
    builder(options).build(dataset)
}

fn builder<I, O>(options: &LoaderOptions) -> DataLoaderBuilder<I, O>
where
    I: Send + Sync + Clone + std::fmt::Debug + 'static,
    O: Send + Clone + std::fmt::Debug + 'static,
    SampleBatcher: Batcher<I, O>,
{
    let inner = SampleBatcher {
        inverse_depth: options.inverse_depth,
    };
    let mut builder = DataLoaderBuilder::new(inner)
        .batch_size(options.batch_size.max(1))
        .set_device(options.device.clone());
    if options.workers > 0 {
        builder = builder.num_workers(options.workers);
    }
    if let Some(seed) = options.shuffle {
        builder = builder.shuffle(seed);
    }
    builder
}
