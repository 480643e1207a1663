//! The matcher's speed, for `tcod bench stereo`: timed runs of one pair after an untimed one
//! (which sizes the matcher's buffers), reported as the median and the extremes.

use std::time::Instant;

/// Milliseconds of the timed runs, sorted.
#[derive(Clone, Debug, PartialEq)]
pub struct RunTimes {
    /// Every timed run, fastest first.
    pub sorted_ms: Vec<f64>,
}

impl RunTimes {
    /// The median run.
    pub fn median_ms(&self) -> f64 {
        self.sorted_ms[self.sorted_ms.len() / 2]
    }

    /// The fastest run.
    pub fn min_ms(&self) -> f64 {
        self.sorted_ms[0]
    }

    /// The slowest run.
    pub fn max_ms(&self) -> f64 {
        self.sorted_ms[self.sorted_ms.len() - 1]
    }
}

/// Runs `run` once untimed and then `repeats` (at least 1) times timed; returns the last
/// result and the times. The first error stops it.
pub fn time_runs<T, E>(
    repeats: usize,
    mut run: impl FnMut() -> Result<T, E>,
) -> Result<(T, RunTimes), E> {
    let mut result = run()?;
    let mut sorted_ms = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        result = run()?;
        sorted_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    sorted_ms.sort_by(f64::total_cmp);
    Ok((result, RunTimes { sorted_ms }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_timed_run_is_counted_after_one_untimed_and_errors_stop() {
        let mut calls = 0;
        let (last, times) = time_runs::<_, ()>(3, || {
            calls += 1;
            Ok(calls)
        })
        .unwrap();
        assert_eq!((last, calls, times.sorted_ms.len()), (4, 4, 3));
        assert!(times.min_ms() <= times.median_ms() && times.median_ms() <= times.max_ms());
        assert_eq!(time_runs(2, || Err::<(), _>("no")), Err("no"));
    }
}
