//! ScanNet exports of the SensReader tool (docs/method.md §4):
//!
//! ```text
//! SCENE/color/N.jpg                 colour (1296×968 in ScanNet v2)
//! SCENE/depth/N.png                 16-bit depth in millimetres (640×480), 0 = invalid
//! SCENE/pose/N.txt                  4×4 camera-to-world, OpenCV axes; some are -inf
//! SCENE/intrinsic/intrinsic_depth.txt   4×4 (K in the top-left 3×3) of the depth camera
//! ```
//! Frames are the numeric stems of `color/`, in numeric order. Frames whose pose has a
//! non-finite entry are left out, each named in [`DatasetSummary::dropped`]. Colour is resized to the depth
//! resolution (or a chosen size, depth then resized by nearest neighbour), and the depth
//! intrinsics are scaled to it. The sensor depth is the ground truth and, by default, the
//! estimated depth too.

use super::resample::{resize_depth_nearest, resize_rgb8};
use super::text::matrix4;
use super::{
    check_size, require_dir, require_file, DatasetFrame, DatasetReader, DatasetSummary,
    ReaderFrame, ReaderHeader,
};
use crate::error::DataError;
use crate::formats::png16::read_png16_depth;
use crate::formats::rgb::{image_dimensions, read_rgb8};
use std::path::{Path, PathBuf};
use tcod_geometry::{Intrinsics, Pose};

/// How a ScanNet scene is read.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScanNetOptions {
    /// `(width, height)` of the output; `None`: the depth resolution.
    pub size: Option<(usize, usize)>,
}

/// Where one usable frame's data lies.
#[derive(Clone, Debug)]
pub struct Files {
    color: PathBuf,
    depth: PathBuf,
}

/// An opened ScanNet export.
#[derive(Clone, Debug)]
pub struct ScanNet {
    header: ReaderHeader<Files>,
    depth_size: (usize, usize),
    color_size: (usize, usize),
}

impl ScanNet {
    /// Opens the export in `dir`; frames whose pose is not finite are skipped and named.
    pub fn open(dir: impl AsRef<Path>, options: ScanNetOptions) -> Result<Self, DataError> {
        let dir = dir.as_ref();
        require_dir(dir, "ScanNet scene")?;
        for folder in ["color", "depth", "pose", "intrinsic"] {
            require_dir(&dir.join(folder), &format!("ScanNet {folder}/"))?;
        }
        let intrinsic_path = dir.join("intrinsic/intrinsic_depth.txt");
        let k = matrix4(&intrinsic_path)?;
        let depth_intrinsics = Intrinsics::new(k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)])
            .map_err(|e| DataError::invalid(&intrinsic_path, e.to_string()))?;

        let color_dir = dir.join("color");
        let mut numbered: Vec<(u64, PathBuf)> = Vec::new();
        for entry in std::fs::read_dir(&color_dir).map_err(|e| DataError::io(&color_dir, e))? {
            let path = entry.map_err(|e| DataError::io(&color_dir, e))?.path();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if !matches!(ext.to_ascii_lowercase().as_str(), "jpg" | "jpeg" | "png") {
                continue;
            }
            match path
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.parse().ok())
            {
                Some(n) => numbered.push((n, path)),
                // An image among the frames that is none of them: refused rather than passed
                // over, since it may be a frame under an unexpected name.
                None => {
                    return Err(DataError::invalid(
                        &path,
                        "is not a numbered frame (N.jpg); move it out of color/",
                    ))
                }
            }
        }
        numbered.sort();
        if numbered.is_empty() {
            return Err(DataError::invalid(
                &color_dir,
                "no numbered colour images (N.jpg)",
            ));
        }

        let mut frames = Vec::with_capacity(numbered.len());
        let mut skipped = Vec::new();
        for (n, color) in numbered {
            let name = n.to_string();
            require_file(&color, &format!("the colour image of frame {name}"))?;
            let depth = dir.join("depth").join(format!("{name}.png"));
            require_file(&depth, &format!("the depth of frame {name}"))?;
            let pose_path = dir.join("pose").join(format!("{name}.txt"));
            require_file(&pose_path, &format!("the pose of frame {name}"))?;
            let camera_to_world = matrix4(&pose_path)?;
            if camera_to_world.iter().any(|v| !v.is_finite()) {
                skipped.push(name);
                continue;
            }
            let pose = Pose::from_camera_to_world(camera_to_world).map_err(|e| {
                DataError::invalid(&pose_path, format!("camera-to-world pose: {e}"))
            })?;
            frames.push(ReaderFrame {
                name,
                pose,
                files: Files { color, depth },
            });
        }
        // ScanNet marks frames its tracking lost with -inf poses: a known gap, named frame by
        // frame in `dropped`.
        let dropped: Vec<String> = skipped
            .iter()
            .map(|name| format!("{name} (pose/{name}.txt is not finite)"))
            .collect();
        let Some(first) = frames.first() else {
            return Err(DataError::invalid(dir, "no frame has a finite pose"));
        };
        let depth_size = image_dimensions(&first.files.depth)?;
        let color_size = image_dimensions(&first.files.color)?;
        let size = options.size.unwrap_or(depth_size);
        if size.0 == 0 || size.1 == 0 {
            return Err(DataError::invalid(
                dir,
                format!("output size {size:?} is empty"),
            ));
        }
        let intrinsics = depth_intrinsics.rescaled(depth_size, size);
        let mut notes = vec![format!(
            "intrinsics from intrinsic/intrinsic_depth.txt ({}x{} depth camera){}",
            depth_size.0,
            depth_size.1,
            if size == depth_size {
                String::new()
            } else {
                format!(", scaled to {}x{}", size.0, size.1)
            }
        )];
        if color_size != size {
            notes.push(format!(
                "colour {}x{} resized to {}x{}",
                color_size.0, color_size.1, size.0, size.1
            ));
        }
        if depth_size != size {
            notes.push(format!(
                "depth {}x{} resized to {}x{} (nearest neighbour)",
                depth_size.0, depth_size.1, size.0, size.1
            ));
        }
        notes.push("poses: camera-to-world, OpenCV axes (inverted to world-to-camera)".into());
        let summary = DatasetSummary {
            description: format!("ScanNet export {}", dir.display()),
            frames: frames.len(),
            width: size.0,
            height: size.1,
            has_gt: true,
            has_depth: true,
            has_flow: false,
            notes,
            warnings: Vec::new(),
            dropped,
        };
        Ok(Self {
            header: ReaderHeader {
                summary,
                size,
                intrinsics,
                frames,
            },
            depth_size,
            color_size,
        })
    }
}

impl DatasetReader for ScanNet {
    type Files = Files;

    fn header(&self) -> &ReaderHeader<Files> {
        &self.header
    }

    fn read_frame(&self, index: usize) -> Result<DatasetFrame, DataError> {
        let frame = &self.header.frames[index];
        let color = check_size(
            &frame.files.color,
            read_rgb8(&frame.files.color)?,
            self.color_size,
        )?;
        let depth = check_size(
            &frame.files.depth,
            read_png16_depth(&frame.files.depth)?,
            self.depth_size,
        )?;
        let depth = resize_depth_nearest(&depth, self.header.size.0, self.header.size.1);
        Ok(DatasetFrame {
            rgb: resize_rgb8(&color, self.header.size.0, self.header.size.1),
            gt: Some(depth.clone()),
            depth: Some(depth),
            flow: None,
        })
    }
}
