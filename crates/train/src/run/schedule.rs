//! The order in which a run sees its samples, and the loader burn-train iterates.
//!
//! A run is a sequence of optimiser steps; step `s` takes the samples at positions
//! `s·B .. (s+1)·B` of the run's schedule, and position `p` is sample `perm_e[p mod N]` of data
//! epoch `e = p / N` (a permutation drawn from `(seed, e)`). burn-train's "epoch" is a *round* of
//! up to `steps_per_round` steps, after which it validates and checkpoints (with the number of
//! steps done, see [`crate::run::checkpoint`]). Because a batch depends only on its step number, a
//! run resumed from any checkpoint sees exactly the batches an uninterrupted run would have
//! seen.
//!
//! [`RoundLoader`] implements burn's `DataLoader`: each call of `iter()` (one per burn-train
//! epoch) yields the next round's batches, from a [`StepCursor`] of the steps done. A background thread makes the batches ahead of the
//! training step (the samples of a batch in parallel) and hands them over in order, so the
//! networks do not wait on the splat and the order never depends on thread timing.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};

use burn::data::dataloader::batcher::Batcher;
use burn::data::dataloader::{DataLoader, DataLoaderIterator, Progress};
use burn::data::dataset::{Dataset, DatasetError};
use burn::tensor::Device;
use burn::train::Interrupter;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Which sample of which data epoch sits at each position of a run.
#[derive(Debug)]
pub struct SampleSchedule {
    samples_per_epoch: usize,
    seed: u64,
    /// The permutation of the epoch last asked for: drawing it costs O(samples per epoch),
    /// too much to repeat for every sample.
    order: Mutex<Option<(u64, Arc<Vec<usize>>)>>,
}

impl SampleSchedule {
    pub fn new(samples_per_epoch: usize, seed: u64) -> Self {
        Self {
            samples_per_epoch: samples_per_epoch.max(1),
            seed,
            order: Mutex::new(None),
        }
    }

    /// The order of the samples of data epoch `epoch`.
    fn order(&self, epoch: u64) -> Arc<Vec<usize>> {
        let mut cached = self.order.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((e, order)) = cached.as_ref() {
            if *e == epoch {
                return order.clone();
            }
        }
        let mut order: Vec<usize> = (0..self.samples_per_epoch).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(
            self.seed ^ epoch.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x5c4e_d01e,
        ));
        let order = Arc::new(order);
        *cached = Some((epoch, order.clone()));
        order
    }

    /// `(data epoch, sample index)` at position `p`.
    pub fn at(&self, position: usize) -> (u64, usize) {
        let epoch = (position / self.samples_per_epoch) as u64;
        (epoch, self.order(epoch)[position % self.samples_per_epoch])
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

/// Where a run stands: steps handed to the learner, and a request to stop gracefully.
#[derive(Clone, Default)]
pub struct StepCursor {
    steps_done: Arc<AtomicUsize>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    /// burn-train epochs (rounds) started, counting those of the run this one resumes.
    rounds_started: Arc<AtomicUsize>,
    /// Steps done at the end of each round: what its checkpoint records.
    round_ends: Arc<Mutex<BTreeMap<usize, usize>>>,
    /// burn-train's interrupter, stopped at the round after a graceful stop.
    learner_stop: Option<Interrupter>,
    /// Told the steps done when a round's training ends, before burn-train validates and
    /// checkpoints it (the run log writes the round's steps then).
    on_round_end: Option<RoundEndHook>,
}

/// What [`StepCursor::on_round_end`] calls.
pub type RoundEndHook = Arc<dyn Fn(usize) + Send + Sync>;

impl std::fmt::Debug for StepCursor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StepCursor")
            .field("steps_done", &self.steps_done())
            .field("stop", &self.stop_requested())
            .finish()
    }
}

impl StepCursor {
    /// A run that resumes after `rounds` rounds and `steps_done` steps.
    pub fn resuming(rounds: usize, steps_done: usize, learner_stop: Interrupter) -> Self {
        Self {
            steps_done: Arc::new(AtomicUsize::new(steps_done)),
            rounds_started: Arc::new(AtomicUsize::new(rounds)),
            learner_stop: Some(learner_stop),
            ..Self::default()
        }
    }

    /// Calls `hook` with the steps done at the end of each round's training split.
    pub fn on_round_end(mut self, hook: impl Fn(usize) + Send + Sync + 'static) -> Self {
        self.on_round_end = Some(Arc::new(hook));
        self
    }

    /// Steps done when round `round` ended (known once it has).
    pub fn steps_at_end_of(&self, round: usize) -> Option<usize> {
        self.round_ends
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&round)
            .copied()
    }

    pub fn steps_done(&self) -> usize {
        self.steps_done.load(Ordering::SeqCst)
    }

    /// Ends the current round after the step in progress (Ctrl-C): burn-train then validates
    /// and checkpoints as at any round's end, and the next round is empty.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

/// burn-train's loader: each `iter()` (one burn-train epoch) yields the next round, the steps
/// `done .. min(done + steps_per_round, total)`; a round cut short by
/// [`StepCursor::request_stop`] ends after the batch in progress.
pub struct RoundLoader<I, O> {
    dataset: Arc<dyn PositionedDataset<I>>,
    batcher: Arc<dyn Batcher<I, O>>,
    batch_size: usize,
    steps_per_round: usize,
    total_steps: usize,
    /// `None`: every `iter()` yields the same `steps_per_round` batches (validation).
    cursor: Option<StepCursor>,
    /// `(i, k)`: this loader feeds device `i` of `k` (data parallel); each step takes `k`
    /// consecutive batches of the schedule, batch `i` here.
    shard: (usize, usize),
    /// The shards handed out by [`DataLoader::slice`], in the order burn-train asks for them.
    shards_given: Arc<AtomicUsize>,
    device: Device,
    /// Batches made ahead of the training step.
    prefetch: usize,
}

impl<I, O> RoundLoader<I, O>
where
    I: Send + 'static,
    O: Send + 'static,
{
    /// The training loader of a run of `total_steps` steps.
    pub fn training(
        dataset: Arc<dyn PositionedDataset<I>>,
        batcher: Arc<dyn Batcher<I, O>>,
        batch_size: usize,
        steps_per_round: usize,
        total_steps: usize,
        cursor: StepCursor,
        device: Device,
    ) -> Self {
        Self {
            dataset,
            batcher,
            batch_size: batch_size.max(1),
            steps_per_round: steps_per_round.max(1),
            total_steps,
            cursor: Some(cursor),
            shard: (0, 1),
            shards_given: Arc::default(),
            device,
            prefetch: 2,
        }
    }

    /// Splits each step between `devices` devices (burn-train's multi-device strategy slices
    /// the loader once per device).
    pub fn with_devices(mut self, devices: usize) -> Self {
        self.shard = (0, devices.max(1));
        self
    }

    /// A loader of the same `batches` batches at every `iter()`.
    pub fn fixed(
        dataset: Arc<dyn PositionedDataset<I>>,
        batcher: Arc<dyn Batcher<I, O>>,
        batch_size: usize,
        batches: usize,
        device: Device,
    ) -> Self {
        Self {
            dataset,
            batcher,
            batch_size: batch_size.max(1),
            steps_per_round: batches,
            total_steps: batches,
            cursor: None,
            shard: (0, 1),
            shards_given: Arc::default(),
            device,
            prefetch: 2,
        }
    }

    fn clone_on(&self, device: &Device, shard: (usize, usize)) -> Self {
        Self {
            dataset: self.dataset.clone(),
            batcher: self.batcher.clone(),
            batch_size: self.batch_size,
            steps_per_round: self.steps_per_round,
            total_steps: self.total_steps,
            cursor: self.cursor.clone(),
            shard,
            shards_given: self.shards_given.clone(),
            device: device.clone(),
            prefetch: self.prefetch,
        }
    }
}

impl<I, O> DataLoader<O> for RoundLoader<I, O>
where
    I: Send + 'static,
    O: Send + 'static,
{
    fn iter<'a>(&'a self) -> Box<dyn DataLoaderIterator<O> + 'a> {
        // Shard 0 keeps the books (rounds, steps); the others follow the same cursor.
        let keeps_books = self.shard.0 == 0;
        let round = self.cursor.as_ref().map(|c| {
            if keeps_books {
                c.rounds_started.fetch_add(1, Ordering::SeqCst) + 1
            } else {
                c.rounds_started.load(Ordering::SeqCst)
            }
        });
        let (first_step, steps) = match &self.cursor {
            Some(cursor) if cursor.stop_requested() => {
                // The round after a graceful stop: nothing to train, and the learner stops.
                if let Some(stop) = &cursor.learner_stop {
                    stop.stop(Some("stopped on request (Ctrl-C)"));
                }
                (cursor.steps_done(), 0)
            }
            Some(cursor) => {
                let done = cursor.steps_done();
                (
                    done,
                    self.steps_per_round
                        .min(self.total_steps.saturating_sub(done)),
                )
            }
            None => (0, self.steps_per_round),
        };
        // burn-train runs as many rounds as the budget needs, so a round with nothing left to
        // train means the books are wrong: fail the run rather than log an empty round.
        let empty_round = match &self.cursor {
            Some(cursor) if steps == 0 && !cursor.stop_requested() => Some(format!(
                "round {} has no steps left to train: {} of {} steps were counted done before it",
                round.unwrap_or(0),
                first_step,
                self.total_steps
            )),
            _ => None,
        };
        let (sender, receiver) = sync_channel(self.prefetch);
        let (dataset, batcher, device) = (
            self.dataset.clone(),
            self.batcher.clone(),
            self.device.clone(),
        );
        let batch_size = self.batch_size;
        let (shard, shards) = self.shard;
        std::thread::spawn(move || {
            for step in first_step..first_step + steps {
                let start = (step * shards + shard) * batch_size;
                let items: Result<Vec<I>, DatasetError> = (start..start + batch_size)
                    .into_par_iter()
                    .map(|p| dataset.at_position(p))
                    .collect();
                let batch = items.map(|items| batcher.batch(items, &device));
                let failed = batch.is_err();
                // The receiver is gone when the round was cut short: stop making batches.
                if sender.send(batch).is_err() || failed {
                    return;
                }
            }
        });
        Box::new(RoundIterator {
            receiver,
            done: 0,
            total: steps,
            batch_size,
            cursor: self.cursor.clone().filter(|_| keeps_books),
            follows: self.cursor.clone().filter(|_| !keeps_books),
            round: round.unwrap_or(0),
            empty_round,
        })
    }

    fn num_items(&self) -> usize {
        self.steps_per_round * self.batch_size
    }

    fn to_device(&self, device: &Device) -> Arc<dyn DataLoader<O>> {
        Arc::new(self.clone_on(device, self.shard))
    }

    /// burn-train's multi-device strategy slices the loader once per device, in the devices'
    /// order: the n-th slice asked for is shard n. (Its item ranges cannot name the shard: with
    /// fewer items per round than devices, several ranges start at 0, and two shards that both
    /// kept the books counted every step twice, so rounds ran out of steps before the budget.)
    fn slice(&self, _start: usize, _end: usize) -> Arc<dyn DataLoader<O>> {
        let shards = self.shard.1;
        let index = self.shards_given.fetch_add(1, Ordering::SeqCst) % shards;
        Arc::new(self.clone_on(&self.device, (index, shards)))
    }
}

struct RoundIterator<O> {
    receiver: Receiver<Result<O, DatasetError>>,
    done: usize,
    total: usize,
    batch_size: usize,
    cursor: Option<StepCursor>,
    /// The cursor of another shard's books: read for stops, never advanced here.
    follows: Option<StepCursor>,
    round: usize,
    /// Why this round cannot train, reported as its first item.
    empty_round: Option<String>,
}

impl<O> RoundIterator<O> {
    fn end_round(&self) {
        if let Some(cursor) = &self.cursor {
            let steps = cursor.steps_done();
            if let Some(hook) = &cursor.on_round_end {
                hook(steps);
            }
            cursor
                .round_ends
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(self.round, steps);
        }
    }
}

impl<O> Iterator for RoundIterator<O> {
    type Item = Result<O, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(problem) = self.empty_round.take() {
            return Some(Err(DatasetError::new(std::io::Error::other(problem))));
        }
        let stopped = self
            .cursor
            .iter()
            .chain(&self.follows)
            .any(StepCursor::stop_requested);
        if self.done == self.total || stopped {
            self.end_round();
            return None;
        }
        let batch = self.receiver.recv().ok()?;
        self.done += 1;
        if let Some(cursor) = &self.cursor {
            cursor.steps_done.fetch_add(1, Ordering::SeqCst);
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_epoch_is_a_permutation_and_repeats_for_the_same_seed() {
        let schedule = SampleSchedule::new(7, 3);
        let epochs: Vec<Vec<usize>> = (0..3)
            .map(|e| {
                (0..7)
                    .map(|i| schedule.at(e * 7 + i))
                    .map(|(_, s)| s)
                    .collect()
            })
            .collect();
        for order in &epochs {
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..7).collect::<Vec<_>>());
        }
        assert_ne!(epochs[0], epochs[1], "two epochs in the same order");
        // Asking again, out of order, gives the same answers.
        let again = SampleSchedule::new(7, 3);
        assert_eq!(again.at(15), (2, epochs[2][1]));
        assert_eq!(again.at(3), (0, epochs[0][3]));
        assert_eq!(schedule.at(9).0, 1);
    }
}
