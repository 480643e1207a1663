//! Sequence-level scoring: every metric of docs/method.md §5 over one prediction of one sequence.
//!
//! Frames are read one at a time through a [`FrameSource`] (so long sequences never sit in
//! memory at once), aligned to the ground truth if asked, and scored pair by pair. OPW and RTC
//! use the source's ground-truth flow when it has one for every pair, else TV-L1 on the colour
//! frames; TCM always uses TV-L1 between depth maps. The [`Report`] says which was used. TAE
//! ([`crate::tae`]) fits its own alignment over the whole sequence, so it takes a second pass
//! over the frames once the first has fitted it.

use crate::align::{align_to_truth, Alignment};
use crate::frames::{EvalError, EvalFrame, FrameSource};
use crate::masks::DepthLimits;
use crate::optical_flow::{estimate_flow, to_grey, TvL1Params, METHOD};
use crate::spatial::SpatialAccumulator;
use crate::tae::{tae_over_pairs, TaeFitAccumulator};
use crate::temporal::{
    depth_pair_as_intensity, mean_over_pairs, pose_induced_flow, temporal_change_consistency,
    temporal_motion_consistency, warp_consistency,
};
use serde::{Deserialize, Serialize};
use tcod_geometry::{DepthMap, Image};

/// How to score.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EvalOptions {
    pub alignment: Alignment,
    pub limits: DepthLimits,
    pub flow: TvL1Params,
}

/// The scores of one prediction of one sequence (JSON keys as in the paper's tables).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub frames: usize,
    /// Frames with at least one pixel where prediction and ground truth are both valid.
    #[serde(default)]
    pub scored_frames: usize,
    /// Of the pixels with valid ground truth (within the depth limit), the fraction whose
    /// prediction is valid too: the pixels the spatial metrics score.
    #[serde(default)]
    pub scored_pixel_fraction: f64,
    /// Frames with no scored pixel (an all-NaN or all-zero prediction, say): they drop out of
    /// the spatial metrics, and the pairs they are in score only where the prediction is valid.
    #[serde(default)]
    pub skipped_frames: Vec<String>,
    pub opw: f64,
    pub sc: f64,
    pub rtc: f64,
    pub tcc: f64,
    pub tcm: f64,
    pub sd_l1: f64,
    pub rae: f64,
    pub rms: f64,
    pub rms_log: f64,
    pub d1: f64,
    pub d2: f64,
    pub d3: f64,
    /// Video Depth Anything's temporal alignment error (percent; see [`crate::tae`]), with its
    /// own sequence-wide alignment; `None` when some frame pair has nothing to compare.
    #[serde(default)]
    pub tae: Option<f64>,
    /// "ground-truth" or "estimated (TV-L1)": the flow OPW and RTC warp along.
    pub flow_source: String,
    /// The flow estimator TCM runs between depth maps.
    pub tcm_flow: String,
    /// "none", "scale" or "scale-shift".
    pub alignment: String,
    /// The depth limit applied, if any.
    pub max_depth: Option<f32>,
}

/// The metric names in table order, with whether higher is better.
pub const METRICS: [(&str, bool); 13] = [
    ("opw", false),
    ("sc", false),
    ("rtc", true),
    ("tcm", true),
    ("tcc", true),
    ("sd_l1", false),
    ("rae", false),
    ("rms", false),
    ("rms_log", false),
    ("d1", true),
    ("d2", true),
    ("d3", true),
    ("tae", false),
];

impl Report {
    /// The value of a metric by its key in [`METRICS`]; `None` for an unknown key or an
    /// undefined TAE.
    pub fn metric(&self, key: &str) -> Option<f64> {
        Some(match key {
            "tae" => return self.tae,
            "opw" => self.opw,
            "sc" => self.sc,
            "rtc" => self.rtc,
            "tcc" => self.tcc,
            "tcm" => self.tcm,
            "sd_l1" => self.sd_l1,
            "rae" => self.rae,
            "rms" => self.rms,
            "rms_log" => self.rms_log,
            "d1" => self.d1,
            "d2" => self.d2,
            "d3" => self.d3,
            _ => return None,
        })
    }
}

/// A frame after checks and alignment.
struct Prepared {
    frame: EvalFrame,
}

fn shape(image: &Image<f32>) -> (usize, usize, usize) {
    (image.width(), image.height(), image.channels())
}

fn prepare(
    frame: EvalFrame,
    size: (usize, usize),
    options: &EvalOptions,
) -> Result<Prepared, EvalError> {
    let (w, h) = size;
    let check = |what: &'static str, image: &Image<f32>, channels: usize| {
        if shape(image) != (w, h, channels) {
            return Err(EvalError::Shape {
                frame: frame.name.clone(),
                what,
                expected: (w, h, channels),
                found: shape(image),
            });
        }
        Ok(())
    };
    check("the colour image", &frame.colour, 3)?;
    check("the prediction", &frame.prediction, 1)?;
    check("the ground truth", &frame.truth, 1)?;
    if let Some(flow) = &frame.flow {
        check("the optical flow", flow, 2)?;
    }
    let (prediction, _) = align_to_truth(
        &frame.prediction,
        &frame.truth,
        options.alignment,
        &options.limits,
    )
    .map_err(|error| EvalError::Align {
        frame: frame.name.clone(),
        error,
    })?;
    Ok(Prepared {
        frame: EvalFrame {
            prediction,
            ..frame
        },
    })
}

/// How much of the ground truth a prediction covers, frame by frame.
#[derive(Default)]
struct Coverage {
    scored: usize,
    truth: usize,
    skipped: Vec<String>,
}

impl Coverage {
    fn add(&mut self, frame: &EvalFrame, limits: &DepthLimits) {
        let truth = frame.truth.data();
        let prediction = frame.prediction.data();
        let valid_truth = truth.iter().filter(|&&t| limits.accepts_truth(t)).count();
        let scored = truth
            .iter()
            .zip(prediction)
            .filter(|&(&t, &p)| limits.accepts_truth(t) && limits.accepts_prediction(p))
            .count();
        if scored == 0 {
            self.skipped.push(frame.name.clone());
        }
        self.scored += scored;
        self.truth += valid_truth;
    }
}

/// Scores a sequence. `progress(done, total)` is called after each frame.
pub fn evaluate(
    source: &dyn FrameSource,
    options: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Report, EvalError> {
    let n = source.frame_count();
    if n < 2 {
        return Err(EvalError::TooFewFrames(n));
    }
    let intrinsics = source.intrinsics();
    let use_truth_flow = source.has_flow();
    let limits = &options.limits;
    let mut spatial = SpatialAccumulator::new();
    let (mut opw, mut rtc, mut sc, mut tcc, mut tcm) = (vec![], vec![], vec![], vec![], vec![]);
    let mut tae_fit = TaeFitAccumulator::default();
    let first = source.frame(0)?;
    let size = first.colour.size();
    tae_fit.add_frame(&first.prediction, &first.truth, limits);
    let mut previous = prepare(first, size, options)?;
    let mut coverage = Coverage::default();
    coverage.add(&previous.frame, limits);
    spatial.add_frame(&previous.frame.prediction, &previous.frame.truth, limits);
    progress(1, n);
    for index in 1..n {
        let frame = source.frame(index)?;
        tae_fit.add_frame(&frame.prediction, &frame.truth, limits);
        let current = prepare(frame, size, options)?;
        let (a, b) = (&previous.frame, &current.frame);
        let pair = format!("{}→{}", a.name, b.name);
        let flow_error = |error| EvalError::Flow {
            frame: pair.clone(),
            error,
        };
        let ssim_error = |error| EvalError::Ssim {
            frame: pair.clone(),
            error,
        };
        let flow = match (&a.flow, use_truth_flow) {
            (Some(flow), true) => flow.clone(),
            _ => estimate_flow(&to_grey(&a.colour), &to_grey(&b.colour), &options.flow)
                .map_err(flow_error)?,
        };
        if let Some(stats) = warp_consistency(
            &a.prediction,
            &b.prediction,
            &a.colour,
            &b.colour,
            &flow,
            Some(&a.truth),
            limits,
        ) {
            opw.push(stats.mean_abs_change);
            rtc.push(stats.consistent_fraction);
        }
        let induced = pose_induced_flow(&a.prediction, &intrinsics, &a.pose, &b.pose);
        if let Some(stats) = warp_consistency(
            &a.prediction,
            &b.prediction,
            &a.colour,
            &b.colour,
            &induced,
            Some(&a.truth),
            limits,
        ) {
            sc.push(stats.mean_abs_change);
        }
        tcc.push(
            temporal_change_consistency(&a.prediction, &b.prediction, &a.truth, &b.truth, limits)
                .map_err(ssim_error)?,
        );
        let depth_flow = |first: &DepthMap, second: &DepthMap| {
            let (i0, i1) = depth_pair_as_intensity(first, second, limits);
            estimate_flow(&i0, &i1, &options.flow)
        };
        let (predicted_motion, true_motion) = rayon::join(
            || depth_flow(&a.prediction, &b.prediction),
            || depth_flow(&a.truth, &b.truth),
        );
        tcm.push(
            temporal_motion_consistency(
                &predicted_motion.map_err(flow_error)?,
                &true_motion.map_err(flow_error)?,
            )
            .map_err(ssim_error)?,
        );
        coverage.add(b, limits);
        spatial.add_frame(&b.prediction, &b.truth, limits);
        previous = current;
        progress(index + 1, n);
    }
    let spatial = spatial.finish().ok_or(EvalError::NoValidPixels)?;
    let tae = match tae_fit.finish(limits) {
        Some(fit) => tae_over_pairs(source, &fit)?,
        None => None,
    };
    let empty = |metric| EvalError::EmptyMask { metric };
    Ok(Report {
        frames: n,
        scored_frames: n - coverage.skipped.len(),
        scored_pixel_fraction: coverage.scored as f64 / coverage.truth.max(1) as f64,
        skipped_frames: coverage.skipped,
        opw: mean_over_pairs(&opw).ok_or(empty("OPW"))?,
        sc: mean_over_pairs(&sc).ok_or(empty("SC"))?,
        rtc: mean_over_pairs(&rtc).ok_or(empty("RTC"))?,
        tcc: mean_over_pairs(&tcc).expect("n ≥ 2 gives a pair"),
        tcm: mean_over_pairs(&tcm).expect("n ≥ 2 gives a pair"),
        // With a single scored frame the spread over frames is undefined; report 0 spread.
        sd_l1: spatial.sd_l1.unwrap_or(0.0),
        rae: spatial.rae,
        rms: spatial.rms,
        rms_log: spatial.rms_log,
        d1: spatial.d1,
        d2: spatial.d2,
        d3: spatial.d3,
        tae,
        flow_source: if use_truth_flow {
            "ground-truth".into()
        } else {
            format!("estimated ({METHOD})")
        },
        tcm_flow: METHOD.into(),
        alignment: options.alignment.name().into(),
        max_depth: limits.max_depth,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::InMemoryFrames;
    use tcod_geometry::{Intrinsics, Pose};

    const W: usize = 40;
    const H: usize = 32;
    /// Image-space motion of the scene per frame (pixels, leftwards).
    const SPEED: f64 = 1.25;

    /// Linear along x, the direction of motion, so bilinear warps along the exact flow are
    /// exact too.
    fn scene_depth(x: f64, y: f64) -> f32 {
        (2.0 + 0.03 * x + 0.3 * (0.4 * y).sin()) as f32
    }

    /// Low contrast, so that the identity-pose warp of SC still passes the colour test and SC
    /// is defined; it does not hide the motion from the flow estimator.
    fn scene_colour(x: f64, y: f64, c: usize) -> f32 {
        (0.5 + 0.03 * (0.4 * x + 0.3 * y + c as f64).sin()) as f32
    }

    /// A scene that slides left by SPEED px per frame, with its exact flow.
    fn sliding(frames: usize, prediction: impl Fn(usize, f32) -> f32) -> InMemoryFrames {
        let frames = (0..frames)
            .map(|t| {
                let offset = SPEED * t as f64;
                let truth =
                    Image::from_fn(W, H, 1, |x, y, _| scene_depth(x as f64 + offset, y as f64));
                EvalFrame {
                    name: format!("{t:06}"),
                    colour: Image::from_fn(W, H, 3, |x, y, c| {
                        scene_colour(x as f64 + offset, y as f64, c)
                    }),
                    prediction: truth.map(|&g| prediction(t, g)),
                    truth,
                    flow: Some(Image::from_fn(W, H, 2, |_, _, c| {
                        if c == 0 {
                            -SPEED as f32
                        } else {
                            0.0
                        }
                    })),
                    pose: Pose::identity(),
                }
            })
            .collect();
        InMemoryFrames {
            intrinsics: Intrinsics::new(40.0, 40.0, 19.5, 15.5).unwrap(),
            frames,
        }
    }

    fn run(source: &InMemoryFrames, options: &EvalOptions) -> Report {
        evaluate(source, options, &mut |_, _| {}).unwrap()
    }

    #[test]
    fn ground_truth_against_itself_is_perfect() {
        let report = run(&sliding(4, |_, g| g), &EvalOptions::default());
        assert!(report.opw < 1e-5, "{report:?}");
        assert_eq!(report.rtc, 1.0);
        assert!((report.tcc - 1.0).abs() < 1e-9);
        assert!((report.tcm - 1.0).abs() < 1e-9);
        assert_eq!((report.rae, report.rms, report.sd_l1), (0.0, 0.0, 0.0));
        assert_eq!(report.flow_source, "ground-truth");
        assert_eq!(report.frames, 4);
    }

    #[test]
    fn a_constant_offset_is_temporally_perfect_but_spatially_wrong() {
        let report = run(&sliding(3, |_, g| g + 0.1), &EvalOptions::default());
        assert!(report.opw < 1e-5, "{report:?}");
        assert!((report.tcc - 1.0).abs() < 1e-6);
        assert!((report.rms - 0.1).abs() < 1e-5);
        // RAE = mean of 0.1/g over the pooled truth of all frames.
        let source = sliding(3, |_, g| g);
        let (sum, count) = source
            .frames
            .iter()
            .flat_map(|f| f.truth.data())
            .fold((0.0, 0), |(s, c), &g| (s + 0.1 / g as f64, c + 1));
        assert!((report.rae - sum / count as f64).abs() < 1e-6);
        assert!(report.sd_l1 < 1e-6);
    }

    #[test]
    fn flicker_is_measured_and_alignment_removes_a_per_frame_scale() {
        // Every other frame 5 % too far: OPW is 5 % of the depth, no pixel is within τ.
        let flicker = sliding(3, |t, g| if t % 2 == 1 { g * 1.05 } else { g });
        let report = run(&flicker, &EvalOptions::default());
        assert_eq!(report.rtc, 0.0);
        let mean_truth = flicker.frames[0]
            .truth
            .data()
            .iter()
            .map(|&g| g as f64)
            .sum::<f64>()
            / (W * H) as f64;
        assert!(
            (report.opw / (0.05 * mean_truth) - 1.0).abs() < 0.03,
            "{report:?}"
        );
        assert!(report.sd_l1 > 0.0);
        // A per-frame scale in inverse depth is exactly what alignment undoes.
        let options = EvalOptions {
            alignment: Alignment::Scale,
            ..EvalOptions::default()
        };
        let aligned = run(&flicker, &options);
        assert!(aligned.opw < 1e-4 && aligned.rms < 1e-4, "{aligned:?}");
        assert_eq!(aligned.alignment, "scale");
    }

    #[test]
    fn without_flow_the_colour_frames_give_it() {
        let mut source = wall();
        for frame in &mut source.frames {
            frame.prediction = frame
                .prediction
                .map(|&d| d + 0.05 * (frame.name.parse::<f32>().unwrap()));
        }
        let with_flow = run(&source, &EvalOptions::default());
        source.frames[0].flow = None;
        assert!(!source.has_flow());
        let report = run(&source, &EvalOptions::default());
        assert_eq!(report.flow_source, "estimated (TV-L1)");
        assert!(
            (report.opw - 0.05).abs() < 1e-4 && (with_flow.opw - 0.05).abs() < 1e-6,
            "{report:?}"
        );
        assert!(report.rtc == 0.0 && with_flow.rtc == 0.0);
    }

    /// A textured wall at 2 m, the camera moving 5 cm right per frame: the wall slides
    /// fx·0.05/2 = 1 px left per frame, which the poses explain exactly.
    fn wall() -> InMemoryFrames {
        let k = Intrinsics::new(40.0, 40.0, 19.5, 15.5).unwrap();
        let frames = (0..3)
            .map(|t| {
                let shift = t as f64;
                let truth = Image::filled(W, H, 1, 2.0f32);
                EvalFrame {
                    name: format!("{t}"),
                    colour: Image::from_fn(W, H, 3, |x, y, c| {
                        (0.5 + 0.3 * (0.4 * (x as f64 + shift) + 0.3 * y as f64 + c as f64).sin())
                            as f32
                    }),
                    prediction: truth.clone(),
                    truth,
                    flow: Some(Image::from_fn(
                        W,
                        H,
                        2,
                        |_, _, c| if c == 0 { -1.0 } else { 0.0 },
                    )),
                    pose: Pose::from_rotation_translation(
                        nalgebra::Matrix3::identity(),
                        nalgebra::Vector3::new(-0.05 * shift, 0.0, 0.0),
                    ),
                }
            })
            .collect();
        InMemoryFrames {
            intrinsics: k,
            frames,
        }
    }

    #[test]
    fn sc_follows_the_poses() {
        let report = run(&wall(), &EvalOptions::default());
        assert!(report.sc < 1e-6 && report.opw < 1e-6, "{report:?}");
        // With the wrong poses (a static camera), the high-contrast texture fails the colour
        // test everywhere and SC has nothing to score.
        let mut frozen = sliding(2, |_, g| g);
        for frame in &mut frozen.frames {
            frame.colour =
                Image::from_fn(W, H, 3, |x, _, c| if (x + c) % 2 == 0 { 0.0 } else { 1.0 });
        }
        assert!(matches!(
            evaluate(&frozen, &EvalOptions::default(), &mut |_, _| {}),
            Err(EvalError::EmptyMask { metric: "OPW" })
        ));
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let mut source = sliding(3, |_, g| g);
        source.frames[1].truth = Image::new(W, H - 1, 1);
        let error = evaluate(&source, &EvalOptions::default(), &mut |_, _| {}).unwrap_err();
        assert!(
            matches!(&error, EvalError::Shape { frame, what: "the ground truth", .. } if frame == "000001"),
            "{error}"
        );
        let one = sliding(1, |_, g| g);
        assert!(matches!(
            evaluate(&one, &EvalOptions::default(), &mut |_, _| {}),
            Err(EvalError::TooFewFrames(1))
        ));
        let empty = sliding(2, |_, _| 0.0);
        assert!(matches!(
            evaluate(&empty, &EvalOptions::default(), &mut |_, _| {}),
            Err(EvalError::NoValidPixels)
        ));
    }
}
