//! Where the estimated depth `d_t` of a data-set sequence comes from.
//!
//! - [`EstimatedDepth::Own`]: the data set's own estimate (ScanNet's sensor depth, a native
//!   `depth/`).
//! - [`EstimatedDepth::Folder`]: precomputed maps of any estimator, `DIR/<frame name>.EXT`
//!   with `EXT` one of `exr`, `npy`, `pfm`, `dpt` (float maps) or `png` (16-bit millimetres,
//!   depth only), holding depth, inverse depth or disparity (see [`DepthEncoding`]).
//! - [`EstimatedDepth::Simulated`]: the simulator of [`crate::synth::estimator`] applied to the
//!   ground truth, with a seed derived from the sequence and the frame, so the same frame always
//!   gets the same estimate.

use super::{check_size, DatasetFrame};
use crate::error::DataError;
use crate::formats::{exr, npy, pfm, png16, sintel};
use crate::synth::estimator::Estimator;
use crate::synth::rng::derive_seed;
use std::path::{Path, PathBuf};
use tcod_geometry::{is_valid_depth, DepthMap};

/// What the values of an estimated map mean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthEncoding {
    /// z-depth in metres.
    Depth,
    /// 1 / z-depth, in 1/metres.
    Inverse,
    /// Stereo disparity in pixels: `z = focal · baseline / disparity`.
    Disparity {
        /// The stereo baseline, metres.
        baseline: f64,
        /// The focal length, pixels.
        focal: f64,
    },
}

impl DepthEncoding {
    /// Checks the numbers of a disparity encoding.
    pub fn validate(&self) -> Result<(), String> {
        if let Self::Disparity { baseline, focal } = *self {
            if !(baseline.is_finite() && baseline > 0.0 && focal.is_finite() && focal > 0.0) {
                return Err(format!(
                    "disparity needs a positive baseline and focal length, got baseline {baseline} and focal {focal}"
                ));
            }
        }
        Ok(())
    }

    /// Converts a map to z-depth in metres; 0, negative and non-finite values become 0.
    pub fn to_depth(&self, map: &DepthMap) -> DepthMap {
        map.map(|&v| {
            if !is_valid_depth(v) {
                return 0.0;
            }
            let z = match *self {
                Self::Depth => v,
                Self::Inverse => 1.0 / v,
                Self::Disparity { baseline, focal } => (focal * baseline / v as f64) as f32,
            };
            if is_valid_depth(z) {
                z
            } else {
                0.0
            }
        })
    }
}

/// The extensions a folder of estimated maps may use, in the order they are looked for.
pub const ESTIMATED_EXTENSIONS: [&str; 5] = ["exr", "npy", "pfm", "dpt", "png"];

/// A folder of precomputed estimated maps, matched by frame name.
#[derive(Clone, Debug, PartialEq)]
pub struct EstimatedFolder {
    /// The folder of `<frame name>.EXT` maps.
    pub dir: PathBuf,
    /// What the maps' values mean.
    pub encoding: DepthEncoding,
}

impl EstimatedFolder {
    /// The folder `dir` of maps in `encoding`; fails unless `dir` is a folder and the
    /// encoding's numbers are valid.
    pub fn new(dir: impl Into<PathBuf>, encoding: DepthEncoding) -> Result<Self, DataError> {
        let dir = dir.into();
        super::require_dir(&dir, "estimated-depth")?;
        encoding
            .validate()
            .map_err(|reason| DataError::invalid(&dir, reason))?;
        Ok(Self { dir, encoding })
    }

    /// The file of frame `name`: exactly one `<name>.EXT` must exist.
    pub fn path(&self, name: &str) -> Result<PathBuf, DataError> {
        let found: Vec<PathBuf> = ESTIMATED_EXTENSIONS
            .iter()
            .map(|ext| self.dir.join(format!("{name}.{ext}")))
            // Any entry under the name: a link to a device is read and refused as such.
            .filter(|p| std::fs::symlink_metadata(p).is_ok())
            .collect();
        match found.as_slice() {
            [one] => Ok(one.clone()),
            [] => Err(DataError::invalid(
                &self.dir,
                format!(
                    "no estimated depth for frame {name:?} (looked for {name}.{{{}}})",
                    ESTIMATED_EXTENSIONS.join(",")
                ),
            )),
            several => Err(DataError::invalid(
                &self.dir,
                format!("several estimated maps for frame {name:?}: {several:?}; keep one"),
            )),
        }
    }

    /// Every frame name without a map (for the summary before a long job).
    pub fn missing(&self, names: &[&str]) -> Vec<String> {
        names
            .iter()
            .filter(|n| self.path(n).is_err())
            .map(|n| n.to_string())
            .collect()
    }

    /// The depth of frame `name`, checked against `size`.
    pub fn read(&self, name: &str, size: (usize, usize)) -> Result<DepthMap, DataError> {
        let path = self.path(name)?;
        let raw = read_float_map(&path, self.encoding)?;
        Ok(self.encoding.to_depth(&check_size(&path, raw, size)?))
    }
}

/// Reads a one-channel float map in any supported format.
fn read_float_map(path: &Path, encoding: DepthEncoding) -> Result<DepthMap, DataError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase();
    let map = match ext.as_str() {
        "exr" => exr::read_exr(path)?,
        "npy" => npy::read_npy(path)?,
        "pfm" => pfm::read_pfm(path)?,
        "dpt" => sintel::read_dpt(path)?,
        "png" if encoding == DepthEncoding::Depth => png16::read_png16_depth(path)?,
        "png" => {
            return Err(DataError::unsupported(
                path,
                "16-bit PNG maps hold millimetres of depth; give disparity or inverse depth as .pfm, .npy, .exr or .dpt",
            ))
        }
        _ => {
            return Err(DataError::unsupported(
                path,
                "estimated maps end in .exr, .npy, .pfm, .dpt or .png",
            ))
        }
    };
    if map.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("an estimated map has one channel, got {}", map.channels()),
        ));
    }
    Ok(map)
}

/// The source of `d_t`.
#[derive(Clone, Debug)]
pub enum EstimatedDepth {
    /// The data set's own estimate (ScanNet's sensor, a native `depth/`).
    Own,
    /// Precomputed maps in a folder, matched by frame name.
    Folder(EstimatedFolder),
    /// The simulator applied to the ground truth; `seed` is mixed with the frame index.
    Simulated {
        /// The simulated estimator.
        estimator: Estimator,
        /// The sequence's seed.
        seed: u64,
    },
}

impl EstimatedDepth {
    /// A simulator by its preset name (`stereo` or `mono`).
    pub fn simulator(name: &str, seed: u64) -> Result<Self, String> {
        Estimator::preset(name)
            .map(|estimator| Self::Simulated { estimator, seed })
            .ok_or_else(|| format!("unknown estimator {name:?}: choose stereo or mono"))
    }

    /// Where the depth comes from, in words, for the summary.
    pub fn describe(&self) -> String {
        match self {
            Self::Own => "the data set's own depth".into(),
            Self::Folder(folder) => format!("maps in {}", folder.dir.display()),
            Self::Simulated { estimator, .. } => {
                format!(
                    "the {} simulator applied to the ground truth",
                    estimator.name()
                )
            }
        }
    }

    /// `d_t` of frame `index` (named `name`) of `frame`; `source` names the sequence in
    /// errors.
    pub fn depth_for(
        &self,
        source: &Path,
        name: &str,
        index: usize,
        frame: &DatasetFrame,
        size: (usize, usize),
    ) -> Result<DepthMap, DataError> {
        match self {
            Self::Own => frame.depth.clone().ok_or_else(|| {
                DataError::invalid(
                    source,
                    format!(
                        "frame {name:?} has no estimated depth of its own: give a folder of maps (--estimated DIR) or a simulator (--estimator stereo|mono)"
                    ),
                )
            }),
            Self::Folder(folder) => folder.read(name, size),
            Self::Simulated { estimator, seed } => {
                let gt = frame.gt.as_ref().ok_or_else(|| {
                    DataError::invalid(
                        source,
                        format!("frame {name:?} has no ground truth for the simulator to start from"),
                    )
                })?;
                Ok(estimator.simulate(gt, derive_seed(*seed, &[index as u64])))
            }
        }
    }
}
