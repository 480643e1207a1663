//! Writing a data-set sequence as a native sequence folder (what `tcod convert` does).

use super::estimated::EstimatedDepth;
use super::DatasetSequence;
use crate::error::DataError;
use crate::formats::DepthFormat;
use crate::sequence::{FrameData, Sequence, SequenceWriter};
use indicatif::ProgressBar;
use std::path::Path;

/// Writes every frame of `sequence` to `out` with `d_t` from `estimated`; ground truth and flow
/// go along where the data set has them. `progress` advances once per frame.
pub fn write_native(
    sequence: &dyn DatasetSequence,
    estimated: &EstimatedDepth,
    out: &Path,
    depth_format: DepthFormat,
    progress: &ProgressBar,
) -> Result<Sequence, DataError> {
    let (width, height) = sequence.size();
    let mut writer =
        SequenceWriter::create(out, width, height, sequence.intrinsics(), depth_format)?;
    let source = Path::new(&sequence.summary().description).to_path_buf();
    for index in 0..sequence.frame_count() {
        let name = sequence.frame_name(index).to_string();
        let frame = sequence.read_frame(index)?;
        let depth = estimated.depth_for(&source, &name, index, &frame, (width, height))?;
        let rgb = frame.rgb.map(|&v| v as f32 / 255.0);
        let last = index + 1 == sequence.frame_count();
        writer.write_frame(FrameData {
            name: &name,
            pose: sequence.pose(index),
            rgb: &rgb,
            depth: &depth,
            gt: frame.gt.as_ref(),
            flow: if last { None } else { frame.flow.as_ref() },
            dynamic: None,
        })?;
        progress.inc(1);
    }
    writer.finish()
}
