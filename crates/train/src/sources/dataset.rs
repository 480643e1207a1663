//! Data sets as training sources (`[[data.sources]]` of a recipe): FlyingThings3D, MPI Sintel,
//! ScanNet and COLMAP read in their published layouts, and native folders, each frame with its
//! estimated depth `d_t` from the data set, a folder of maps or the simulator.
//!
//! ```toml
//! [[data.sources]]
//! kind = "flyingthings3d"      # native | blender | flyingthings3d | sintel | scannet | colmap
//! root = "/data/FlyingThings3D"
//! split = "TRAIN"              # FlyingThings3D: TRAIN (default) or TEST
//! # scene = "A/0000"           # one scene; default: every scene of the split (Sintel: all)
//! pass = "clean"               # FlyingThings3D default clean, Sintel default final
//! camera = "left"              # left (default), right, or both (FlyingThings3D)
//! estimator = "stereo"         # the simulator ("stereo", "mono"), "sgm" (tcod's matcher on the
//!                              # stereo pairs, cached in RUN/sgm-cache), or estimated = "DIR"
//!                              # (+ inverse, or baseline & focal)
//! # dataset_focal = 450        # FlyingThings3D's focal length (1050 px; 450 for Driving's 15 mm)
//! ```
//! `root` (alias `path`) is the data set root for FlyingThings3D and Sintel, the scene folder
//! for ScanNet and COLMAP, and a native sequence folder or a glob of them for `native` and
//! `blender`. `blender` is a native folder written by `datasets/blender/render.py` (rgb,
//! ground truth, poses, intrinsics, no `depth/`) with `estimator` defaulting to `stereo`.
//! A folder of estimated maps mirrors the data set: `DIR/TRAIN/A/0000/left/0006.npy` for
//! FlyingThings3D, `DIR/alley_1/frame_0001.npy` for Sintel, `DIR/<frame>.npy` otherwise.
//! `validation = true` holds the source's sequences out for validation.
//!
//! A COLMAP dense workspace takes `depth_maps = "geometric"` (default) or `"photometric"`.
//! `align = "sparse"` scales each frame's estimate to the sparse points it observes (the COLMAP
//! model's tracks, or `points = "FILE"` in world coordinates), with `min_points` (10),
//! `below_min = "keep"|"drop"` and `smooth` (0) as in `tcod convert --align sparse`.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use tcod_data::datasets::colmap::{Colmap, ColmapOptions, DenseMaps};
use tcod_data::datasets::estimated::{DepthEncoding, EstimatedDepth, EstimatedFolder};
use tcod_data::datasets::flyingthings3d::{self, FlyingThings3D, FlyingThingsOptions};
use tcod_data::datasets::native::NativeFolder;
use tcod_data::datasets::scannet::{ScanNet, ScanNetOptions};
use tcod_data::datasets::sintel::{self, Camera, Pass, Sintel};
use tcod_data::datasets::sparse_alignment::{
    BelowMinimum, SparseAlignOptions, SparsePoints, SparselyAligned,
};
use tcod_data::datasets::DatasetSequence;
use tcod_data::synth::rng::{derive_seed, tag};
use tcod_geometry::Intrinsics;

use super::sequence::{expand_sequence_paths, FrameCache, SequenceSource, TrainingFrame};
use crate::samples::SampleError;

/// What kind of data a `[[data.sources]]` entry names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    Native,
    Blender,
    Flyingthings3d,
    Sintel,
    Scannet,
    Colmap,
}

/// One `[[data.sources]]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceConfig {
    pub kind: SourceKind,
    #[serde(alias = "path")]
    pub root: PathBuf,
    /// FlyingThings3D: `TRAIN` (default) or `TEST`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<String>,
    /// One scene (`A/0000` or `TRAIN/A/0000`; a Sintel scene name); default every scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    /// `clean` or `final`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pass: Option<String>,
    /// `left`, `right` or `both` (FlyingThings3D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    /// The simulator of `d_t`, `stereo` or `mono`; or `sgm`, tcod's semi-global matcher on the
    /// data set's stereo pairs (flyingthings3d, sintel), computed once into the run folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<String>,
    /// A folder of precomputed estimated maps (see the module docs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimated: Option<PathBuf>,
    /// The maps of `estimated` are inverse depth.
    #[serde(default)]
    pub inverse: bool,
    /// The maps of `estimated` are disparities: their stereo baseline (metres) and focal length
    /// (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal: Option<f64>,
    /// FlyingThings3D's focal length in pixels: 1050 (35 mm), 450 for the 15 mm Driving subset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_focal: Option<f64>,
    /// Seeds the simulator (mixed with each sequence's name).
    #[serde(default)]
    pub seed: u64,
    /// Hold this source's sequences out for validation.
    #[serde(default)]
    pub validation: bool,
    /// COLMAP dense workspace: which depth maps (`geometric`, the default, or `photometric`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_maps: Option<DenseMaps>,
    /// `sparse`: scale and shift each frame's estimate to its sparse points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub align: Option<String>,
    /// `align = "sparse"`: a world-coordinate point file instead of the COLMAP tracks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<PathBuf>,
    /// `align = "sparse"`: the fewest points a frame's fit rests on (10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_points: Option<usize>,
    /// `align = "sparse"`: frames with fewer points are kept unscaled (`keep`) or dropped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub below_min: Option<BelowMinimum>,
    /// `align = "sparse"`: half-width of a moving median of the fits over frames (0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smooth: Option<usize>,
    /// Where `estimator = "sgm"` keeps the matcher's maps (`RUN/sgm-cache`, set by the run, not
    /// the recipe), so they are computed once and never written into the data set.
    #[serde(skip)]
    pub sgm_cache: Option<PathBuf>,
}

impl SourceConfig {
    /// Checks the fields that do not need the files; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let kind = format!("{:?}", self.kind).to_lowercase();
        let field = |name: &str| format!("data.sources ({kind}, {}): {name}", self.root.display());
        if let Some(pass) = &self.pass {
            Pass::parse(pass).map_err(|e| format!("{}: {e}", field("pass")))?;
        }
        if let Some(camera) = &self.camera {
            if !(camera == "both" && self.kind == SourceKind::Flyingthings3d) {
                Camera::parse(camera).map_err(|e| {
                    format!("{}: {e} (or both, for FlyingThings3D)", field("camera"))
                })?;
            }
        }
        if let Some(split) = &self.split {
            if self.kind != SourceKind::Flyingthings3d
                || !matches!(split.as_str(), "TRAIN" | "TEST")
            {
                return Err(format!(
                    "{}: TRAIN or TEST, for flyingthings3d only",
                    field("split")
                ));
            }
        }
        if let Some(focal) = self.dataset_focal {
            if self.kind != SourceKind::Flyingthings3d || !(focal.is_finite() && focal > 0.0) {
                return Err(format!(
                    "{}: a positive focal length in pixels, for flyingthings3d only",
                    field("dataset_focal")
                ));
            }
        }
        match self.estimator.as_deref() {
            Some(SGM) => {
                if !matches!(self.kind, SourceKind::Flyingthings3d | SourceKind::Sintel) {
                    return Err(format!(
                        "{}: \"sgm\" matches the stereo pairs of flyingthings3d or sintel; for native stereo sequences run `tcod stereo` and train on its output",
                        field("estimator")
                    ));
                }
                if self.camera.as_deref().is_some_and(|c| c != "left") {
                    return Err(format!(
                        "{}: \"sgm\" gives the left camera's depth: camera = \"left\"",
                        field("estimator")
                    ));
                }
            }
            Some(name) => {
                EstimatedDepth::simulator(name, 0)
                    .map_err(|e| format!("{}: {e}", field("estimator")))?;
            }
            None => {}
        }
        if self.estimator.is_some() && self.estimated.is_some() {
            return Err(format!(
                "{}: give estimator or estimated, not both",
                field("estimator")
            ));
        }
        let disparity = self.baseline.is_some() || self.focal.is_some();
        if disparity && (self.baseline.is_none() || self.focal.is_none()) {
            return Err(format!(
                "{}: disparity maps need both baseline and focal",
                field("baseline")
            ));
        }
        if (disparity || self.inverse) && self.estimated.is_none() {
            return Err(format!(
                "{}: inverse, baseline and focal describe the maps of `estimated`",
                field("estimated")
            ));
        }
        if disparity && self.inverse {
            return Err(format!(
                "{}: maps are disparity or inverse depth, not both",
                field("inverse")
            ));
        }
        self.encoding()
            .validate()
            .map_err(|e| format!("{}: {e}", field("baseline")))?;
        if self.depth_maps.is_some() && self.kind != SourceKind::Colmap {
            return Err(format!(
                "{}: for colmap dense workspaces only",
                field("depth_maps")
            ));
        }
        match self.align.as_deref() {
            None => {
                let sparse_only = self.points.is_some()
                    || self.min_points.is_some()
                    || self.below_min.is_some()
                    || self.smooth.is_some();
                if sparse_only {
                    return Err(format!(
                        "{}: points, min_points, below_min and smooth need align = \"sparse\"",
                        field("align")
                    ));
                }
            }
            Some("sparse") => {
                if self.estimator.is_some() {
                    return Err(format!(
                        "{}: sparse alignment scales an estimate without ground truth; the simulator makes one from it: give estimated = \"DIR\"",
                        field("align")
                    ));
                }
                if self.points.is_none() && self.kind != SourceKind::Colmap {
                    return Err(format!(
                        "{}: only colmap has sparse points of its own: give points = \"FILE\"",
                        field("points")
                    ));
                }
            }
            Some(other) => {
                return Err(format!("{}: {other:?} is not \"sparse\"", field("align")));
            }
        }
        let needs_estimate = matches!(self.kind, SourceKind::Flyingthings3d | SourceKind::Sintel);
        if needs_estimate && self.estimator.is_none() && self.estimated.is_none() {
            return Err(format!(
                "{}: {kind} has no estimated depth of its own: set estimator = \"stereo\" (or \"mono\"), or estimated = \"DIR\"",
                field("estimator")
            ));
        }
        Ok(())
    }

    fn encoding(&self) -> DepthEncoding {
        match (self.baseline, self.focal) {
            (Some(baseline), Some(focal)) => DepthEncoding::Disparity { baseline, focal },
            _ if self.inverse => DepthEncoding::Inverse,
            _ => DepthEncoding::Depth,
        }
    }

    /// The source of `d_t` of the sequence `name`, whose maps (if any) are in `relative` under
    /// `estimated`.
    fn estimated_depth(&self, name: &str, relative: &Path) -> Result<EstimatedDepth, SampleError> {
        let estimator = self.estimator.clone().or_else(|| {
            (self.kind == SourceKind::Blender && self.estimated.is_none()).then(|| "stereo".into())
        });
        if estimator.as_deref() == Some(SGM) {
            return self.matcher_depth(relative).map(EstimatedDepth::Folder);
        }
        if let Some(estimator) = estimator {
            return EstimatedDepth::simulator(&estimator, derive_seed(self.seed, &[tag(name)]))
                .map_err(SampleError::Config);
        }
        match &self.estimated {
            Some(dir) => Ok(EstimatedDepth::Folder(EstimatedFolder::new(
                dir.join(relative),
                self.encoding(),
            )?)),
            None => Ok(EstimatedDepth::Own),
        }
    }
}

/// The estimator name of tcod's semi-global matcher.
const SGM: &str = "sgm";

/// Disparities the matcher searches per data set (their nearest objects).
const SGM_RANGE_FLYINGTHINGS: usize = 256;
const SGM_RANGE_SINTEL: usize = 160;

/// Marks a cache folder whose every map is written.
const SGM_COMPLETE: &str = "complete";

impl SourceConfig {
    /// The matcher's disparity maps of the scene at `relative` (its layout under the data set
    /// root), computed into the run's cache unless an earlier run left them complete.
    fn matcher_depth(&self, relative: &Path) -> Result<EstimatedFolder, SampleError> {
        use tcod_data::datasets::pairs::{flyingthings3d_pairs, sintel_pairs};
        let cache = self.sgm_cache.as_ref().ok_or_else(|| {
            SampleError::Config(
                "estimator = \"sgm\" caches the matcher's maps in a run folder: use it with tcod train"
                    .into(),
            )
        })?;
        let pass = |default: Pass| {
            self.pass
                .as_deref()
                .map_or(Ok(default), Pass::parse)
                .map_err(SampleError::Config)
        };
        let (pairs, range) = match self.kind {
            SourceKind::Flyingthings3d => {
                // `relative` is SPLIT/L/NNNN/left: the scene without its camera.
                let scene = relative
                    .parent()
                    .unwrap_or(relative)
                    .to_string_lossy()
                    .into_owned();
                let focal = self.dataset_focal.unwrap_or(flyingthings3d::FOCAL_35MM);
                (
                    flyingthings3d_pairs(&self.root, &scene, pass(Pass::Clean)?, focal)?,
                    SGM_RANGE_FLYINGTHINGS,
                )
            }
            _ => (
                sintel_pairs(&self.root, &relative.to_string_lossy(), pass(Pass::Final)?)?,
                SGM_RANGE_SINTEL,
            ),
        };
        let dir = cache.join(relative);
        let encoding = DepthEncoding::Disparity {
            baseline: pairs.baseline,
            focal: pairs.focal,
        };
        if dir.join(SGM_COMPLETE).is_file() {
            return Ok(EstimatedFolder::new(dir, encoding)?);
        }
        std::fs::create_dir_all(&dir).map_err(|e| tcod_data::DataError::io(&dir, e))?;
        eprintln!(
            "  stereo matcher: {} -> {}",
            pairs.description,
            dir.display()
        );
        let mut matcher = tcod_stereo::Matcher::new(tcod_stereo::Config::with_max_disparity(range));
        for frame in &pairs.frames {
            let left = tcod_data::formats::rgb::read_rgb8(&frame.left)?;
            let right = tcod_data::formats::rgb::read_rgb8(&frame.right)?;
            let disparity = matcher
                .match_pair(&left, &right)
                .map_err(|e| SampleError::Source {
                    source_name: pairs.description.clone(),
                    reason: format!(
                        "{} and {}: {e}",
                        frame.left.display(),
                        frame.right.display()
                    ),
                })?;
            tcod_data::formats::npy::write_npy(
                dir.join(format!("{}.npy", frame.name)),
                &disparity,
            )?;
        }
        let marker = dir.join(SGM_COMPLETE);
        std::fs::write(&marker, b"").map_err(|e| tcod_data::DataError::io(&marker, e))?;
        Ok(EstimatedFolder::new(dir, encoding)?)
    }
}

/// A data-set sequence as a training source, its frames kept in the run's frame cache.
pub struct DatasetSource {
    name: String,
    reader: Box<dyn DatasetSequence>,
    estimated: EstimatedDepth,
    cache: Arc<FrameCache>,
    id: usize,
}

impl DatasetSource {
    /// Wraps an opened reader; refuses one without ground truth or with fewer than 2 frames.
    pub fn new(
        reader: Box<dyn DatasetSequence>,
        estimated: EstimatedDepth,
        cache: Arc<FrameCache>,
    ) -> Result<Self, SampleError> {
        let name = reader.summary().description.clone();
        let refuse = |reason: &str| SampleError::Source {
            source_name: name.clone(),
            reason: reason.into(),
        };
        if !reader.has_gt() {
            return Err(refuse("has no ground-truth depth: training needs it"));
        }
        if reader.frame_count() < 2 {
            return Err(refuse(
                "has fewer than 2 frames: a sample needs a second frame for its prior",
            ));
        }
        if matches!(estimated, EstimatedDepth::Own) && !reader.summary().has_depth {
            return Err(refuse(
                "has no estimated depth of its own: name an estimator (estimator = \"stereo\") or a folder of maps (estimated = \"DIR\")",
            ));
        }
        if let EstimatedDepth::Folder(folder) = &estimated {
            let names: Vec<&str> = (0..reader.frame_count())
                .map(|i| reader.frame_name(i))
                .collect();
            let missing = folder.missing(&names);
            if !missing.is_empty() {
                return Err(refuse(&format!(
                    "{} of {} frames have no map in {}: {}",
                    missing.len(),
                    names.len(),
                    folder.dir.display(),
                    missing
                        .iter()
                        .take(5)
                        .cloned()
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        }
        Ok(Self {
            name,
            reader,
            estimated,
            id: cache.new_source(),
            cache,
        })
    }
}

impl SequenceSource for DatasetSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn frame_count(&self) -> usize {
        self.reader.frame_count()
    }

    fn size(&self) -> (usize, usize) {
        self.reader.size()
    }

    fn intrinsics(&self) -> Intrinsics {
        self.reader.intrinsics()
    }

    fn frame(&self, index: usize) -> Result<Arc<TrainingFrame>, SampleError> {
        if index >= self.reader.frame_count() {
            return Err(SampleError::Source {
                source_name: self.name.clone(),
                reason: format!("has no frame {index}"),
            });
        }
        self.cache.get_or_load((self.id, index), || {
            let reader = &self.reader;
            let name = reader.frame_name(index);
            let frame = reader.read_frame(index)?;
            let depth = self.estimated.depth_for(
                Path::new(&self.name),
                name,
                index,
                &frame,
                reader.size(),
            )?;
            let gt = frame.gt.ok_or_else(|| SampleError::Source {
                source_name: self.name.clone(),
                reason: format!("frame {name} has no ground truth"),
            })?;
            Ok(TrainingFrame {
                pose: reader.pose(index),
                rgb: frame.rgb,
                depth,
                gt,
            })
        })
    }
}

/// How many sequences of one source print their reader's summary.
const SUMMARIES_SHOWN: usize = 3;

fn warn_skipped(dataset: &str, skipped: &[String]) {
    if !skipped.is_empty() {
        eprintln!(
            "warning: {} {dataset} scene(s) left out:\n  {}",
            skipped.len(),
            skipped.join("\n  ")
        );
    }
}

/// Opens every sequence `config` names, printing what the first readers found.
pub fn open_dataset_sources(
    config: &SourceConfig,
    cache: &Arc<FrameCache>,
) -> Result<Vec<Arc<dyn SequenceSource>>, SampleError> {
    config.validate().map_err(SampleError::Config)?;
    let pass = |default: Pass| {
        config
            .pass
            .as_deref()
            .map_or(Ok(default), Pass::parse)
            .map_err(SampleError::Config)
    };
    let camera = || {
        config
            .camera
            .as_deref()
            .map_or(Ok(Camera::Left), Camera::parse)
            .map_err(SampleError::Config)
    };
    let mut sources: Vec<Arc<dyn SequenceSource>> = Vec::new();
    // The first sequences' summaries in full; a whole FlyingThings3D split has thousands.
    let mut shown = 0;
    let mut add = |reader: Box<dyn DatasetSequence>,
                   relative: PathBuf|
     -> Result<(), SampleError> {
        if shown < SUMMARIES_SHOWN {
            eprint!("{}", reader.summary());
        } else if shown == SUMMARIES_SHOWN {
            eprintln!("(further sequences of this source opened without their summaries)");
        }
        shown += 1;
        let name = reader.summary().description.clone();
        let mut estimated = config.estimated_depth(&name, &relative)?;
        let mut reader = reader;
        if config.align.is_some() {
            let points = match &config.points {
                Some(path) => SparsePoints::read_world(path)?,
                None => SparsePoints::Observed(reader.observed_points().ok_or_else(|| {
                    SampleError::Source {
                        source_name: name.clone(),
                        reason: "has no sparse points (points3D) for align = \"sparse\"".into(),
                    }
                })?),
            };
            let mut options = SparseAlignOptions::default();
            options.fit.min_samples = config.min_points.unwrap_or(options.fit.min_samples).max(2);
            options.below_minimum = config.below_min.unwrap_or_default();
            options.smoothing = config.smooth.unwrap_or(0);
            let aligned = SparselyAligned::new(reader, estimated, &points, options)?;
            for line in aligned
                .summary()
                .notes
                .iter()
                .chain(&aligned.summary().warnings)
            {
                if line.starts_with("sparse alignment") {
                    eprintln!("  {line}");
                }
            }
            reader = Box::new(aligned);
            estimated = EstimatedDepth::Own;
        }
        sources.push(Arc::new(DatasetSource::new(
            reader,
            estimated,
            cache.clone(),
        )?));
        Ok(())
    };
    let root = &config.root;
    match config.kind {
        SourceKind::Native | SourceKind::Blender => {
            let pattern = root.to_string_lossy().into_owned();
            for dir in expand_sequence_paths(&[pattern])? {
                let folder = NativeFolder::open(&dir)?;
                folder.verify_files()?;
                add(Box::new(folder), PathBuf::new())?;
            }
        }
        SourceKind::Scannet => add(
            Box::new(ScanNet::open(root, ScanNetOptions::default())?),
            PathBuf::new(),
        )?,
        SourceKind::Colmap => add(
            Box::new(Colmap::open(
                root,
                ColmapOptions {
                    dense_maps: config.depth_maps.unwrap_or_default(),
                    // With sparse alignment the points fix the scale, not the ground truth.
                    align_scale: config.align.is_none(),
                    ..ColmapOptions::default()
                },
            )?),
            PathBuf::new(),
        )?,
        SourceKind::Sintel => {
            let pass = pass(Pass::Final)?;
            let scenes = match &config.scene {
                Some(scene) => vec![scene.clone()],
                None => sintel::list_scenes(root, pass)?,
            };
            let all_scenes = config.scene.is_none();
            let mut skipped = Vec::new();
            for scene in scenes {
                match Sintel::open(root, &scene, pass, camera()?) {
                    Ok(reader) => add(Box::new(reader), PathBuf::from(&scene))?,
                    // Of a whole training set, an unreadable scene is named and left out.
                    Err(error) if all_scenes => skipped.push(format!("{scene}: {error}")),
                    Err(error) => return Err(error.into()),
                }
            }
            warn_skipped("Sintel", &skipped);
        }
        SourceKind::Flyingthings3d => open_flyingthings(config, pass(Pass::Clean)?, &mut add)?,
    }
    if sources.is_empty() {
        return Err(SampleError::Source {
            source_name: config.root.display().to_string(),
            reason: "no sequence of this source could be read".into(),
        });
    }
    Ok(sources)
}

/// FlyingThings3D: the pose convention is decided on the first scene and used for the rest (it
/// is the data set's, not the scene's); scenes that cannot be read are left out with a warning
/// naming them (a few published scenes lack files), unless none can.
fn open_flyingthings(
    config: &SourceConfig,
    pass: Pass,
    add: &mut dyn FnMut(Box<dyn DatasetSequence>, PathBuf) -> Result<(), SampleError>,
) -> Result<(), SampleError> {
    let split = config.split.clone().unwrap_or_else(|| "TRAIN".into());
    let scenes = match &config.scene {
        Some(scene) if scene.starts_with("TRAIN/") || scene.starts_with("TEST/") => {
            vec![scene.clone()]
        }
        Some(scene) => vec![format!("{split}/{scene}")],
        None => flyingthings3d::list_scenes(&config.root, &split, pass)?,
    };
    let cameras = match config.camera.as_deref() {
        Some("both") => vec![Camera::Left, Camera::Right],
        Some(name) => vec![Camera::parse(name).map_err(SampleError::Config)?],
        None => vec![Camera::Left],
    };
    let mut convention = None;
    let mut skipped = Vec::new();
    let mut opened = 0;
    for scene in &scenes {
        for &camera in &cameras {
            let options = FlyingThingsOptions {
                pass,
                camera,
                convention,
                focal: config.dataset_focal.unwrap_or(flyingthings3d::FOCAL_35MM),
            };
            match FlyingThings3D::open(&config.root, scene, options) {
                Ok(reader) => {
                    convention.get_or_insert(reader.convention());
                    add(Box::new(reader), Path::new(scene).join(camera.name()))?;
                    opened += 1;
                }
                Err(error) if scenes.len() > 1 => {
                    skipped.push(format!("{scene} ({}): {error}", camera.name()))
                }
                Err(error) => return Err(error.into()),
            }
        }
    }
    warn_skipped("FlyingThings3D", &skipped);
    if opened == 0 {
        return Err(SampleError::Source {
            source_name: config.root.display().to_string(),
            reason: "no FlyingThings3D scene could be read".into(),
        });
    }
    Ok(())
}
