//! `log.jsonl` of a run: one JSON object per logged step (`step`, `epoch`, `loss`, each loss
//! term, `lr`, `samples_per_s`; every `log_every` steps, the means over those steps, since the
//! loss of one augmented batch varies several-fold) and one per validation (`val_loss`,
//! `val_l1_fused`, `val_l1_depth`, `val_l1_prior`).
//!
//! burn-train's metric loggers write per-epoch files keyed by its own metric names; the run's
//! contract is this one line-per-step file, so the training steps report here directly (a
//! side channel next to burn-train's dashboard and loggers, which see the loss as usual).

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use serde_json::{Map, Value};

/// Shared by the training and validation steps of a run.
pub struct RunLog {
    path: PathBuf,
    state: Mutex<LogState>,
    learning_rate: f64,
    samples_per_epoch: usize,
    batch_size: usize,
    /// Devices of a data-parallel run: each optimiser step is one call per device.
    devices: usize,
    /// Steps per logged line.
    log_every: usize,
    /// Called after each validation line is written (the run redraws its curves).
    on_validation: Option<ValidationHook>,
}

/// What [`RunLog::with_validation_hook`] calls.
pub type ValidationHook = Box<dyn Fn(&Path) + Send + Sync>;

impl std::fmt::Debug for RunLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunLog").field("path", &self.path).finish()
    }
}

struct LogState {
    file: Option<BufWriter<File>>,
    step: usize,
    last_step_at: Option<Instant>,
    validation: Validation,
    /// The loss of every step logged by this process, in order (tests, the closing summary).
    losses: Vec<f64>,
    last_validation: Option<Map<String, Value>>,
    /// Per-device parts of the step in progress.
    parts: Vec<StepPart>,
    /// Steps since the last logged line: (loss, terms, samples).
    pending: Vec<StepPart>,
    /// The losses of the lines this process logged.
    logged_losses: Vec<f64>,
    /// The first step whose loss was NaN or infinite.
    diverged_at: Option<usize>,
    /// The last step whose line is in the file (the steps a checkpoint may claim).
    logged_through: usize,
    /// The first write that failed: the log is then short of steps, and no checkpoint may be
    /// sealed past it.
    write_failed: Option<String>,
}

/// One device's share of a step: loss, loss terms, samples.
type StepPart = (f64, Vec<(String, f64)>, usize);

#[derive(Default)]
struct Validation {
    weight: f64,
    sums: Vec<(String, f64)>,
}

impl RunLog {
    /// Appends to `path`; `first_step` is the number of steps already done (a resumed run).
    /// Lines of steps after `first_step` (logged by a run that stopped before its next
    /// checkpoint) are dropped, so the log never shows a step twice.
    pub fn open(
        path: &Path,
        first_step: usize,
        learning_rate: f64,
        samples_per_epoch: usize,
        batch_size: usize,
    ) -> std::io::Result<Self> {
        if path.exists() {
            let kept: Vec<String> = std::fs::read_to_string(path)?
                .lines()
                .filter(|line| {
                    serde_json::from_str::<Value>(line)
                        .ok()
                        .and_then(|v| v.get("step").and_then(Value::as_u64))
                        .is_some_and(|step| (step as usize) <= first_step)
                })
                .map(str::to_owned)
                .collect();
            let mut text = kept.join("\n");
            if !text.is_empty() {
                text.push('\n');
            }
            // Atomically: a resume killed here must not lose the log of the steps kept.
            tcod_data::formats::write_staged(path, text.as_bytes())
                .map_err(std::io::Error::other)?;
        }
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Self {
            path: path.to_owned(),
            state: Mutex::new(LogState {
                file: Some(BufWriter::new(file)),
                step: first_step,
                last_step_at: None,
                validation: Validation::default(),
                losses: Vec::new(),
                last_validation: None,
                parts: Vec::new(),
                pending: Vec::new(),
                logged_losses: Vec::new(),
                diverged_at: None,
                logged_through: first_step,
                write_failed: None,
            }),
            learning_rate,
            samples_per_epoch: samples_per_epoch.max(1),
            batch_size,
            devices: 1,
            log_every: 1,
            on_validation: None,
        })
    }

    /// One line per `steps` steps, with the means over them.
    pub fn with_log_every(mut self, steps: usize) -> Self {
        self.log_every = steps.max(1);
        self
    }

    /// Calls `hook` with the log's path after each validation line is written (the line is
    /// flushed by then).
    pub fn with_validation_hook(mut self, hook: impl Fn(&Path) + Send + Sync + 'static) -> Self {
        self.on_validation = Some(Box::new(hook));
        self
    }

    /// Writes the pending validation line, if any, and tells the hook.
    fn flush_validation(&self, state: &mut LogState) {
        let validated = state.validation.weight > 0.0;
        flush_validation(state);
        if let (true, Some(hook)) = (validated, &self.on_validation) {
            hook(&self.path);
        }
    }

    /// A data-parallel run on `devices` devices: one line per optimiser step, the means of the
    /// devices' losses (each device's step reports separately).
    pub fn with_devices(mut self, devices: usize) -> Self {
        self.devices = devices.max(1);
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, LogState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// One optimiser step: `terms` are `(name, value)` of the loss terms.
    pub fn step(&self, loss: f64, terms: &[(&str, f64)], batch: usize) {
        let mut state = self.lock();
        if state.validation.weight > 0.0 {
            // Keep the file in step order: the steps before the validation come first.
            self.write_pending(&mut state);
        }
        self.flush_validation(&mut state);
        state.parts.push((
            loss,
            terms.iter().map(|(n, v)| (n.to_string(), *v)).collect(),
            batch,
        ));
        if state.parts.len() < self.devices {
            return;
        }
        let parts = std::mem::take(&mut state.parts);
        let (loss, terms, batch) = mean_of(&parts);
        state.step += 1;
        if !loss.is_finite() && state.diverged_at.is_none() {
            state.diverged_at = Some(state.step);
        }
        state.losses.push(loss);
        state.pending.push((loss, terms, batch));
        if state.step.is_multiple_of(self.log_every) {
            self.write_pending(&mut state);
        }
    }

    /// The line of the steps since the last one (means), if any.
    fn write_pending(&self, state: &mut LogState) {
        if state.pending.is_empty() {
            return;
        }
        let pending = std::mem::take(&mut state.pending);
        let (loss, terms, _) = mean_of(&pending);
        let samples: usize = pending.iter().map(|p| p.2).sum();
        let now = Instant::now();
        let samples_per_s = state
            .last_step_at
            .map(|t| samples as f64 / (now - t).as_secs_f64().max(1e-9));
        state.last_step_at = Some(now);
        let epoch = (state.step - 1) * self.batch_size * self.devices / self.samples_per_epoch;
        let mut line = Map::new();
        line.insert("step".into(), state.step.into());
        line.insert("epoch".into(), epoch.into());
        line.insert("loss".into(), number(loss));
        for (name, value) in terms {
            line.insert(name, number(value));
        }
        line.insert("lr".into(), number(self.learning_rate));
        line.insert(
            "samples_per_s".into(),
            samples_per_s.map(number).unwrap_or(Value::Null),
        );
        state.logged_losses.push(loss);
        write_line(state, line);
        if state.write_failed.is_none() {
            state.logged_through = state.step;
        }
    }

    /// The end of a round's training: its steps are written now, before burn-train validates
    /// and checkpoints it, so that the lines a run writes do not depend on when it stopped.
    pub fn end_round(&self) {
        let mut state = self.lock();
        self.write_pending(&mut state);
    }

    /// Before a checkpoint of `steps` steps is sealed: writes the round's validation line,
    /// flushes the file to disk, and says whether the checkpoint may be kept — `Ok(false)` when
    /// a loss up to `steps` was not finite (its weights are worth nothing), an error when the
    /// log does not hold every step up to `steps` (a checkpoint must never claim steps the log
    /// lacks).
    pub fn before_checkpoint(&self, steps: usize) -> Result<bool, String> {
        let mut state = self.lock();
        self.flush_validation(&mut state);
        if let Some(file) = state.file.as_mut() {
            if let Err(error) = file.flush().and_then(|()| file.get_ref().sync_data()) {
                state.write_failed.get_or_insert(error.to_string());
            }
        }
        if state.diverged_at.is_some_and(|step| step <= steps) {
            return Ok(false);
        }
        if let Some(error) = &state.write_failed {
            return Err(format!("{}: {error}", self.path.display()));
        }
        if state.logged_through < steps {
            return Err(format!(
                "{} holds the steps up to {} only; the checkpoint at step {steps} is not kept",
                self.path.display(),
                state.logged_through
            ));
        }
        Ok(true)
    }

    /// One validation batch of `weight` samples.
    pub fn validation(&self, values: &[(&str, f64)], weight: f64) {
        let mut state = self.lock();
        let validation = &mut state.validation;
        if validation.sums.is_empty() {
            validation.sums = values.iter().map(|(n, _)| (n.to_string(), 0.0)).collect();
        }
        for ((_, sum), (_, value)) in validation.sums.iter_mut().zip(values) {
            *sum += value * weight;
        }
        validation.weight += weight;
    }

    /// Writes the steps and the validation still pending and flushes the file.
    pub fn finish(&self) {
        let mut state = self.lock();
        self.write_pending(&mut state);
        self.flush_validation(&mut state);
        if let Some(file) = state.file.as_mut() {
            let _ = file.flush();
        }
    }

    /// Steps done so far (including those of the run this one resumed).
    pub fn steps(&self) -> usize {
        self.lock().step
    }

    /// The first step whose loss was not finite (the run stops there).
    pub fn diverged_at(&self) -> Option<usize> {
        self.lock().diverged_at
    }

    /// The loss of every step this process ran.
    pub fn losses(&self) -> Vec<f64> {
        self.lock().losses.clone()
    }

    /// The losses of the lines this process wrote (means over `log_every` steps).
    pub fn logged_losses(&self) -> Vec<f64> {
        self.lock().logged_losses.clone()
    }

    /// The last validation line written.
    pub fn last_validation(&self) -> Option<Map<String, Value>> {
        self.lock().last_validation.clone()
    }
}

/// Mean loss and terms, and the total samples, of several parts (devices or steps).
fn mean_of(parts: &[StepPart]) -> StepPart {
    let n = parts.len() as f64;
    let loss = parts.iter().map(|p| p.0).sum::<f64>() / n;
    let samples = parts.iter().map(|p| p.2).sum();
    let terms = parts[0]
        .1
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            (
                name.clone(),
                parts.iter().map(|p| p.1[i].1).sum::<f64>() / n,
            )
        })
        .collect();
    (loss, terms, samples)
}

fn number(value: f64) -> Value {
    serde_json::Number::from_f64(value)
        .map(Value::Number)
        .unwrap_or(Value::Null)
}

fn flush_validation(state: &mut LogState) {
    let validation = std::mem::take(&mut state.validation);
    if validation.weight == 0.0 {
        return;
    }
    let mut line = Map::new();
    line.insert("step".into(), state.step.into());
    for (name, sum) in validation.sums {
        line.insert(name, number(sum / validation.weight));
    }
    state.last_validation = Some(line.clone());
    write_line(state, line);
}

fn write_line(state: &mut LogState, line: Map<String, Value>) {
    if let Some(file) = state.file.as_mut() {
        let text = Value::Object(line).to_string();
        // A full disk must not kill a run mid-step: the failure is kept, and the next
        // checkpoint, which would claim steps the log lacks, fails the run instead.
        if let Err(error) = writeln!(file, "{text}").and_then(|_| file.flush()) {
            state.write_failed.get_or_insert(error.to_string());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(path: &Path) -> Vec<Value> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    #[test]
    fn lines_hold_the_means_of_their_steps_in_step_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let log = RunLog::open(&path, 0, 1e-3, 100, 2)
            .unwrap()
            .with_log_every(3);
        for step in 1..=5 {
            log.step(step as f64, &[("l1", 10.0 * step as f64)], 2);
        }
        log.validation(&[("val_loss", 0.5)], 2.0);
        log.step(6.0, &[("l1", 60.0)], 2);
        log.finish();
        let lines = lines(&path);
        // Steps 1–3, then 4–5 before the validation at step 5, then step 6.
        assert_eq!(lines.len(), 4, "{lines:?}");
        assert_eq!(lines[0]["step"], 3);
        assert_eq!(lines[0]["loss"], 2.0);
        assert_eq!(lines[0]["l1"], 20.0);
        assert_eq!(lines[1]["step"], 5);
        assert_eq!(lines[1]["loss"], 4.5);
        assert_eq!(lines[2]["val_loss"], 0.5);
        assert_eq!(lines[3]["step"], 6);
        assert_eq!(log.losses(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(log.logged_losses(), vec![2.0, 4.5, 6.0]);

        // Resuming at step 3 drops the later lines.
        let resumed = RunLog::open(&path, 3, 1e-3, 100, 2).unwrap();
        assert_eq!(resumed.steps(), 3);
        assert_eq!(lines_len(&path), 1);
    }

    #[test]
    fn the_first_non_finite_loss_is_remembered() {
        let dir = tempfile::tempdir().unwrap();
        let log = RunLog::open(&dir.path().join("log.jsonl"), 10, 1e-3, 100, 2).unwrap();
        log.step(0.5, &[], 2);
        assert_eq!(log.diverged_at(), None);
        log.step(f64::NAN, &[], 2);
        log.step(f64::INFINITY, &[], 2);
        assert_eq!(log.diverged_at(), Some(12));
    }

    #[test]
    fn a_checkpoint_is_kept_only_with_its_steps_in_the_log_and_finite_losses() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let log = RunLog::open(&path, 0, 1e-3, 100, 2)
            .unwrap()
            .with_log_every(4);
        log.step(0.5, &[], 2);
        log.step(0.4, &[], 2);
        // Steps 1–2 are pending (a line every 4 steps): a checkpoint at step 2 would claim
        // steps the file lacks, until the round's end writes them.
        assert!(log.before_checkpoint(2).unwrap_err().contains("up to 0"));
        log.end_round();
        assert_eq!(lines_len(&path), 1);
        assert_eq!(log.before_checkpoint(2), Ok(true));
        log.step(f64::NAN, &[], 2);
        log.end_round();
        // A checkpoint before the divergence is kept, one after it discarded.
        assert_eq!(log.before_checkpoint(2), Ok(true));
        assert_eq!(log.before_checkpoint(3), Ok(false));
    }

    fn lines_len(path: &Path) -> usize {
        lines(path).len()
    }
}
