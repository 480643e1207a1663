//! Wall time per layer of a forward pass, for `tcod bench nets --profile`.
//!
//! The layer seams of [`crate::layers`] (convolutions, pads, pooling, resampling) report to a
//! process-wide recorder while one is active; otherwise they pay one relaxed atomic load. The
//! times are honest only where operations run eagerly, as on burn-flex; a GPU backend queues
//! work and would be timed at its launch.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

static ACTIVE: AtomicBool = AtomicBool::new(false);
static RECORDS: Mutex<Vec<(String, Duration)>> = Mutex::new(Vec::new());

/// Runs `op`, and when a recording is active adds its wall time under `label()`.
pub fn record<T>(label: impl FnOnce() -> String, op: impl FnOnce() -> T) -> T {
    if !ACTIVE.load(Ordering::Relaxed) {
        return op();
    }
    let start = Instant::now();
    let result = op();
    let elapsed = start.elapsed();
    RECORDS
        .lock()
        .unwrap_or_else(|poison| poison.into_inner())
        .push((label(), elapsed));
    result
}

/// One label's calls and total time.
#[derive(Debug, Clone, PartialEq)]
pub struct LayerTime {
    /// The layer's label (e.g. `conv 3x3 52→24 @512x512`).
    pub label: String,
    /// How many times the pass ran it.
    pub calls: usize,
    /// Wall time of all its calls.
    pub total: Duration,
}

/// Runs `pass` with recording on and returns what the seams recorded, largest total first.
/// Recordings do not nest; one started while another runs sees the other's records too.
pub fn profile<T>(pass: impl FnOnce() -> T) -> (T, Vec<LayerTime>) {
    RECORDS
        .lock()
        .unwrap_or_else(|poison| poison.into_inner())
        .clear();
    ACTIVE.store(true, Ordering::Relaxed);
    let result = pass();
    ACTIVE.store(false, Ordering::Relaxed);
    let records = std::mem::take(&mut *RECORDS.lock().unwrap_or_else(|poison| poison.into_inner()));
    let mut by_label: BTreeMap<String, (usize, Duration)> = BTreeMap::new();
    for (label, elapsed) in records {
        let entry = by_label.entry(label).or_default();
        entry.0 += 1;
        entry.1 += elapsed;
    }
    let mut layers: Vec<LayerTime> = by_label
        .into_iter()
        .map(|(label, (calls, total))| LayerTime {
            label,
            calls,
            total,
        })
        .collect();
    layers.sort_by(|a, b| b.total.cmp(&a.total).then_with(|| a.label.cmp(&b.label)));
    (result, layers)
}
