//! The memory a recipe asks for, checked against the machine's before anything is allocated:
//! the frame cache (`data.cache_frames` frames of the largest sequence) and one training step
//! (`batch_size` crops on each device). The estimates are lower bounds, so a refusal is
//! certain to be right; the message says what was asked and what would fit.

use super::TrainError;
use crate::recipe::Recipe;
use crate::sources::Sources;

/// Bytes of a cached frame per pixel: 8-bit RGB, the estimate and the ground truth as `f32`.
const CACHED_BYTES_PER_PIXEL: u64 = 3 + 4 + 4;

/// Bytes per pixel of one sample in a training step, at least: the inputs, and the first
/// level's activations that backpropagation keeps (dozens of `f32` channels at full size).
const STEP_BYTES_PER_PIXEL: u64 = 512;

/// The frames of a run's sources: how many, and the largest.
pub(super) struct FrameSizes {
    frames: u64,
    largest_pixels: u64,
}

impl FrameSizes {
    pub(super) fn of(sources: &Sources) -> Self {
        let all = sources.training.iter().chain(&sources.validation);
        let (mut frames, mut largest_pixels) = (0u64, 0u64);
        for source in all {
            let (width, height) = source.size();
            frames = frames.saturating_add(source.frame_count() as u64);
            largest_pixels = largest_pixels.max((width as u64).saturating_mul(height as u64));
        }
        Self {
            frames,
            largest_pixels,
        }
    }
}

/// The machine's memory in bytes (`MemTotal` of `/proc/meminfo`), where it can be read.
fn machine_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

/// Refuses a recipe whose frame cache or training step cannot fit this machine's memory.
pub(super) fn check_memory(
    recipe: &Recipe,
    frames: &FrameSizes,
    devices: usize,
) -> Result<(), TrainError> {
    let Some(memory) = machine_memory() else {
        return Ok(());
    };
    check_memory_of(recipe, frames, devices, memory)
}

fn check_memory_of(
    recipe: &Recipe,
    frames: &FrameSizes,
    devices: usize,
    memory: u64,
) -> Result<(), TrainError> {
    // The cache never holds more frames than there are.
    let cached = (recipe.data.cache_frames as u64).min(frames.frames);
    let frame_bytes = frames.largest_pixels.saturating_mul(CACHED_BYTES_PER_PIXEL);
    let cache_bytes = cached.saturating_mul(frame_bytes);
    if cache_bytes > memory {
        return Err(TrainError::Setup(format!(
            "data.cache_frames = {} would keep {cached} frames of {} each, {} in all, and this \
             machine has {} of memory: at most {} frames fit",
            recipe.data.cache_frames,
            gib(frame_bytes),
            gib(cache_bytes),
            gib(memory),
            memory / frame_bytes.max(1)
        )));
    }
    let [height, width] = recipe.crop;
    let sample_bytes = (height as u64)
        .saturating_mul(width as u64)
        .saturating_mul(STEP_BYTES_PER_PIXEL);
    let samples = (recipe.batch_size as u64).saturating_mul(devices as u64);
    let step_bytes = samples.saturating_mul(sample_bytes);
    if step_bytes > memory {
        return Err(TrainError::Setup(format!(
            "batch_size = {} on {devices} device(s) with crop = [{height}, {width}] needs at least \
             {} for a training step, and this machine has {} of memory: at most {} crops of \
             that size fit a step (lower batch_size or crop)",
            recipe.batch_size,
            gib(step_bytes),
            gib(memory),
            memory / sample_bytes.max(1)
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cache_or_a_step_beyond_the_memory_is_refused_saying_what_fits() {
        let mut recipe = Recipe::paper_temporal();
        let frames = FrameSizes {
            frames: 1000,
            largest_pixels: 960 * 540,
        };
        let memory = 8u64 << 30;
        assert!(check_memory_of(&recipe, &frames, 1, memory).is_ok());
        recipe.data.cache_frames = 100_000;
        let error = check_memory_of(&recipe, &frames, 1, 1 << 30)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("data.cache_frames = 100000") && error.contains("frames fit"),
            "{error}"
        );
        recipe.data.cache_frames = 64;
        recipe.batch_size = 4096;
        recipe.crop = [4096, 4096];
        let error = check_memory_of(&recipe, &frames, 2, memory)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("batch_size = 4096 on 2 device(s)") && error.contains("crops"),
            "{error}"
        );
    }
}
