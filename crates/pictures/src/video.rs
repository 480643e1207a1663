//! The side-by-side comparison of a whole sequence, the way people judge temporal
//! consistency: RGB | input depth | fused depth (| ground truth) as an animated PNG (and an
//! MP4 when `ffmpeg` is on PATH), one depth colour scale for every frame, each frame captioned
//! with its number and the OPW of input and output for the pair (previous frame → it).
//!
//! OPW warps the next depth back along optical flow (docs/method.md §5): the sequence's own flow/ when
//! the caller passes it, else TV-L1 flow estimated from the colour frames.

use std::path::{Path, PathBuf};

use tcod_data::Sequence;
use tcod_geometry::{DepthMap, Image};
use tcod_metrics::align::{align_to_truth, Alignment};
use tcod_metrics::masks::DepthLimits;
use tcod_metrics::optical_flow::{estimate_flow, to_grey, TvL1Params};
use tcod_metrics::source::SequenceFrames;
use tcod_metrics::temporal::warp_consistency;

use crate::animation::{AnimatedPng, Mp4Writer};
use crate::error::PictureError;
use crate::panels::{comparison_frame, DepthRange, FrameConsistency, PanelScale};

/// Frames per second of the comparisons: slow enough to follow a flickering region.
pub const DEFAULT_FPS: f32 = 8.0;
/// The animated comparison in an output folder of `tcod infer`.
pub const COMPARISON_FILE: &str = "comparison.png";
/// Caption of the fused output's panel.
pub const FUSED_LABEL: &str = "fused depth d_o";

/// The MP4 beside an animated comparison (same name, `.mp4`).
pub fn mp4_beside(animation: &Path) -> PathBuf {
    animation.with_extension("mp4")
}

/// One colour scale for a whole sequence: the 2nd–98th percentile of its input depths (every
/// 7th pixel of every frame).
pub fn sequence_depth_range(sequence: &Sequence) -> Result<DepthRange, PictureError> {
    let mut samples = Vec::new();
    for i in 0..sequence.frame_count() {
        samples.extend(DepthRange::sample(&sequence.read_depth(i)?, 7));
    }
    DepthRange::from_samples(samples).ok_or_else(|| PictureError::Format {
        path: sequence.dir().to_path_buf(),
        what: "no valid input depth to picture".into(),
    })
}

/// What a comparison video shows.
#[derive(Clone, Debug)]
pub struct VideoSettings {
    /// Frames the sequence has (an animated PNG announces its length first).
    pub frames: usize,
    pub fps: f32,
    /// One depth colour scale for the whole sequence.
    pub range: DepthRange,
    /// `(width, height)` of the sequence's frames.
    pub frame_size: (usize, usize),
    /// Whether a ground-truth panel is shown (then every frame must bring one).
    pub truth: bool,
    /// Caption of the output panel.
    pub output_label: String,
}

/// The files a finished comparison wrote and the mean per-frame OPW it showed.
#[derive(Clone, Debug)]
pub struct VideoFiles {
    pub animation: PathBuf,
    pub mp4: Option<PathBuf>,
    pub mean_consistency: FrameConsistency,
}

struct Previous {
    colour: Image<f32>,
    input: DepthMap,
    output: DepthMap,
}

/// A comparison being written frame by frame.
pub struct ComparisonVideo {
    animation: AnimatedPng,
    mp4: Option<Mp4Writer>,
    settings: VideoSettings,
    scale: PanelScale,
    index: usize,
    previous: Option<Previous>,
    sums: [(f64, usize); 2],
}

impl ComparisonVideo {
    /// Starts the animated PNG at `path` and, when `mp4` is given, an MP4 there through
    /// `ffmpeg`.
    pub fn create(
        path: &Path,
        mp4: Option<&Path>,
        settings: VideoSettings,
    ) -> Result<Self, PictureError> {
        let (width, height) = settings.frame_size;
        let panels = 3 + usize::from(settings.truth);
        let scale = PanelScale::for_row(width, panels);
        // The frame size follows from the layout: lay out a blank frame once.
        let blank = Image::new(width, height, 1);
        let (frame, _) = comparison_frame(
            &Image::new(width, height, 3),
            &blank,
            &blank,
            settings.truth.then_some(&blank),
            settings.range,
            scale,
            &settings.output_label,
            (0, settings.frames),
            FrameConsistency::default(),
        );
        let (frame_width, frame_height) = frame.size();
        let animation = AnimatedPng::create(
            path,
            frame_width,
            frame_height,
            settings.frames,
            settings.fps,
        )?;
        let mp4 = mp4
            .map(|p| Mp4Writer::spawn(p, frame_width, frame_height, settings.fps))
            .transpose()?;
        Ok(Self {
            animation,
            mp4,
            settings,
            scale,
            index: 0,
            previous: None,
            sums: [(0.0, 0); 2],
        })
    }

    /// The comparison of `sequence` at `path` (an animated PNG), with an MP4 beside it when
    /// `ffmpeg` is on PATH and a ground-truth panel when the sequence has gt/.
    pub fn for_sequence(
        path: &Path,
        sequence: &Sequence,
        range: DepthRange,
        output_label: &str,
    ) -> Result<Self, PictureError> {
        let mp4 = crate::animation::find_ffmpeg().map(|_| mp4_beside(path));
        let settings = VideoSettings {
            frames: sequence.frame_count(),
            fps: DEFAULT_FPS,
            range,
            frame_size: sequence.size(),
            truth: sequence.has_gt(),
            output_label: output_label.to_string(),
        };
        Self::create(path, mp4.as_deref(), settings)
    }

    /// Adds frame `index` of `sequence` with its colour, input and output depth; its ground
    /// truth and the previous frame's flow are read from the sequence where it has them.
    pub fn push_sequence_frame(
        &mut self,
        sequence: &Sequence,
        index: usize,
        rgb: &Image<f32>,
        input: &DepthMap,
        output: &DepthMap,
    ) -> Result<FrameConsistency, PictureError> {
        let truth = if self.settings.truth {
            sequence.read_gt(index)?
        } else {
            None
        };
        let flow = if index > 0 && sequence.has_flow() {
            sequence.read_flow(index - 1)?
        } else {
            None
        };
        self.push(rgb, input, output, truth.as_ref(), flow.as_ref())
    }

    /// Adds the next frame: its colour (RGB in [0, 1]), input and output depth, ground truth
    /// when the video shows it, and the forward flow of the previous frame into this one when
    /// the sequence has it (else it is estimated). Returns the OPW the caption shows.
    pub fn push(
        &mut self,
        rgb: &Image<f32>,
        input: &DepthMap,
        output: &DepthMap,
        truth: Option<&DepthMap>,
        flow_from_previous: Option<&Image<f32>>,
    ) -> Result<FrameConsistency, PictureError> {
        let frame_error = |what: String| PictureError::Frame {
            frame: self.index,
            what,
        };
        let size = self.settings.frame_size;
        for (name, map) in [
            ("colour", rgb),
            ("input depth", input),
            ("output depth", output),
        ]
        .into_iter()
        .chain(truth.map(|t| ("ground truth", t)))
        {
            if map.size() != size {
                return Err(frame_error(format!(
                    "the {name} is {:?} px, the video's frames {size:?}",
                    map.size()
                )));
            }
        }
        if self.settings.truth && truth.is_none() {
            return Err(frame_error(
                "no ground truth for the ground-truth panel".into(),
            ));
        }
        let consistency = match &self.previous {
            None => FrameConsistency::default(),
            Some(previous) => {
                let estimated;
                let flow = match flow_from_previous {
                    Some(flow) => flow,
                    None => {
                        estimated = estimate_flow(
                            &to_grey(&previous.colour),
                            &to_grey(rgb),
                            &TvL1Params::default(),
                        )
                        .map_err(|e| frame_error(format!("optical flow: {e}")))?;
                        &estimated
                    }
                };
                if flow.size() != size || flow.channels() != 2 {
                    return Err(frame_error(format!(
                        "the flow is {:?} px with {} channels, expected {size:?} with 2",
                        flow.size(),
                        flow.channels()
                    )));
                }
                let opw = |before: &DepthMap, now: &DepthMap| {
                    warp_consistency(
                        before,
                        now,
                        &previous.colour,
                        rgb,
                        flow,
                        None,
                        &DepthLimits::default(),
                    )
                    .map(|stats| stats.mean_abs_change)
                };
                FrameConsistency {
                    input: opw(&previous.input, input),
                    output: opw(&previous.output, output),
                }
            }
        };
        for (sum, value) in self
            .sums
            .iter_mut()
            .zip([consistency.input, consistency.output])
        {
            if let Some(value) = value {
                sum.0 += value;
                sum.1 += 1;
            }
        }
        let (frame, _) = comparison_frame(
            rgb,
            input,
            output,
            truth.filter(|_| self.settings.truth),
            self.settings.range,
            self.scale,
            &self.settings.output_label,
            (self.index, self.settings.frames),
            consistency,
        );
        self.animation.push(&frame)?;
        if let Some(mp4) = &mut self.mp4 {
            mp4.push(&frame)?;
        }
        self.previous = Some(Previous {
            colour: rgb.clone(),
            input: input.clone(),
            output: output.clone(),
        });
        self.index += 1;
        Ok(consistency)
    }

    /// Completes the files.
    pub fn finish(self) -> Result<VideoFiles, PictureError> {
        let animation = self.animation.finish()?;
        let mp4 = self.mp4.map(Mp4Writer::finish).transpose()?;
        let mean = |(sum, n): (f64, usize)| (n > 0).then(|| sum / n as f64);
        Ok(VideoFiles {
            animation,
            mp4,
            mean_consistency: FrameConsistency {
                input: mean(self.sums[0]),
                output: mean(self.sums[1]),
            },
        })
    }
}

/// The comparison of a scored prediction (`tcod eval --video`): RGB | input | the prediction
/// after `alignment` | ground truth, over the whole sequence. `progress(done, total)` after
/// each frame.
pub fn write_prediction_comparison(
    path: &Path,
    source: &SequenceFrames,
    alignment: Alignment,
    limits: &DepthLimits,
    output_label: &str,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<VideoFiles, PictureError> {
    let sequence = source.sequence();
    let range = sequence_depth_range(sequence)?;
    let mut video = ComparisonVideo::for_sequence(path, sequence, range, output_label)?;
    let frames = sequence.frame_count();
    for index in 0..frames {
        let rgb = sequence.read_rgb(index)?;
        let input = source.read_input_depth(index)?;
        let truth = source.read_truth(index)?;
        let (output, _) =
            align_to_truth(&source.read_prediction(index)?, &truth, alignment, limits).map_err(
                |e| PictureError::Frame {
                    frame: index,
                    what: format!("aligning the prediction: {e}"),
                },
            )?;
        video.push_sequence_frame(sequence, index, &rgb, &input, &output)?;
        progress(index + 1, frames);
    }
    video.finish()
}
