//! The sparse points of a COLMAP model (`points3D.txt` or `points3D.bin`) with their tracks: the
//! images that observe each point, which [`crate::datasets::sparse_alignment`] uses to scale a
//! monocular estimate without ground truth.
//!
//! Text: one point per line, `POINT3D_ID X Y Z R G B ERROR TRACK[]` with the track as pairs
//! `IMAGE_ID POINT2D_IDX`; `#` starts a comment. Binary: u64 count; per point u64 id, 3 f64
//! position, 3 u8 colour, f64 error, u64 track length and per track element u32 image id and
//! u32 point-2D index. Positions are world coordinates in the model's unit.

use super::colmap_binary::{read_file, Binary};
use crate::error::DataError;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// A point of `points3D.{txt,bin}`.
#[derive(Clone, Debug, PartialEq)]
pub struct ColmapPoint {
    /// `POINT3D_ID`.
    pub id: u64,
    /// World position, the model's unit.
    pub position: [f64; 3],
    /// `R G B`.
    pub colour: [u8; 3],
    /// Mean reprojection error, pixels.
    pub error: f64,
    /// `(image id, index of the 2-D point in that image)` of every observation.
    pub track: Vec<(u32, u32)>,
}

/// The points file of a model folder: `points3D.txt`, else `points3D.bin`, else `None`.
pub fn find_points_file(model_dir: &Path) -> Option<PathBuf> {
    ["points3D.txt", "points3D.bin"]
        .iter()
        .map(|name| model_dir.join(name))
        .find(|p| p.is_file())
}

/// Reads a points file, text or binary by its extension.
pub fn read_points(path: &Path) -> Result<Vec<ColmapPoint>, DataError> {
    if path.extension().is_some_and(|e| e == "bin") {
        read_points_binary(path)
    } else {
        read_points_text(path)
    }
}

/// `points3D.txt`.
pub fn read_points_text(path: &Path) -> Result<Vec<ColmapPoint>, DataError> {
    let text = super::text::read_text(path)?;
    let mut points = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_number = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let tokens: Vec<&str> = line.split_whitespace().collect();
        let bad = |what: &str| DataError::invalid(path, format!("line {line_number}: {what}"));
        if tokens.len() < 8 || !(tokens.len() - 8).is_multiple_of(2) {
            return Err(bad(
                "expected POINT3D_ID X Y Z R G B ERROR and IMAGE_ID POINT2D_IDX pairs",
            ));
        }
        let id: u64 = tokens[0]
            .parse()
            .map_err(|_| bad("POINT3D_ID is not an integer"))?;
        let number = |t: &str| super::text::number(path, line_number, t);
        let position = [number(tokens[1])?, number(tokens[2])?, number(tokens[3])?];
        let mut colour = [0u8; 3];
        for (c, token) in colour.iter_mut().zip(&tokens[4..7]) {
            *c = token
                .parse()
                .map_err(|_| bad(&format!("colour {token:?} is not 0-255")))?;
        }
        let error = number(tokens[7])?;
        let track = tokens[8..]
            .chunks(2)
            .map(|pair| match (pair[0].parse(), pair[1].parse()) {
                (Ok(image), Ok(index)) => Ok((image, index)),
                _ => Err(bad(&format!(
                    "track element {:?} is not IMAGE_ID POINT2D_IDX",
                    pair.join(" ")
                ))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        points.push(ColmapPoint {
            id,
            position,
            colour,
            error,
            track,
        });
    }
    if let Some(stated) = super::text::stated_count(&text, "points") {
        if stated != points.len() {
            return Err(DataError::invalid(
                path,
                format!(
                    "its header says {stated} points, but {} point lines were read",
                    points.len()
                ),
            ));
        }
    }
    Ok(points)
}

/// `points3D.bin`.
pub fn read_points_binary(path: &Path) -> Result<Vec<ColmapPoint>, DataError> {
    let bytes = read_file(path)?;
    let mut r = Binary {
        path,
        bytes: &bytes,
        at: 0,
    };
    // The smallest point: id, position, colour, error and an empty track (51 bytes).
    let n = r.count(51)?;
    let mut points = Vec::with_capacity(n);
    for _ in 0..n {
        let id = r.u64()?;
        let position = [r.f64()?, r.f64()?, r.f64()?];
        let colour: [u8; 3] = r.take(3)?.try_into().expect("3 bytes");
        let error = r.f64()?;
        let length = r.count(8)?;
        let track = (0..length)
            .map(|_| Ok((r.u32()?, r.u32()?)))
            .collect::<Result<Vec<_>, DataError>>()?;
        points.push(ColmapPoint {
            id,
            position,
            colour,
            error,
            track,
        });
    }
    if r.at != bytes.len() {
        return Err(DataError::invalid(
            path,
            format!("{} bytes after the last point", bytes.len() - r.at),
        ));
    }
    Ok(points)
}

/// Fails, naming the points and the image ids, when a track refers to an image the model lacks.
pub fn check_tracks(
    path: &Path,
    points: &[ColmapPoint],
    image_ids: impl IntoIterator<Item = u32>,
) -> Result<(), DataError> {
    let known: HashSet<u32> = image_ids.into_iter().collect();
    let mut broken: Vec<String> = Vec::new();
    let mut count = 0;
    for point in points {
        for (image, _) in &point.track {
            if !known.contains(image) {
                count += 1;
                if broken.len() < 5 {
                    broken.push(format!("point {} → image {image}", point.id));
                }
            }
        }
    }
    if count > 0 {
        return Err(DataError::invalid(
            path,
            format!(
                "{count} track references name images the model does not have (the first: {}); the model is inconsistent",
                broken.join(", ")
            ),
        ));
    }
    Ok(())
}

/// Writes points as `points3D.txt` (fixtures, and tests of the reader).
pub fn write_points_text(path: &Path, points: &[ColmapPoint]) -> Result<(), DataError> {
    use std::fmt::Write;
    let mut text = String::from(
        "# 3D point list with one line of data per point:\n#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n",
    );
    for p in points {
        let [x, y, z] = p.position;
        let [r, g, b] = p.colour;
        let _ = write!(
            text,
            "{} {x:.17e} {y:.17e} {z:.17e} {r} {g} {b} {:.17e}",
            p.id, p.error
        );
        for (image, index) in &p.track {
            let _ = write!(text, " {image} {index}");
        }
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|e| DataError::io(path, e))
}

/// Writes points as `points3D.bin`.
pub fn write_points_binary(path: &Path, points: &[ColmapPoint]) -> Result<(), DataError> {
    let mut bytes = Vec::new();
    bytes.extend((points.len() as u64).to_le_bytes());
    for p in points {
        bytes.extend(p.id.to_le_bytes());
        for v in p.position {
            bytes.extend(v.to_le_bytes());
        }
        bytes.extend(p.colour);
        bytes.extend(p.error.to_le_bytes());
        bytes.extend((p.track.len() as u64).to_le_bytes());
        for (image, index) in &p.track {
            bytes.extend(image.to_le_bytes());
            bytes.extend(index.to_le_bytes());
        }
    }
    std::fs::write(path, bytes).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points() -> Vec<ColmapPoint> {
        vec![
            ColmapPoint {
                id: 12,
                position: [0.1, -2.5, 3.0e-3],
                colour: [255, 0, 7],
                error: 0.75,
                track: vec![(3, 0), (9, 41)],
            },
            ColmapPoint {
                id: 40,
                position: [1.0 / 3.0, 2.0, 7.25],
                colour: [1, 2, 3],
                error: 1.5,
                track: Vec::new(),
            },
        ]
    }

    #[test]
    fn text_and_binary_points_read_the_same() {
        let dir = tempfile::tempdir().unwrap();
        let (text, binary) = (
            dir.path().join("points3D.txt"),
            dir.path().join("points3D.bin"),
        );
        write_points_text(&text, &points()).unwrap();
        write_points_binary(&binary, &points()).unwrap();
        let (from_text, from_binary) = (read_points(&text).unwrap(), read_points(&binary).unwrap());
        assert_eq!(from_text, points());
        assert_eq!(from_binary, from_text);
        assert_eq!(find_points_file(dir.path()), Some(text.clone()));
        // A cut binary file is an error naming it.
        let bytes = std::fs::read(&binary).unwrap();
        std::fs::write(&binary, &bytes[..bytes.len() - 5]).unwrap();
        let error = read_points(&binary).unwrap_err().to_string();
        assert!(
            error.contains("points3D.bin") && error.contains("truncated"),
            "{error}"
        );
        // An odd track in text.
        std::fs::write(&text, "1 0 0 1 0 0 0 0.5 3\n").unwrap();
        let error = read_points(&text).unwrap_err().to_string();
        assert!(
            error.contains("points3D.txt") && error.contains("line 1"),
            "{error}"
        );
    }

    #[test]
    fn tracks_into_missing_images_are_named() {
        let path = Path::new("model/points3D.txt");
        assert!(check_tracks(path, &points(), [3, 9]).is_ok());
        let error = check_tracks(path, &points(), [3]).unwrap_err().to_string();
        assert!(
            error.contains("points3D.txt") && error.contains("point 12 → image 9"),
            "{error}"
        );
    }
}
