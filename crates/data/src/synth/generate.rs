//! Whole synthetic data sets: presets, seeds and the writing of native sequences.
//!
//! Each sequence is one random [`Scene`] seen by the left camera (and, with `stereo`, by a right
//! camera [`STEREO_BASELINE`] metres to its right, written as a second sequence folder
//! `<name>_right/` with its own poses, flow and mask). A sequence folder holds (docs/method.md §4):
//! `rgb/` (8-bit), `depth/` (the simulated estimate), `gt/` (exact z-depth), `flow/` (forward
//! flow t→t+1 for every frame but the last; pixels whose point is occluded or leaves the view in
//! frame t+1 hold [`UNKNOWN_FLOW`]) and `dynamic/` (255 where the pixel's 3-D point moves
//! between t and t+1).
//!
//! Determinism: the scene of sequence `i` depends only on `(preset, seed, i)`
//! ([`sequence_seed`]), the estimate of a frame only on that seed, the camera and the frame
//! index, and rendering is per pixel, so the files are identical for the same options whatever
//! the number of threads.

use super::estimator::Estimator;
use super::render::{render_frame, CameraModel, Flow, FlowStatus, RenderSettings, RenderedFrame};
use super::rng::{derive_seed, tag};
use super::scene::{Scene, SceneConfig};
use crate::error::DataError;
use crate::formats::DepthFormat;
use crate::sequence::{FrameData, SequenceWriter};
use indicatif::ProgressBar;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use tcod_geometry::{DepthMap, Image};

/// Distance between the left and the right camera of `--stereo`, metres (along the left
/// camera's x axis). Like Sintel's.
pub const STEREO_BASELINE: f64 = 0.1;

/// What `.flo` files hold where the flow is not defined (occluded or out of view in frame t+1):
/// Middlebury's "unknown flow" value (its readers treat |u| or |v| above 1e9 as unknown; the
/// metrics also drop flow above 250 px).
pub const UNKNOWN_FLOW: f32 = 1e10;

/// Horizontal focal length as a fraction of the image width (a 64° horizontal field of view).
pub const FOCAL_FACTOR: f64 = 0.8;

/// A named set of defaults and its own seed space.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// A few small sequences for a first run: 4 × 24 frames at 160×128.
    Quickstart,
    /// Training data: 48 × 32 frames at 320×256.
    Train,
    /// Evaluation data: 8 × 48 frames at 320×256, scenes disjoint from `train`'s.
    Eval,
}

/// Sizes a preset stands for (explicit options override each).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PresetDefaults {
    /// Number of sequences.
    pub sequences: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

impl Preset {
    /// The preset of its name: `quickstart`, `train` or `eval`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "quickstart" => Some(Self::Quickstart),
            "train" => Some(Self::Train),
            "eval" => Some(Self::Eval),
            _ => None,
        }
    }

    /// The preset's name, `quickstart`, `train` or `eval`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Quickstart => "quickstart",
            Self::Train => "train",
            Self::Eval => "eval",
        }
    }

    /// The sizes this preset stands for.
    pub fn defaults(self) -> PresetDefaults {
        let (sequences, frames, width, height) = match self {
            Self::Quickstart => (4, 24, 160, 128),
            Self::Train => (48, 32, 320, 256),
            Self::Eval => (8, 48, 320, 256),
        };
        PresetDefaults {
            sequences,
            frames,
            width,
            height,
        }
    }

    /// The top two bits of every sequence seed of this preset: the presets' seed spaces are
    /// disjoint by construction, so `train` and `eval` never share a scene.
    fn seed_space(self) -> u64 {
        match self {
            Self::Quickstart => 0,
            Self::Train => 1,
            Self::Eval => 2,
        }
    }
}

/// The seed of sequence `index` of `preset` for the user's `seed`.
pub fn sequence_seed(preset: Preset, seed: u64, index: usize) -> u64 {
    let hash = derive_seed(seed, &[tag("sequence"), index as u64]);
    (preset.seed_space() << 62) | (hash >> 2)
}

/// Folder name of sequence `index` (and of its right camera).
pub fn sequence_name(preset: Preset, index: usize, right: bool) -> String {
    let suffix = if right { "_right" } else { "" };
    format!("{}_{index:04}{suffix}", preset.name())
}

/// Frame file stem of frame `index`.
pub fn frame_name(index: usize) -> String {
    format!("{index:06}")
}

/// Everything that decides a generated data set.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    /// The preset, which names the sequences and gives their seed space.
    pub preset: Preset,
    /// Number of sequences.
    pub sequences: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// The user's seed; with the preset it decides every scene.
    pub seed: u64,
    /// The simulated estimator that makes `depth/`.
    pub estimator: Estimator,
    /// Also render the right camera of a stereo rig.
    pub stereo: bool,
    /// Encoding of `depth/` and `gt/`.
    pub depth_format: DepthFormat,
    /// How frames are rendered.
    pub render: RenderSettings,
    /// How random scenes are drawn.
    pub scene: SceneConfig,
}

impl SynthOptions {
    /// The preset's defaults with the `stereo` estimator, seed 0, left camera only.
    pub fn from_preset(preset: Preset) -> Self {
        let d = preset.defaults();
        Self {
            preset,
            sequences: d.sequences,
            frames: d.frames,
            width: d.width,
            height: d.height,
            seed: 0,
            estimator: Estimator::preset("stereo").expect("a known preset"),
            stereo: false,
            depth_format: DepthFormat::Npy,
            render: RenderSettings::default(),
            scene: SceneConfig::default(),
        }
    }

    /// The pinhole camera of every sequence: centred, focal [`FOCAL_FACTOR`] × width.
    pub fn camera(&self) -> CameraModel {
        CameraModel::centred(self.width, self.height, FOCAL_FACTOR)
    }
}

/// One camera of one sequence, ready to render.
#[derive(Clone, Debug)]
pub struct SequencePlan {
    /// The sequence's folder name (see [`sequence_name`]).
    pub name: String,
    /// The sequence's seed (see [`sequence_seed`]).
    pub seed: u64,
    /// The scene it shows.
    pub scene: Scene,
    /// The camera it is seen with.
    pub camera: CameraModel,
    /// 0 for the left camera, [`STEREO_BASELINE`] for the right one.
    pub baseline: f64,
}

/// The sequences `options` describe, left camera first, then (with `stereo`) the right one.
pub fn plan_sequences(options: &SynthOptions) -> Vec<SequencePlan> {
    let camera = options.camera();
    (0..options.sequences)
        .flat_map(|index| {
            let seed = sequence_seed(options.preset, options.seed, index);
            let scene = Scene::random(seed, &options.scene, camera.half_field_of_view());
            let mut plans = vec![SequencePlan {
                name: sequence_name(options.preset, index, false),
                seed,
                scene: scene.clone(),
                camera,
                baseline: 0.0,
            }];
            if options.stereo {
                plans.push(SequencePlan {
                    name: sequence_name(options.preset, index, true),
                    seed,
                    scene,
                    camera,
                    baseline: STEREO_BASELINE,
                });
            }
            plans
        })
        .collect()
}

/// One rendered frame with its simulated estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthFrame {
    /// The frame's file stem (see [`frame_name`]).
    pub name: String,
    /// The exact render: colour, depth, flow and motion mask.
    pub render: RenderedFrame,
    /// The simulated estimator's depth (what goes to `depth/`).
    pub estimate: DepthMap,
}

/// Renders frame `index` of `plan` and simulates its estimate (flow for all but the last).
pub fn synthesize_frame(plan: &SequencePlan, options: &SynthOptions, index: usize) -> SynthFrame {
    let with_flow = index + 1 < options.frames;
    let render = render_frame(
        &plan.scene,
        &plan.camera,
        &options.render,
        index,
        plan.baseline,
        with_flow,
    );
    let camera_index = if plan.baseline == 0.0 { 0 } else { 1 };
    let estimate_seed = derive_seed(plan.seed, &[tag("estimate"), camera_index, index as u64]);
    let estimate = options.estimator.simulate(&render.depth, estimate_seed);
    SynthFrame {
        name: frame_name(index),
        render,
        estimate,
    }
}

/// The flow as written to `.flo`: [`UNKNOWN_FLOW`] wherever the status is not visible.
pub fn flow_for_file(flow: &Flow) -> Image<f32> {
    let mut vectors = flow.vectors.clone();
    let (width, height) = vectors.size();
    for y in 0..height {
        for x in 0..width {
            if flow.status.get(x, y, 0) != FlowStatus::Visible as u8 {
                vectors
                    .pixel_mut(x, y)
                    .copy_from_slice(&[UNKNOWN_FLOW, UNKNOWN_FLOW]);
            }
        }
    }
    vectors
}

/// Writes one synthesized frame through `writer`.
fn write_frame(writer: &mut SequenceWriter, frame: &SynthFrame) -> Result<(), DataError> {
    let rgb = frame.render.rgb.map(|&c| c as f32 / 255.0);
    let flow = frame.render.flow.as_ref().map(flow_for_file);
    writer.write_frame(FrameData {
        name: &frame.name,
        pose: frame.render.pose,
        rgb: &rgb,
        depth: &frame.estimate,
        gt: Some(&frame.render.depth),
        flow: flow.as_ref(),
        dynamic: Some(&frame.render.dynamic),
    })
}

/// Renders and writes every sequence of `options` under `out` (created when missing), one
/// folder per sequence and camera; `progress` advances by one per written frame. Frames are
/// rendered in parallel batches and written in order. Returns the sequence folders.
///
/// Refuses to write into a sequence folder that already holds files.
pub fn generate(
    options: &SynthOptions,
    out: &Path,
    progress: &ProgressBar,
) -> Result<Vec<PathBuf>, DataError> {
    if options.width == 0 || options.height == 0 || options.frames == 0 {
        return Err(DataError::invalid(
            out,
            format!(
                "nothing to render: {} frames of {}x{}",
                options.frames, options.width, options.height
            ),
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| DataError::io(out, e))?;
    let batch = 2 * rayon::current_num_threads().max(1);
    let mut written = Vec::new();
    for plan in plan_sequences(options) {
        let dir = out.join(&plan.name);
        let camera = plan.camera;
        let mut writer = SequenceWriter::create(
            &dir,
            camera.width,
            camera.height,
            camera.intrinsics,
            options.depth_format,
        )?;
        for start in (0..options.frames).step_by(batch) {
            let end = (start + batch).min(options.frames);
            let frames: Vec<SynthFrame> = (start..end)
                .into_par_iter()
                .map(|index| synthesize_frame(&plan, options, index))
                .collect();
            for frame in &frames {
                write_frame(&mut writer, frame)?;
                progress.inc(1);
            }
        }
        writer.finish()?;
        written.push(dir);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sequence::Sequence;

    fn small_options(seed: u64) -> SynthOptions {
        let mut options = SynthOptions::from_preset(Preset::Quickstart);
        options.sequences = 2;
        options.frames = 3;
        options.width = 48;
        options.height = 32;
        options.seed = seed;
        options.render.samples_per_axis = 2;
        options
    }

    fn all_files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
        let mut out = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for entry in std::fs::read_dir(&d).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else {
                    out.push((
                        path.strip_prefix(dir).unwrap().to_path_buf(),
                        std::fs::read(&path).unwrap(),
                    ));
                }
            }
        }
        out.sort();
        out
    }

    #[test]
    fn the_same_seed_writes_identical_bytes() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let options = small_options(3);
        generate(&options, a.path(), &ProgressBar::hidden()).unwrap();
        // A different thread count must not change a byte.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        pool.install(|| generate(&options, b.path(), &ProgressBar::hidden()))
            .unwrap();
        let (files_a, files_b) = (all_files(a.path()), all_files(b.path()));
        assert_eq!(files_a.len(), 2 * (1 + 3 * 4 + 2));
        assert_eq!(files_a, files_b);
    }

    #[test]
    fn written_sequences_read_back_as_rendered() {
        let dir = tempfile::tempdir().unwrap();
        let options = small_options(4);
        let progress = ProgressBar::hidden();
        let written = generate(&options, dir.path(), &progress).unwrap();
        assert_eq!(progress.position(), 6);
        assert_eq!(
            written,
            vec![
                dir.path().join("quickstart_0000"),
                dir.path().join("quickstart_0001")
            ]
        );
        let sequence = Sequence::open(&written[1]).unwrap();
        assert_eq!(sequence.frame_count(), 3);
        assert_eq!(sequence.depth_format(), DepthFormat::Npy);
        let plan = &plan_sequences(&options)[1];
        for index in 0..3 {
            let frame = synthesize_frame(plan, &options, index);
            assert_eq!(sequence.read_rgb8(index).unwrap(), frame.render.rgb);
            assert_eq!(
                sequence.read_gt(index).unwrap().unwrap(),
                frame.render.depth
            );
            assert_eq!(sequence.read_depth(index).unwrap(), frame.estimate);
            assert_eq!(
                sequence.read_dynamic(index).unwrap().unwrap(),
                frame.render.dynamic
            );
            // JSON keeps the poses to the last bit or one ulp (serde_json's default float parser).
            let (read, rendered) = (
                sequence.pose(index).to_row_major(),
                frame.render.pose.to_row_major(),
            );
            assert!(read
                .iter()
                .zip(&rendered)
                .all(|(a, b)| (a - b).abs() <= 1e-15 * (1.0 + b.abs())));
            let flow = sequence.read_flow(index).unwrap();
            let Some(rendered) = &frame.render.flow else {
                assert!(flow.is_none() && index == 2);
                continue;
            };
            let flow = flow.unwrap();
            for (i, status) in rendered.status.data().iter().enumerate() {
                let written = [flow.data()[2 * i], flow.data()[2 * i + 1]];
                if *status == FlowStatus::Visible as u8 {
                    assert_eq!(
                        written,
                        [
                            rendered.vectors.data()[2 * i],
                            rendered.vectors.data()[2 * i + 1]
                        ]
                    );
                } else {
                    assert_eq!(written, [UNKNOWN_FLOW; 2]);
                }
            }
        }
        // Writing again into the same folder is refused instead of mixing two runs.
        assert!(matches!(
            generate(&options, dir.path(), &progress),
            Err(DataError::Invalid { .. })
        ));
    }

    #[test]
    fn the_simulated_error_flickers_between_consecutive_frames_on_static_pixels() {
        use tcod_geometry::sampling::sample_depth;
        let mut options = small_options(5);
        options.width = 96;
        options.height = 72;
        for estimator in ["stereo", "mono"] {
            options.estimator = Estimator::preset(estimator).unwrap();
            let plan = &plan_sequences(&options)[0];
            let (a, b) = (
                synthesize_frame(plan, &options, 0),
                synthesize_frame(plan, &options, 1),
            );
            let flow = a.render.flow.as_ref().unwrap();
            let (mut change, mut count) = (0.0, 0usize);
            for y in 0..options.height {
                for x in 0..options.width {
                    let static_visible = a.render.dynamic.get(x, y, 0) == 0
                        && flow.status.get(x, y, 0) == FlowStatus::Visible as u8;
                    let (d, g) = (a.estimate.get(x, y, 0), a.render.depth.get(x, y, 0));
                    if !static_visible || d <= 0.0 {
                        continue;
                    }
                    let (u, v) = (
                        x as f64 + flow.vectors.get(x, y, 0) as f64,
                        y as f64 + flow.vectors.get(x, y, 1) as f64,
                    );
                    // The same surface point in frame t+1: its relative error there vs here.
                    let (Some(d_next), Some(g_next)) = (
                        sample_depth(&b.estimate, u, v),
                        sample_depth(&b.render.depth, u, v),
                    ) else {
                        continue;
                    };
                    change += ((d / g) as f64 - (d_next / g_next) as f64).abs();
                    count += 1;
                }
            }
            let mean = change / count as f64;
            assert!(count > 96 * 72 / 2, "{estimator}: {count} pixels");
            assert!(
                mean > 0.005,
                "{estimator}: the error barely changes between frames ({mean})"
            );
        }
    }

    #[test]
    fn the_static_scene_reprojects_exactly_and_corrupted_poses_do_not() {
        use crate::check::{check_sequence, CheckOptions};
        let dir = tempfile::tempdir().unwrap();
        let mut options = small_options(6);
        options.sequences = 1;
        options.frames = 5;
        options.width = 64;
        options.height = 48;
        let written = generate(&options, dir.path(), &ProgressBar::hidden()).unwrap();
        let clean = check_sequence(
            &Sequence::open(&written[0]).unwrap(),
            &CheckOptions::default(),
        )
        .unwrap();
        let clean_error = clean.median_reprojection_error.unwrap();
        assert!(
            clean_error < 1e-3,
            "static reprojection error {clean_error}"
        );
        assert!(clean.warnings.is_empty(), "{:?}", clean.warnings);

        // The same files with every pose after the first moved 0.2 m per frame along its z axis.
        let corrupted = dir.path().join("corrupted");
        for (relative, bytes) in all_files(&written[0]) {
            let path = corrupted.join(relative);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, bytes).unwrap();
        }
        let json_path = corrupted.join("sequence.json");
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&json_path).unwrap()).unwrap();
        for (k, frame) in json["frames"]
            .as_array_mut()
            .unwrap()
            .iter_mut()
            .enumerate()
        {
            let tz = frame["world_to_camera"][11].as_f64().unwrap();
            frame["world_to_camera"][11] = serde_json::json!(tz + 0.2 * k as f64);
        }
        std::fs::write(&json_path, serde_json::to_vec(&json).unwrap()).unwrap();
        let bad = check_sequence(
            &Sequence::open(&corrupted).unwrap(),
            &CheckOptions::default(),
        )
        .unwrap();
        let bad_error = bad.median_reprojection_error.unwrap();
        assert!(
            bad_error > 1e-2 && bad_error > 50.0 * clean_error,
            "corrupted poses give only {bad_error}"
        );
    }

    #[test]
    fn preset_seed_spaces_are_disjoint() {
        for seed in 0..50 {
            for index in 0..50 {
                let train = sequence_seed(Preset::Train, seed, index);
                let eval = sequence_seed(Preset::Eval, seed, index);
                let quick = sequence_seed(Preset::Quickstart, seed, index);
                assert_eq!((train >> 62, eval >> 62, quick >> 62), (1, 2, 0));
            }
        }
        assert_ne!(
            sequence_seed(Preset::Train, 1, 0),
            sequence_seed(Preset::Train, 1, 1)
        );
        assert_ne!(
            sequence_seed(Preset::Train, 1, 0),
            sequence_seed(Preset::Train, 2, 0)
        );
    }
}
