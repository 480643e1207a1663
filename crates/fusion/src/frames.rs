//! A stream of frames fed through the fuser one by one, each result handed to a sink: what
//! `tcod infer` does over a recorded sequence (its frames read by the caller) (the sink writes depth, pictures and video) and
//! `tcod bench pipeline` over synthetic frames (the sink keeps the timings). A camera loop that
//! has frames one at a time calls [`OnlineFuser::step`] itself.

use tcod_geometry::{DepthMap, Image, Intrinsics, Pose};

use crate::error::FusionError;
use crate::fuser::{FrameOutput, OnlineFuser, StepTimings};
use crate::networks::{SpatialFusion, TemporalFusion};

/// One input frame: RGB in [0, 1], the estimator's depth in metres, its world-to-camera pose
/// and the intrinsics.
#[derive(Clone, Debug)]
pub struct InputFrame {
    /// The frame's name (a sequence's file stem).
    pub name: String,
    /// RGB, H×W×3 in [0, 1].
    pub rgb: Image<f32>,
    /// The estimate `d_t`, metres; 0 or non-finite = invalid.
    pub depth: DepthMap,
    /// World-to-camera, OpenCV axes.
    pub pose: Pose,
    /// The camera.
    pub intrinsics: Intrinsics,
}

/// What a run over a stream of frames did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FusionRun {
    /// Frames fused.
    pub frames: usize,
    /// Each frame's timings but the first's (the first renders no prior).
    pub timed: Vec<StepTimings>,
    /// Points in the cloud after the last frame.
    pub point_count: usize,
}

impl FusionRun {
    /// The timed frames' timings added up.
    pub fn total(&self) -> StepTimings {
        let mut total = StepTimings::default();
        for timings in &self.timed {
            total.accumulate(timings);
        }
        total
    }
}

/// The fuser refused a frame.
#[derive(Debug, thiserror::Error)]
#[error("frame {name}: {source}")]
pub struct FrameError {
    /// The frame's place in the stream.
    pub index: usize,
    /// Its name.
    pub name: String,
    /// Why the fuser refused it.
    #[source]
    pub source: FusionError,
}

/// Fuses frames `0..count`, read by `next`, handing each frame and its output to `sink`;
/// stops at the first error of either, or of the fuser (a [`FrameError`] converted into `E`).
pub fn fuse_frames<T, S, E>(
    fuser: &mut OnlineFuser<T, S>,
    count: usize,
    mut next: impl FnMut(usize) -> Result<InputFrame, E>,
    mut sink: impl FnMut(usize, &InputFrame, &FrameOutput, &OnlineFuser<T, S>) -> Result<(), E>,
) -> Result<FusionRun, E>
where
    T: TemporalFusion,
    S: SpatialFusion,
    E: From<FrameError>,
{
    let mut run = FusionRun::default();
    for index in 0..count {
        let frame = next(index)?;
        let out = fuser
            .step(&frame.rgb, &frame.depth, &frame.pose, &frame.intrinsics)
            .map_err(|source| FrameError {
                index,
                name: frame.name.clone(),
                source,
            })?;
        if index > 0 {
            run.timed.push(out.timings);
        }
        run.frames += 1;
        run.point_count = out.point_count;
        sink(index, &frame, &out, fuser)?;
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::doubles::{ConstantLogUncertainty, FixedAlpha};
    use crate::FusionConfig;

    fn frame(index: usize) -> InputFrame {
        InputFrame {
            name: format!("{index:06}"),
            rgb: Image::filled(32, 32, 3, 0.5),
            depth: Image::filled(32, 32, 1, 2.0),
            pose: Pose::identity(),
            intrinsics: Intrinsics::new(30.0, 30.0, 15.5, 15.5).unwrap(),
        }
    }

    #[test]
    fn every_frame_reaches_the_sink_in_order_and_the_first_is_not_timed() {
        let mut fuser = OnlineFuser::new(
            FixedAlpha(1.0),
            ConstantLogUncertainty(0.0),
            FusionConfig::default(),
        )
        .unwrap();
        let mut seen = Vec::new();
        let run = fuse_frames::<_, _, FrameError>(
            &mut fuser,
            3,
            |i| Ok(frame(i)),
            |i, input, out, fuser| {
                seen.push((i, input.name.clone(), fuser.frames_done()));
                assert_eq!(out.fused.size(), (32, 32));
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(run.frames, 3);
        assert_eq!(run.timed.len(), 2);
        assert_eq!(run.point_count, fuser.point_cloud().len());
        let names: Vec<_> = seen.iter().map(|(_, name, _)| name.as_str()).collect();
        assert_eq!(names, ["000000", "000001", "000002"]);
        assert_eq!(seen[2].2, 3, "the sink sees the fuser after the step");
    }

    #[test]
    fn an_error_of_the_reader_stops_the_run() {
        let mut fuser = OnlineFuser::new(
            FixedAlpha(1.0),
            ConstantLogUncertainty(0.0),
            FusionConfig::default(),
        )
        .unwrap();
        let mut sunk = 0;
        let result = fuse_frames(
            &mut fuser,
            4,
            |i| {
                if i == 2 {
                    Err(FrameError {
                        index: i,
                        name: "000002".into(),
                        source: FusionError::Input("missing".into()),
                    })
                } else {
                    Ok(frame(i))
                }
            },
            |_, _, _, _| {
                sunk += 1;
                Ok(())
            },
        );
        let error = result.unwrap_err();
        assert_eq!(
            error.to_string(),
            "frame 000002: bad input to the fusion step: missing"
        );
        assert_eq!(sunk, 2);
    }
}
