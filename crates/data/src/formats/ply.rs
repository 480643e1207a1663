//! PLY point clouds, binary little-endian: position, colour and confidence per point.
//!
//! Written (readable by Open3D and MeshLab, which take `x y z` and `red green blue` and skip
//! properties they do not know):
//! ```text
//! ply
//! format binary_little_endian 1.0
//! comment tcod point cloud
//! element vertex N
//! property float x
//! property float y
//! property float z
//! property uchar red
//! property uchar green
//! property uchar blue
//! property float confidence
//! end_header
//! ```
//! followed by N records of 19 bytes.
//!
//! Read: binary little-endian files whose first element with data is `vertex`, with `x y z` as
//! float, optionally `red green blue` as uchar (all three or none; absent → 0) and `confidence`
//! as float (absent → 1), in any order; other scalar properties of any PLY type are skipped, and
//! elements after `vertex` (faces…) are ignored. ASCII or big-endian files, list properties in
//! `vertex` and other types for the known names are `Unsupported`.

use super::io::{read_bytes, write_bytes};
use crate::error::DataError;
use std::path::Path;

/// One point of a cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlyPoint {
    /// `x y z` (tcod writes world coordinates in metres).
    pub position: [f32; 3],
    /// `red green blue`, 0–255.
    pub color: [u8; 3],
    /// `confidence` (1 when the file has none).
    pub confidence: f32,
}

/// Writes points as a binary little-endian PLY.
pub fn write_ply(path: impl AsRef<Path>, points: &[PlyPoint]) -> Result<(), DataError> {
    let path = path.as_ref();
    write_bytes(path, &encode_ply(points))
}

/// The bytes of a PLY file.
pub fn encode_ply(points: &[PlyPoint]) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment tcod point cloud\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         property float confidence\nend_header\n",
        points.len()
    );
    let mut out = Vec::with_capacity(header.len() + points.len() * 19);
    out.extend_from_slice(header.as_bytes());
    for p in points {
        for v in p.position {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&p.color);
        out.extend_from_slice(&p.confidence.to_le_bytes());
    }
    out
}

/// Reads a PLY point cloud.
pub fn read_ply(path: impl AsRef<Path>) -> Result<Vec<PlyPoint>, DataError> {
    let path = path.as_ref();
    decode_ply(path, &read_bytes(path)?)
}

/// Longest header read before giving up on finding `end_header`.
const MAX_HEADER: usize = 1 << 16;

/// Parses the bytes of a PLY file; `path` only names the file in errors.
pub fn decode_ply(path: &Path, bytes: &[u8]) -> Result<Vec<PlyPoint>, DataError> {
    if !bytes.starts_with(b"ply\n") && !bytes.starts_with(b"ply\r\n") {
        return Err(DataError::BadMagic {
            path: path.to_path_buf(),
            format: "PLY",
            expected: "ply".into(),
            found: super::npy::printable_prefix(bytes, 4),
        });
    }
    let (header, data_start) = split_header(path, bytes)?;
    let layout = parse_header(path, header)?;
    let stride = layout.stride;
    let needed = (layout.count as u64)
        .checked_mul(stride as u64)
        .and_then(|n| n.checked_add(data_start as u64))
        .ok_or_else(|| {
            DataError::bad_header(path, format!("vertex count {} overflows", layout.count))
        })?;
    if needed > bytes.len() as u64 {
        return Err(DataError::truncated(path, needed, bytes.len() as u64));
    }
    let f32_at = |record: &[u8], offset: usize| {
        f32::from_le_bytes([
            record[offset],
            record[offset + 1],
            record[offset + 2],
            record[offset + 3],
        ])
    };
    let records = &bytes[data_start..data_start + layout.count * stride];
    Ok(records
        .chunks_exact(stride)
        .map(|record| PlyPoint {
            position: layout.xyz.map(|o| f32_at(record, o)),
            color: layout.rgb.map_or([0, 0, 0], |o| o.map(|o| record[o])),
            confidence: layout.confidence.map_or(1.0, |o| f32_at(record, o)),
        })
        .collect())
}

fn split_header<'a>(path: &Path, bytes: &'a [u8]) -> Result<(&'a str, usize), DataError> {
    let search = &bytes[..bytes.len().min(MAX_HEADER)];
    let marker = b"end_header";
    let at = search
        .windows(marker.len())
        .position(|w| w == marker)
        .ok_or_else(|| DataError::invalid(path, "PLY header has no end_header line"))?;
    let mut end = at + marker.len();
    if bytes.get(end) == Some(&b'\r') {
        end += 1;
    }
    if bytes.get(end) != Some(&b'\n') {
        return Err(DataError::truncated(
            path,
            end as u64 + 1,
            bytes.len() as u64,
        ));
    }
    let header = std::str::from_utf8(&bytes[..at])
        .map_err(|_| DataError::invalid(path, "PLY header is not text"))?;
    Ok((header, end + 1))
}

/// Byte offsets of the known properties inside one vertex record.
struct Layout {
    count: usize,
    stride: usize,
    xyz: [usize; 3],
    rgb: Option<[usize; 3]>,
    confidence: Option<usize>,
}

fn type_size(name: &str) -> Option<usize> {
    Some(match name {
        "char" | "int8" | "uchar" | "uint8" => 1,
        "short" | "int16" | "ushort" | "uint16" => 2,
        "int" | "int32" | "uint" | "uint32" | "float" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return None,
    })
}

fn parse_header(path: &Path, header: &str) -> Result<Layout, DataError> {
    let bad = |reason: String| DataError::invalid(path, format!("PLY header: {reason}"));
    let mut format_seen = false;
    // Properties of the vertex element: (name, type).
    let mut vertex: Option<(usize, Vec<(String, String)>)> = None;
    let mut in_vertex = false;
    for line in header.lines().skip(1) {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, _version] => {
                if *kind != "binary_little_endian" {
                    return Err(DataError::unsupported(
                        path,
                        format!("PLY format {kind}; only binary_little_endian is read"),
                    ));
                }
                format_seen = true;
            }
            ["element", name, count] => {
                let count: usize = count
                    .parse()
                    .map_err(|_| bad(format!("element count {count:?}")))?;
                if vertex.is_some() {
                    in_vertex = false;
                } else if *name == "vertex" {
                    vertex = Some((count, Vec::new()));
                    in_vertex = true;
                } else if count > 0 {
                    return Err(DataError::unsupported(
                        path,
                        format!("PLY element {name:?} with data before vertex"),
                    ));
                }
            }
            ["property", "list", ..] => {
                if in_vertex {
                    return Err(DataError::unsupported(
                        path,
                        "list property in the vertex element",
                    ));
                }
            }
            ["property", kind, name] => {
                if type_size(kind).is_none() {
                    return Err(bad(format!("unknown property type {kind:?}")));
                }
                // Properties of other elements are never read: those before vertex hold no
                // data and those after it are ignored.
                if let (true, Some((_, properties))) = (in_vertex, vertex.as_mut()) {
                    properties.push((name.to_string(), kind.to_string()));
                }
            }
            _ => return Err(bad(format!("unexpected line {line:?}"))),
        }
    }
    if !format_seen {
        return Err(bad("no format line".into()));
    }
    let (count, properties) = vertex.ok_or_else(|| bad("no vertex element".into()))?;
    let mut offsets = std::collections::HashMap::new();
    let mut stride = 0usize;
    for (name, kind) in &properties {
        if offsets
            .insert(name.as_str(), (stride, kind.as_str()))
            .is_some()
        {
            return Err(bad(format!("property {name:?} appears twice")));
        }
        stride += type_size(kind).unwrap_or(0);
    }
    let typed = |name: &str, wanted: &[&str]| -> Result<Option<usize>, DataError> {
        match offsets.get(name) {
            None => Ok(None),
            Some(&(offset, kind)) if wanted.contains(&kind) => Ok(Some(offset)),
            Some(&(_, kind)) => Err(DataError::unsupported(
                path,
                format!(
                    "vertex property {name} has type {kind}, expected {}",
                    wanted[0]
                ),
            )),
        }
    };
    let float = ["float", "float32"];
    let uchar = ["uchar", "uint8"];
    let mut xyz = [0usize; 3];
    for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
        *slot = typed(name, &float)?
            .ok_or_else(|| bad(format!("vertex has no float property {name}")))?;
    }
    let colour = [
        typed("red", &uchar)?,
        typed("green", &uchar)?,
        typed("blue", &uchar)?,
    ];
    let rgb = match colour {
        [Some(r), Some(g), Some(b)] => Some([r, g, b]),
        [None, None, None] => None,
        _ => return Err(bad("vertex has some but not all of red, green, blue".into())),
    };
    let confidence = typed("confidence", &float)?;
    if stride == 0 {
        return Err(bad("vertex has no properties".into()));
    }
    Ok(Layout {
        count,
        stride,
        xyz,
        rgb,
        confidence,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<PlyPoint> {
        (0..17)
            .map(|i| PlyPoint {
                position: [i as f32 * 0.1, -(i as f32), 1e-3 * i as f32],
                color: [i as u8, 255 - i as u8, (i * 13) as u8],
                confidence: 0.25 * i as f32,
            })
            .collect()
    }

    #[test]
    fn cloud_round_trips_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.ply");
        let mut points = cloud();
        points[3].confidence = f32::from_bits(0x7fc0_0042);
        write_ply(&path, &points).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(back.len(), points.len());
        for (a, b) in back.iter().zip(&points) {
            assert_eq!(a.position.map(f32::to_bits), b.position.map(f32::to_bits));
            assert_eq!(a.color, b.color);
            assert_eq!(a.confidence.to_bits(), b.confidence.to_bits());
        }
        let bytes = std::fs::read(&path).unwrap();
        let header_len = bytes
            .windows(11)
            .position(|w| w == b"end_header\n")
            .unwrap()
            + 11;
        assert_eq!(bytes.len() - header_len, 17 * 19);
    }

    #[test]
    fn reads_other_property_orders_and_skips_unknown_properties() {
        let header = "ply\nformat binary_little_endian 1.0\nelement vertex 2\n\
             property uchar blue\nproperty float z\nproperty double nx\nproperty float x\n\
             property uchar green\nproperty float y\nproperty uchar red\n\
             element face 0\nproperty list uchar int vertex_indices\nend_header\n";
        let mut bytes = header.as_bytes().to_vec();
        for i in 0..2u8 {
            bytes.push(10 + i); // blue
            bytes.extend_from_slice(&(3.0f32 + i as f32).to_le_bytes()); // z
            bytes.extend_from_slice(&9.0f64.to_le_bytes()); // nx
            bytes.extend_from_slice(&(1.0f32 + i as f32).to_le_bytes()); // x
            bytes.push(20 + i); // green
            bytes.extend_from_slice(&(2.0f32 + i as f32).to_le_bytes()); // y
            bytes.push(30 + i); // red
        }
        let points = decode_ply(Path::new("o.ply"), &bytes).unwrap();
        assert_eq!(points.len(), 2);
        assert_eq!(points[1].position, [2.0, 3.0, 4.0]);
        assert_eq!(points[1].color, [31, 21, 11]);
        assert_eq!(points[1].confidence, 1.0);
    }

    #[test]
    fn bad_files_are_rejected_with_the_right_error() {
        let path = Path::new("cloud.ply");
        let bytes = encode_ply(&cloud());
        let err = decode_ply(path, &bytes[..bytes.len() - 1]).unwrap_err();
        assert!(matches!(err, DataError::Truncated { .. }), "{err}");
        assert!(err.to_string().contains("cloud.ply"));
        assert!(matches!(
            decode_ply(path, b"PLY\n").unwrap_err(),
            DataError::BadMagic { .. }
        ));
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n";
        assert!(matches!(
            decode_ply(path, ascii).unwrap_err(),
            DataError::Unsupported { .. }
        ));
        let huge = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\n\
            property float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        assert!(matches!(
            decode_ply(path, huge).unwrap_err(),
            DataError::Truncated { .. }
        ));
        let double_x = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\n\
            property double x\nproperty float y\nproperty float z\nend_header\n";
        assert!(matches!(
            decode_ply(path, double_x).unwrap_err(),
            DataError::Unsupported { .. }
        ));
        let no_end = b"ply\nformat binary_little_endian 1.0\nelement vertex 0\n";
        assert!(matches!(
            decode_ply(path, no_end).unwrap_err(),
            DataError::Invalid { .. }
        ));
    }
}
