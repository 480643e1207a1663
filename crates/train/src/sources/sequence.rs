//! Where training frames come from: native sequence folders on disk, or synthetic scenes
//! rendered on the fly. Both yield the same [`TrainingFrame`]; later dataset readers plug in by
//! implementing [`SequenceSource`].

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use tcod_data::synth::generate::{plan_sequences, SequencePlan, SynthOptions};
use tcod_data::synth::render::render_frame;
use tcod_data::synth::rng::{derive_seed, tag};
use tcod_data::Sequence;
use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

use crate::samples::SampleError;

/// One frame with everything a training sample needs.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingFrame {
    /// World-to-camera.
    pub pose: Pose,
    /// 8-bit RGB as recorded: a quarter of the memory of floats, converted only where a
    /// sample uses it.
    pub rgb: Image<u8>,
    /// The estimated depth `d_t`, metres, 0 = invalid.
    pub depth: DepthMap,
    /// Ground-truth depth `g_t`, metres, 0 = invalid.
    pub gt: DepthMap,
}

/// A sequence of frames with known poses and ground truth.
pub trait SequenceSource: Send + Sync {
    /// A name for messages and `meta.json`.
    fn name(&self) -> &str;
    fn frame_count(&self) -> usize;
    /// `(width, height)` of every frame.
    fn size(&self) -> (usize, usize);
    fn intrinsics(&self) -> Intrinsics;
    /// Frame `index`; errors name the file or the scene.
    fn frame(&self, index: usize) -> Result<Arc<TrainingFrame>, SampleError>;
}

/// A least-recently-used cache of decoded (or rendered) frames, one for all the sources of a
/// run so that its size is a memory budget whatever the number of sequences (about 6 MB a
/// frame at 960×540). Each frame serves as `t` and as `t − k` of several samples, so
/// keeping it pays; the loader's workers share it.
pub struct FrameCache {
    capacity: usize,
    entries: Mutex<VecDeque<(FrameKey, Arc<TrainingFrame>)>>,
}

/// `(source, frame)`; sources take their number from [`FrameCache::new_source`].
type FrameKey = (usize, usize);

impl FrameCache {
    /// A cache of at most `capacity` frames (0: none).
    pub fn new(capacity: usize) -> Arc<Self> {
        Arc::new(Self {
            capacity,
            entries: Mutex::new(VecDeque::with_capacity(capacity.min(4096))),
        })
    }

    /// A number for a new source's frames.
    pub fn new_source(&self) -> usize {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    }

    /// The cached frame, or `load()`'s result, which is then cached. Two workers asking for the
    /// same frame at once may both load it; the cache keeps one.
    pub fn get_or_load(
        &self,
        key: FrameKey,
        load: impl FnOnce() -> Result<TrainingFrame, SampleError>,
    ) -> Result<Arc<TrainingFrame>, SampleError> {
        if self.capacity == 0 {
            return load().map(Arc::new);
        }
        if let Some(frame) = self.lookup(key) {
            return Ok(frame);
        }
        let frame = Arc::new(load()?);
        let mut entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        if !entries.iter().any(|(k, _)| *k == key) {
            if entries.len() == self.capacity {
                entries.pop_front();
            }
            entries.push_back((key, frame.clone()));
        }
        Ok(frame)
    }

    fn lookup(&self, key: FrameKey) -> Option<Arc<TrainingFrame>> {
        let mut entries = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let position = entries.iter().position(|(k, _)| *k == key)?;
        let entry = entries.remove(position)?;
        let frame = entry.1.clone();
        entries.push_back(entry);
        Some(frame)
    }
}

/// A native sequence folder (docs/method.md §4) with `gt/`.
pub struct NativeSource {
    name: String,
    sequence: Sequence,
    cache: Arc<FrameCache>,
    id: usize,
}

impl NativeSource {
    /// Opens `dir`, checks that it has ground truth and that every frame file is there; its
    /// frames are kept in `cache`.
    pub fn open(dir: &Path, cache: Arc<FrameCache>) -> Result<Self, SampleError> {
        let sequence = Sequence::open(dir)?;
        if !sequence.has_gt() {
            return Err(SampleError::Source {
                source_name: dir.display().to_string(),
                reason: "has no gt/ folder: training needs ground-truth depth".into(),
            });
        }
        if sequence.frame_count() < 2 {
            return Err(SampleError::Source {
                source_name: dir.display().to_string(),
                reason: "has fewer than 2 frames: a sample needs a second frame for its prior"
                    .into(),
            });
        }
        sequence.verify_files()?;
        Ok(Self {
            name: dir.display().to_string(),
            sequence,
            id: cache.new_source(),
            cache,
        })
    }
}

impl SequenceSource for NativeSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn frame_count(&self) -> usize {
        self.sequence.frame_count()
    }

    fn size(&self) -> (usize, usize) {
        self.sequence.size()
    }

    fn intrinsics(&self) -> Intrinsics {
        *self.sequence.intrinsics()
    }

    fn frame(&self, index: usize) -> Result<Arc<TrainingFrame>, SampleError> {
        self.cache.get_or_load((self.id, index), || {
            let sequence = &self.sequence;
            let gt = sequence
                .read_gt(index)?
                .ok_or_else(|| SampleError::Source {
                    source_name: self.name.clone(),
                    reason: format!("frame {} has no ground truth", sequence.frame_name(index)),
                })?;
            Ok(TrainingFrame {
                pose: *sequence.pose(index),
                rgb: sequence.read_rgb8(index)?,
                depth: sequence.read_depth(index)?,
                gt,
            })
        })
    }
}

/// A synthetic sequence of the `synth` module, rendered when a frame is first asked for, so a
/// user can train without any data set on disk. Frames are those `tcod synth` writes for the
/// same options (the same estimate seeds), without the flow, which training does not use.
pub struct SyntheticSource {
    plan: SequencePlan,
    options: SynthOptions,
    cache: Arc<FrameCache>,
    id: usize,
}

impl SyntheticSource {
    /// Every sequence (left cameras, and right ones with `stereo`) that `options` describe.
    pub fn all(options: &SynthOptions, cache: &Arc<FrameCache>) -> Vec<Self> {
        plan_sequences(options)
            .into_iter()
            .map(|plan| Self {
                plan,
                options: options.clone(),
                id: cache.new_source(),
                cache: cache.clone(),
            })
            .collect()
    }
}

impl SequenceSource for SyntheticSource {
    fn name(&self) -> &str {
        &self.plan.name
    }

    fn frame_count(&self) -> usize {
        self.options.frames
    }

    fn size(&self) -> (usize, usize) {
        (self.plan.camera.width, self.plan.camera.height)
    }

    fn intrinsics(&self) -> Intrinsics {
        self.plan.camera.intrinsics
    }

    fn frame(&self, index: usize) -> Result<Arc<TrainingFrame>, SampleError> {
        if index >= self.options.frames {
            return Err(SampleError::Source {
                source_name: self.plan.name.clone(),
                reason: format!("has no frame {index}"),
            });
        }
        self.cache.get_or_load((self.id, index), || {
            let plan = &self.plan;
            let render = render_frame(
                &plan.scene,
                &plan.camera,
                &self.options.render,
                index,
                plan.baseline,
                false,
            );
            // The seed `synthesize_frame` gives the estimate, so the frames equal `tcod synth`'s.
            let camera_index = if plan.baseline == 0.0 { 0 } else { 1 };
            let seed = derive_seed(plan.seed, &[tag("estimate"), camera_index, index as u64]);
            let depth = self.options.estimator.simulate(&render.depth, seed);
            Ok(TrainingFrame {
                pose: render.pose,
                rgb: render.rgb,
                depth,
                gt: render.depth,
            })
        })
    }
}

/// Expands a list of sequence folders and glob patterns (`data/train/*`) into folders, sorted
/// within each pattern; a pattern that matches nothing is an error, since a typo would
/// otherwise silently train on less data. A path that exists as written is that path, even
/// with `*`, `?` or `[` in its name: a folder `seq[1]` is not the pattern matching `seq1`.
pub fn expand_sequence_paths(patterns: &[String]) -> Result<Vec<PathBuf>, SampleError> {
    let mut paths = Vec::new();
    for pattern in patterns {
        if !pattern.contains(['*', '?', '[']) || Path::new(pattern).exists() {
            paths.push(PathBuf::from(pattern));
            continue;
        }
        let bad = |reason: String| SampleError::Source {
            source_name: pattern.clone(),
            reason,
        };
        let mut matched: Vec<PathBuf> = glob::glob(pattern)
            .map_err(|e| bad(format!("is not a valid glob pattern: {e}")))?
            .filter_map(Result::ok)
            .filter(|p| p.join("sequence.json").is_file())
            .collect();
        if matched.is_empty() {
            return Err(bad(
                "matches no sequence folder (none with a sequence.json)".into(),
            ));
        }
        matched.sort();
        paths.extend(matched);
    }
    Ok(paths)
}
