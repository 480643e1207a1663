//! A plain-text training renderer for logs and CI.
//!
//! burn's own non-terminal renderer (`CliMetricsRenderer`) prints a `Debug` dump of its progress
//! on every step. [`PlainProgress`] prints short human lines instead, and only every so often:
//!
//! ```text
//! training: rounds 1..4 of 4
//! round 2/4: 60 steps
//! train round 2/4  step 23/60  loss 0.0912  (2.3 s/step)
//! train round 2/4  step 60/60  loss 0.0841  (2.3 s/step)
//! valid round 2/4  loss 0.0792  (12 steps, 4.1 s)
//! training done: 4/4 rounds in 9m 12s, last valid loss 0.0792
//! ```
//!
//! A progress line shows the mean batch loss since the previous line; the line at the end of a
//! split shows burn's epoch value of the "Loss" metric (the mean over the split). burn reports
//! progress in items (samples); steps are counted as calls, and the number of steps of a split is
//! the split's items over the items of its first step.

use std::io::Write;
#[cfg(test)]
use std::sync::Arc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use burn::train::logger::{EvaluationProgressLogger, TrainingProgressLogger};
use burn::train::metric::{MetricDefinition, MetricId, NumericEntry};
use burn::train::renderer::{
    EvaluationName, MetricState, MetricsRenderer, MetricsRendererEvaluation,
    MetricsRendererTraining,
};
use burn::train::LearnerSummary;

/// The name burn's `LossMetric` registers under.
const LOSS: &str = "Loss";

/// Where the time comes from: the system, or (in tests) a hand-moved clock.
enum Clock {
    System,
    #[cfg(test)]
    Manual(Arc<Mutex<Instant>>),
}

impl Clock {
    fn now(&self) -> Instant {
        match self {
            Clock::System => Instant::now(),
            #[cfg(test)]
            Clock::Manual(now) => *now.lock().unwrap_or_else(|e| e.into_inner()),
        }
    }
}

/// Losses seen since some point: their weighted sum and weight.
#[derive(Default, Clone, Copy)]
struct Mean {
    sum: f64,
    weight: f64,
}

impl Mean {
    fn add(&mut self, value: f64, weight: f64) {
        if value.is_finite() && weight > 0.0 {
            self.sum += value * weight;
            self.weight += weight;
        }
    }

    fn get(&self) -> Option<f64> {
        (self.weight > 0.0).then(|| self.sum / self.weight)
    }
}

/// The split being run.
struct Split {
    /// "train", "valid" or a test's name.
    name: String,
    /// Its size in burn's items.
    total_items: usize,
    /// Items per step, from the first step.
    items_per_step: Option<usize>,
    steps: usize,
    started: Instant,
    /// The last progress line (or the start): when, and at which step.
    last_line: (Instant, usize),
    /// Batch losses since the last progress line.
    window: Mean,
    /// The split's own value of the loss (burn's epoch value), once it came.
    final_loss: Option<f64>,
    /// The last batch loss, for when no final value comes.
    last_loss: Option<f64>,
    /// Whether the round's heading is still to be printed.
    heading_due: bool,
    /// Whether it belongs to a training round (tests do not).
    in_round: bool,
}

impl Split {
    fn new(name: &str, total_items: usize, now: Instant) -> Self {
        Split {
            name: name.to_string(),
            total_items,
            items_per_step: None,
            steps: 0,
            started: now,
            last_line: (now, 0),
            window: Mean::default(),
            final_loss: None,
            last_loss: None,
            heading_due: name == "train",
            in_round: true,
        }
    }

    fn total_steps(&self) -> Option<usize> {
        self.items_per_step
            .filter(|&n| n > 0)
            .map(|n| self.total_items.div_ceil(n))
    }

    fn steps_text(&self) -> String {
        match self.total_steps() {
            Some(total) => format!("{}/{}", self.steps, total),
            None => self.steps.to_string(),
        }
    }

    fn loss(&self) -> Option<f64> {
        self.final_loss.or(self.last_loss)
    }

    /// "train round 2/4", or the name alone outside a round.
    fn prefix(&self, round: &str) -> String {
        if self.in_round {
            format!("{} {round}", self.name)
        } else {
            self.name.clone()
        }
    }
}

/// A [`MetricsRenderer`] that prints a few plain lines: one per round, a progress line at most
/// every `every`, the losses at the end of each split, and one at the end.
///
/// Never panics; write errors are ignored.
pub struct PlainProgress {
    every: Duration,
    out: Mutex<Box<dyn Write + Send>>,
    clock: Clock,
    /// What burn calls the run ("training" unless told).
    label: String,
    total_rounds: usize,
    /// The round running or next to run (burn's epochs count from 1).
    round: usize,
    first_round: usize,
    rounds_done: usize,
    started: Option<Instant>,
    split: Option<Split>,
    last_valid_loss: Option<f64>,
    /// Ids of the metrics registered under the loss's name.
    loss_ids: Vec<MetricId>,
}

impl PlainProgress {
    /// Prints to stdout, a progress line at most every `every`.
    pub fn new(every: Duration) -> Self {
        Self::with_writer(every, Box::new(std::io::stdout()))
    }

    /// Prints to `out`, a progress line at most every `every`.
    pub fn with_writer(every: Duration, out: Box<dyn Write + Send>) -> Self {
        PlainProgress {
            every,
            out: Mutex::new(out),
            clock: Clock::System,
            label: "training".to_string(),
            total_rounds: 0,
            round: 1,
            first_round: 1,
            rounds_done: 0,
            started: None,
            split: None,
            last_valid_loss: None,
            loss_ids: vec![MetricId::new(std::sync::Arc::new(LOSS.to_string()))],
        }
    }

    #[cfg(test)]
    fn with_clock(mut self, now: Arc<Mutex<Instant>>) -> Self {
        self.clock = Clock::Manual(now);
        self
    }

    fn line(&self, text: &str) {
        let mut out = self.out.lock().unwrap_or_else(|e| e.into_inner());
        let _ = writeln!(out, "{text}");
        let _ = out.flush();
    }

    fn round_text(&self) -> String {
        if self.total_rounds > 0 {
            format!("round {}/{}", self.round, self.total_rounds)
        } else {
            format!("round {}", self.round)
        }
    }

    /// Takes the loss out of a metric state, if it is one: the value, its weight, and whether it
    /// is the split's final value.
    fn loss_of(&self, state: &MetricState) -> Option<(f64, f64, bool)> {
        let MetricState::Numeric(entry, Some(value)) = state else {
            return None;
        };
        if !self.loss_ids.contains(&entry.metric_id) {
            return None;
        }
        Some(match value {
            NumericEntry::Value(v) => (*v, 1.0, false),
            NumericEntry::Aggregated {
                aggregated_value,
                count,
            } => (*aggregated_value, (*count).max(1) as f64, false),
            NumericEntry::Final(v) => (*v, 1.0, true),
        })
    }

    fn take_loss(&mut self, state: &MetricState) {
        let Some((value, weight, is_final)) = self.loss_of(state) else {
            return;
        };
        let Some(split) = self.split.as_mut() else {
            return;
        };
        if is_final {
            split.final_loss = Some(value);
        } else {
            split.window.add(value, weight);
            if value.is_finite() {
                split.last_loss = Some(value);
            }
        }
    }

    fn heading(&mut self) {
        let text = match &self.split {
            Some(split) if split.heading_due => {
                let steps = match split.total_steps() {
                    Some(total) => format!("{total} steps"),
                    None => format!("{} items", split.total_items),
                };
                format!("{}: {steps}", self.round_text())
            }
            _ => return,
        };
        self.line(&text);
        if let Some(split) = self.split.as_mut() {
            split.heading_due = false;
        }
    }

    /// The progress line, at most every `every` since the last one (or the split's start).
    fn progress(&mut self, now: Instant) {
        let round = self.round_text();
        let Some(split) = self.split.as_mut() else {
            return;
        };
        let (at, at_step) = split.last_line;
        let last_step = split.total_steps() == Some(split.steps);
        if now.saturating_duration_since(at) < self.every || split.steps <= at_step || last_step {
            // The split's end prints the last step.
            return;
        }
        let per_step = per_step(now.saturating_duration_since(at), split.steps - at_step);
        let loss = split.window.get().or(split.last_loss);
        let text = format!(
            "{}  step {}{}  ({})",
            split.prefix(&round),
            split.steps_text(),
            loss_text(loss),
            per_step_text(per_step),
        );
        split.last_line = (now, split.steps);
        split.window = Mean::default();
        self.line(&text);
    }

    fn split_end(&mut self, now: Instant) {
        self.heading();
        let round = self.round_text();
        let Some(split) = self.split.take() else {
            return;
        };
        let took = now.saturating_duration_since(split.started);
        let loss = split.loss();
        let text = if split.name == "train" {
            let per_step = match split.steps {
                0 => String::new(),
                n => format!("  ({})", per_step_text(per_step(took, n))),
            };
            format!(
                "{}  step {}{}{per_step}",
                split.prefix(&round),
                split.steps_text(),
                loss_text(loss)
            )
        } else {
            if split.name == "valid" && loss.is_some() {
                self.last_valid_loss = loss;
            }
            format!(
                "{}{}  ({} steps, {})",
                split.prefix(&round),
                loss_text(loss),
                split.steps,
                duration_text(took)
            )
        };
        self.line(&text);
    }

    fn step(&mut self, items_processed: usize) {
        let now = self.clock.now();
        if let Some(split) = self.split.as_mut() {
            split.steps += 1;
            if split.items_per_step.is_none() && items_processed > 0 {
                split.items_per_step = Some(items_processed);
            }
        }
        self.heading();
        self.progress(now);
    }
}

/// "  loss 0.0841", or nothing without a loss.
fn loss_text(loss: Option<f64>) -> String {
    loss.map(|v| format!("  loss {}", number(v)))
        .unwrap_or_default()
}

fn number(v: f64) -> String {
    if v != 0.0 && v.abs() < 1e-3 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// `d` over `steps` (at least one).
fn per_step(d: Duration, steps: usize) -> Duration {
    Duration::try_from_secs_f64(d.as_secs_f64() / steps.max(1) as f64).unwrap_or_default()
}

fn per_step_text(d: Duration) -> String {
    if d < Duration::from_secs(1) {
        format!("{} ms/step", d.as_millis())
    } else {
        format!("{:.1} s/step", d.as_secs_f64())
    }
}

fn duration_text(d: Duration) -> String {
    let secs = d.as_secs();
    if secs < 60 {
        format!("{:.1} s", d.as_secs_f64())
    } else if secs < 3600 {
        format!("{}m {:02}s", secs / 60, secs % 60)
    } else {
        format!("{}h {:02}m", secs / 3600, secs % 3600 / 60)
    }
}

impl TrainingProgressLogger for PlainProgress {
    fn start(
        &mut self,
        total_epochs: usize,
        starting_epoch: usize,
        _total_items: Option<usize>,
        label: Option<&str>,
    ) {
        self.label = label.unwrap_or("training").to_string();
        self.total_rounds = total_epochs;
        self.round = starting_epoch.max(1);
        self.first_round = self.round;
        self.rounds_done = self.round - 1;
        self.started = Some(self.clock.now());
        let text = if total_epochs == 0 {
            format!("{}: from round {}", self.label, self.round)
        } else if self.round > total_epochs {
            format!("{}: all {total_epochs} rounds already done", self.label)
        } else {
            format!(
                "{}: rounds {}..{total_epochs} of {total_epochs}",
                self.label, self.round
            )
        };
        self.line(&text);
    }

    fn update_epoch(&mut self, epoch: usize) {
        self.rounds_done = epoch;
        self.round = epoch + 1;
    }

    fn start_split(&mut self, split: &str, total_items: usize) {
        // A split left open (no end_split) is closed first, so its numbers are not lost.
        if self.split.is_some() {
            let now = self.clock.now();
            self.split_end(now);
        }
        self.split = Some(Split::new(split, total_items, self.clock.now()));
    }

    fn update_split(&mut self, items_processed: usize) {
        self.step(items_processed);
    }

    fn end_split(&mut self) {
        let now = self.clock.now();
        self.split_end(now);
    }

    fn end(&mut self) {
        if self.split.is_some() {
            let now = self.clock.now();
            self.split_end(now);
        }
        let took = self
            .started
            .map(|t| duration_text(self.clock.now().saturating_duration_since(t)))
            .unwrap_or_default();
        let rounds = if self.total_rounds > 0 {
            format!("{}/{} rounds", self.rounds_done, self.total_rounds)
        } else {
            format!("{} rounds", self.rounds_done)
        };
        let finished = self.total_rounds > 0 && self.rounds_done >= self.total_rounds;
        let ran = self.rounds_done.saturating_sub(self.first_round - 1);
        let mut text = if finished {
            format!("{} done: {rounds} in {took}", self.label)
        } else {
            format!(
                "{} stopped in {}: {rounds} complete ({ran} this run, {took})",
                self.label,
                self.round_text()
            )
        };
        if let Some(v) = self.last_valid_loss {
            text.push_str(&format!(", last valid loss {}", number(v)));
        }
        self.line(&text);
    }

    fn log_event_training(&mut self, _event: String) {}
}

impl MetricsRendererTraining for PlainProgress {
    fn update_train(&mut self, state: MetricState) {
        self.take_loss(&state);
    }

    fn update_valid(&mut self, state: MetricState) {
        self.take_loss(&state);
    }

    fn on_train_end(
        &mut self,
        summary: Option<LearnerSummary>,
    ) -> Result<(), Box<dyn core::error::Error>> {
        if let Some(summary) = summary {
            self.line(&summary.to_string());
        }
        Ok(())
    }
}

impl EvaluationProgressLogger for PlainProgress {
    fn start_global_progress(&mut self, total_tests: usize) {
        self.line(&format!("evaluation: {total_tests} test(s)"));
    }

    fn start_test(&mut self, name: &str, total_items: usize) {
        if self.split.is_some() {
            let now = self.clock.now();
            self.split_end(now);
        }
        let mut split = Split::new(&format!("test {name}"), total_items, self.clock.now());
        split.heading_due = false;
        split.in_round = false;
        self.split = Some(split);
    }

    fn update_test_progress(&mut self, items_processed: usize) {
        self.step(items_processed);
    }

    fn end_test(&mut self) {
        let now = self.clock.now();
        self.split_end(now);
    }

    fn end_global_progress(&mut self) {
        if self.split.is_some() {
            let now = self.clock.now();
            self.split_end(now);
        }
    }

    fn log_event_evaluation(&mut self, _event: String) {}
}

impl MetricsRendererEvaluation for PlainProgress {
    fn update_test(&mut self, _name: EvaluationName, state: MetricState) {
        self.take_loss(&state);
    }

    fn on_test_end(
        &mut self,
        summary: Option<LearnerSummary>,
    ) -> Result<(), Box<dyn core::error::Error>> {
        if let Some(summary) = summary {
            self.line(&summary.to_string());
        }
        Ok(())
    }
}

impl MetricsRenderer for PlainProgress {
    fn manual_close(&mut self) {}

    fn register_metric(&mut self, definition: MetricDefinition) {
        if definition.name.as_str() == LOSS && !self.loss_ids.contains(&definition.metric_id) {
            self.loss_ids.push(definition.metric_id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::train::metric::{MetricEntry, SerializedEntry};

    /// A writer into a shared buffer.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    struct Rig {
        progress: PlainProgress,
        out: Shared,
        now: Arc<Mutex<Instant>>,
    }

    impl Rig {
        fn new(every_s: u64) -> Self {
            let out = Shared::default();
            let now = Arc::new(Mutex::new(Instant::now()));
            let progress =
                PlainProgress::with_writer(Duration::from_secs(every_s), Box::new(out.clone()))
                    .with_clock(now.clone());
            Rig { progress, out, now }
        }

        fn wait(&self, secs: f64) {
            *self.now.lock().unwrap() += Duration::from_secs_f64(secs);
        }

        fn lines(&self) -> Vec<String> {
            let bytes = self.out.0.lock().unwrap().clone();
            String::from_utf8(bytes)
                .unwrap()
                .lines()
                .map(str::to_string)
                .collect()
        }
    }

    fn loss(value: NumericEntry) -> MetricState {
        let id = MetricId::new(Arc::new(LOSS.to_string()));
        MetricState::Numeric(
            MetricEntry::new(id, SerializedEntry::new("x".into(), "x".into())),
            Some(value),
        )
    }

    fn batch(v: f64) -> MetricState {
        loss(NumericEntry::Aggregated {
            aggregated_value: v,
            count: 8,
        })
    }

    /// One round as burn drives it: `steps` training steps of 8 items, `secs` seconds each,
    /// then 2 validation steps.
    fn round(rig: &mut Rig, epoch: usize, steps: usize, secs: f64, valid_loss: f64) {
        let p = &mut rig.progress;
        p.start_split("train", steps * 8);
        for s in 1..=steps {
            *rig.now.lock().unwrap() += Duration::from_secs_f64(secs);
            p.update_train(batch(0.5 / s as f64));
            p.update_split(s * 8);
            p.log_event_training("Iteration".into());
        }
        p.update_train(loss(NumericEntry::Final(0.0841)));
        p.end_split();
        p.start_split("valid", 16);
        for s in 1..=2 {
            p.update_valid(batch(valid_loss));
            p.update_split(s * 8);
        }
        p.update_valid(loss(NumericEntry::Final(valid_loss)));
        p.end_split();
        p.update_epoch(epoch);
    }

    #[test]
    fn rounds_losses_and_the_end_are_printed() {
        let mut rig = Rig::new(10);
        rig.progress.start(4, 1, None, None);
        round(&mut rig, 1, 60, 0.1, 0.25);
        round(&mut rig, 2, 60, 0.1, 0.0792);
        rig.progress.end();
        let lines = rig.lines();
        assert_eq!(lines[0], "training: rounds 1..4 of 4");
        assert_eq!(lines[1], "round 1/4: 60 steps");
        assert!(
            lines.contains(&"round 2/4: 60 steps".to_string()),
            "{lines:#?}"
        );
        assert!(
            lines.contains(&"train round 2/4  step 60/60  loss 0.0841  (100 ms/step)".to_string()),
            "{lines:#?}"
        );
        assert!(lines
            .iter()
            .any(|l| l.starts_with("valid round 1/4  loss 0.2500")));
        assert!(lines
            .iter()
            .any(|l| l.starts_with("valid round 2/4  loss 0.0792")));
        assert_eq!(
            lines.last().unwrap(),
            "training stopped in round 3/4: 2/4 rounds complete (2 this run, 12.0 s), \
             last valid loss 0.0792"
        );
        // 6 s of steps per round with a 10 s throttle: no progress line within a round.
        assert!(!lines.iter().any(|l| l.contains("step 3")), "{lines:#?}");
    }

    #[test]
    fn progress_lines_are_throttled() {
        let mut rig = Rig::new(10);
        rig.progress.start(4, 2, None, Some("theta"));
        round(&mut rig, 2, 100, 1.0, 0.1);
        let lines = rig.lines();
        let progress: Vec<&String> = lines
            .iter()
            .filter(|l| l.starts_with("train ") && !l.contains("step 100/100"))
            .collect();
        // 100 s of steps, at most one line per 10 s (and not at the split's start).
        assert_eq!(progress.len(), 9, "{lines:#?}");
        assert_eq!(
            progress[0].as_str(),
            "train round 2/4  step 10/100  loss 0.1464  (1.0 s/step)"
        );
        assert!(progress[1].starts_with("train round 2/4  step 20/100  loss "));
        let last = lines.iter().filter(|l| l.contains("step 100/100"));
        assert_eq!(last.count(), 1, "{lines:#?}");
        assert_eq!(lines[0], "theta: rounds 2..4 of 4");
        assert_eq!(lines[1], "round 2/4: 100 steps");
    }

    #[test]
    fn nothing_within_every_then_one_line() {
        let mut rig = Rig::new(10);
        let p = &mut rig.progress;
        p.start(1, 1, None, None);
        p.start_split("train", 80);
        for s in 1..=5 {
            p.update_train(batch(0.3));
            p.update_split(s * 8);
        }
        rig.wait(9.9);
        rig.progress.update_split(48);
        assert_eq!(rig.lines().len(), 2, "{:#?}", rig.lines());
        rig.wait(0.2);
        rig.progress.update_split(56);
        rig.progress.update_split(64);
        let lines = rig.lines();
        assert_eq!(lines.len(), 3, "{lines:#?}");
        assert_eq!(
            lines[2],
            "train round 1/1  step 7/10  loss 0.3000  (1.4 s/step)"
        );
    }

    #[test]
    fn odd_calls_do_not_panic() {
        let mut rig = Rig::new(0);
        let p = &mut rig.progress;
        p.end_split();
        p.update_split(3);
        p.update_train(loss(NumericEntry::Value(f64::NAN)));
        p.update_epoch(0);
        p.start_split("train", 0);
        p.update_split(0);
        p.start_split("valid", 5);
        p.end();
        p.end();
        p.manual_close();
        p.start_global_progress(1);
        p.start_test("t", 4);
        p.update_test(EvaluationName::new("t"), batch(2.0));
        p.update_test_progress(4);
        p.end_test();
        p.end_global_progress();
        assert!(!rig.lines().is_empty());
        assert!(rig
            .lines()
            .iter()
            .any(|l| l.starts_with("test t  loss 2.0000")));
    }
}
