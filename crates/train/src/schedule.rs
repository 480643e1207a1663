//! The order in which a run sees its samples, and the loader burn-train iterates.
//!
//! A run is a sequence of optimiser steps; step `s` takes the samples at positions
//! `s·B .. (s+1)·B` of the run's schedule, and position `p` is sample `perm_e[p mod N]` of data
//! epoch `e = p / N` (a permutation drawn from `(seed, e)`). burn-train's "epoch" is a *round* of
//! `steps_per_round` steps, after which it validates and checkpoints. Because a batch depends
//! only on its step number, a run resumed from the checkpoint of round `r` sees exactly the
//! batches an uninterrupted run would have seen.
//!
//! [`RoundLoader`] implements burn's `DataLoader`: each call of `iter()` (one per burn-train
//! epoch) yields the next round's batches. A background thread makes the batches ahead of the
//! training step (the samples of a batch in parallel) and hands them over in order, so the
//! networks do not wait on the splat and the order never depends on thread timing.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataloader::{DataLoader, DataLoaderIterator, Progress};
use burn::data::dataset::{Dataset, DatasetError};
use burn::tensor::Device;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Which sample of which data epoch sits at each position of a run.
#[derive(Clone, Debug)]
pub struct SampleSchedule {
    samples_per_epoch: usize,
    seed: u64,
}

impl SampleSchedule {
    pub fn new(samples_per_epoch: usize, seed: u64) -> Self {
        Self {
            samples_per_epoch: samples_per_epoch.max(1),
            seed,
        }
    }

    /// `(data epoch, sample index)` at position `p`.
    pub fn at(&self, position: usize) -> (u64, usize) {
        let epoch = (position / self.samples_per_epoch) as u64;
        let mut order: Vec<usize> = (0..self.samples_per_epoch).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            self.seed ^ epoch.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5c4e_d01e,
        ));
        (epoch, order[position % self.samples_per_epoch])
    }
}

/// Makes the item at a schedule position (a sample generator behind a schedule).
pub trait PositionedDataset<I>: Send + Sync {
    fn at_position(&self, position: usize) -> Result<I, DatasetError>;
}

/// A burn `Dataset` of `(epoch, index)`-addressed samples, read through a schedule.
pub struct Scheduled<D> {
    pub schedule: SampleSchedule,
    pub dataset: D,
}

impl<I, D> PositionedDataset<I> for Scheduled<D>
where
    D: EpochDataset<I>,
{
    fn at_position(&self, position: usize) -> Result<I, DatasetError> {
        let (epoch, index) = self.schedule.at(position);
        self.dataset.sample(epoch, index)
    }
}

/// Sample `index` of data epoch `epoch`.
pub trait EpochDataset<I>: Send + Sync {
    fn sample(&self, epoch: u64, index: usize) -> Result<I, DatasetError>;
}

/// A fixed list of items (validation): position `p` is item `p mod len`.
pub struct Fixed<D>(pub D);

impl<I, D: Dataset<I>> PositionedDataset<I> for Fixed<D> {
    fn at_position(&self, position: usize) -> Result<I, DatasetError> {
        self.0.get(position % self.0.len().max(1))
    }
}

/// burn-train's loader: round after round of `batches_per_round` batches.
pub struct RoundLoader<I, O> {
    dataset: Arc<dyn PositionedDataset<I>>,
    batcher: Arc<dyn Batcher<I, O>>,
    batch_size: usize,
    batches_per_round: usize,
    /// The round the next `iter()` yields (shared by clones for other devices).
    next_round: Arc<AtomicUsize>,
    /// `false`: every `iter()` yields round 0 again (validation).
    advance: bool,
    device: Device,
    /// Batches made ahead of the training step.
    prefetch: usize,
}

impl<I, O> RoundLoader<I, O>
where
    I: Send + 'static,
    O: Send + 'static,
{
    /// A loader whose first `iter()` yields round `first_round`.
    pub fn new(
        dataset: Arc<dyn PositionedDataset<I>>,
        batcher: Arc<dyn Batcher<I, O>>,
        batch_size: usize,
        batches_per_round: usize,
        first_round: usize,
        advance: bool,
        device: Device,
    ) -> Self {
        Self {
            dataset,
            batcher,
            batch_size: batch_size.max(1),
            batches_per_round,
            next_round: Arc::new(AtomicUsize::new(first_round)),
            advance,
            device,
            prefetch: 2,
        }
    }
}

impl<I, O> DataLoader<O> for RoundLoader<I, O>
where
    I: Send + 'static,
    O: Send + 'static,
{
    fn iter<'a>(&'a self) -> Box<dyn DataLoaderIterator<O> + 'a> {
        let round = if self.advance {
            self.next_round.fetch_add(1, Ordering::SeqCst)
        } else {
            self.next_round.load(Ordering::SeqCst)
        };
        let first_position = round * self.batches_per_round * self.batch_size;
        let (sender, receiver) = sync_channel(self.prefetch);
        let (dataset, batcher, device) = (
            self.dataset.clone(),
            self.batcher.clone(),
            self.device.clone(),
        );
        let (batch_size, batches) = (self.batch_size, self.batches_per_round);
        std::thread::spawn(move || {
            for b in 0..batches {
                let start = first_position + b * batch_size;
                let items: Result<Vec<I>, DatasetError> = (start..start + batch_size)
                    .into_par_iter()
                    .map(|p| dataset.at_position(p))
                    .collect();
                let batch = items.map(|items| batcher.batch(items, &device));
                let failed = batch.is_err();
                // The receiver is gone when the epoch was cut short: stop making batches.
                if sender.send(batch).is_err() || failed {
                    return;
                }
            }
        });
        Box::new(RoundIterator {
            receiver,
            done: 0,
            total: batches,
            batch_size,
        })
    }

    fn num_items(&self) -> usize {
        self.batches_per_round * self.batch_size
    }

    fn to_device(&self, device: &Device) -> Arc<dyn DataLoader<O>> {
        Arc::new(Self {
            dataset: self.dataset.clone(),
            batcher: self.batcher.clone(),
            batch_size: self.batch_size,
            batches_per_round: self.batches_per_round,
            next_round: self.next_round.clone(),
            advance: self.advance,
            device: device.clone(),
            prefetch: self.prefetch,
        })
    }

    fn slice(&self, start: usize, end: usize) -> Arc<dyn DataLoader<O>> {
        // burn-train slices loaders to split them between devices; a round of `end − start`
        // items is the closest thing this loader has.
        let batches = end.saturating_sub(start).div_ceil(self.batch_size).max(1);
        Arc::new(Self {
            dataset: self.dataset.clone(),
            batcher: self.batcher.clone(),
            batch_size: self.batch_size,
            batches_per_round: batches,
            next_round: self.next_round.clone(),
            advance: self.advance,
            device: self.device.clone(),
            prefetch: self.prefetch,
        })
    }
}

struct RoundIterator<O> {
    receiver: Receiver<Result<O, DatasetError>>,
    done: usize,
    total: usize,
    batch_size: usize,
}

impl<O> Iterator for RoundIterator<O> {
    type Item = Result<O, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done == self.total {
            return None;
        }
        let batch = self.receiver.recv().ok()?;
        self.done += 1;
        Some(batch)
    }
}

impl<O> DataLoaderIterator<O> for RoundIterator<O> {
    fn progress(&self) -> Progress {
        Progress {
            items_processed: self.done * self.batch_size,
            items_total: self.total * self.batch_size,
            unit: Some("samples".into()),
        }
    }
}
