//! MPI Sintel depth (`.dpt`) and camera (`.cam`) files.
//!
//! `.dpt`: float32 tag 202021.25, int32 width, int32 height, width·height float32 depths
//! (row-major, little-endian, metres along z).
//! `.cam`: the same tag, then 9 float64 (the 3×3 intrinsic matrix `M`, row-major) and 12 float64
//! (the 3×4 extrinsic `N`, row-major), with `x = M·N·X`: `N` maps world to camera in OpenCV axes,
//! so it is our world-to-camera pose. `M` must be a pinhole matrix without skew
//! (`[fx 0 cx; 0 fy cy; 0 0 1]`); `N` must be rigid.

use super::flo::{decode_tagged_image, encode_tagged_image, read_tag, SINTEL_TAG};
use super::io::{read_bytes, write_bytes, Cursor};
use crate::error::DataError;
use nalgebra::Matrix4;
use std::path::Path;
use tcod_geometry::{Image, Intrinsics, Pose};

/// Reads a `.dpt` depth map (one channel, metres).
pub fn read_dpt(path: impl AsRef<Path>) -> Result<Image<f32>, DataError> {
    let path = path.as_ref();
    decode_tagged_image(path, &read_bytes(path)?, 1, "Sintel .dpt")
}

/// Writes a one-channel depth map as `.dpt`.
pub fn write_dpt(path: impl AsRef<Path>, depth: &Image<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    if depth.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("depth has one channel, got {}", depth.channels()),
        ));
    }
    write_bytes(path, &encode_tagged_image(path, depth)?)
}

/// Reads a `.cam` file as intrinsics and a world-to-camera pose.
pub fn read_cam(path: impl AsRef<Path>) -> Result<(Intrinsics, Pose), DataError> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let mut cursor = Cursor::new(path, &bytes);
    read_tag(&mut cursor, &bytes, "Sintel .cam")?;
    cursor.require(21 * 8)?;
    let mut m = [0.0f64; 9];
    for v in &mut m {
        *v = cursor.f64_le()?;
    }
    let mut n = [0.0f64; 12];
    for v in &mut n {
        *v = cursor.f64_le()?;
    }
    cursor.expect_end()?;
    if let Some(bad) = m.iter().chain(&n).find(|v| !v.is_finite()) {
        return Err(DataError::bad_header(
            path,
            format!("camera matrix entry {bad} is not finite"),
        ));
    }
    if m[1] != 0.0 || m[3] != 0.0 || m[6] != 0.0 || m[7] != 0.0 || m[8] != 1.0 {
        return Err(DataError::unsupported(
            path,
            format!("intrinsic matrix {m:?} is not [fx 0 cx; 0 fy cy; 0 0 1]"),
        ));
    }
    let intrinsics = Intrinsics::new(m[0], m[4], m[2], m[5])
        .map_err(|e| DataError::invalid(path, format!("intrinsics: {e}")))?;
    let mut extrinsic = Matrix4::identity();
    for r in 0..3 {
        for c in 0..4 {
            extrinsic[(r, c)] = n[r * 4 + c];
        }
    }
    let pose = Pose::from_world_to_camera(extrinsic)
        .map_err(|e| DataError::invalid(path, format!("extrinsic: {e}")))?;
    Ok((intrinsics, pose))
}

/// Writes intrinsics and a pose as a `.cam` file.
pub fn write_cam(
    path: impl AsRef<Path>,
    intrinsics: &Intrinsics,
    pose: &Pose,
) -> Result<(), DataError> {
    let path = path.as_ref();
    let mut out = Vec::with_capacity(4 + 21 * 8);
    out.extend_from_slice(&SINTEL_TAG.to_le_bytes());
    let m = intrinsics.matrix();
    for r in 0..3 {
        for c in 0..3 {
            out.extend_from_slice(&m[(r, c)].to_le_bytes());
        }
    }
    let n = pose.world_to_camera();
    for r in 0..3 {
        for c in 0..4 {
            out.extend_from_slice(&n[(r, c)].to_le_bytes());
        }
    }
    write_bytes(path, &out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    #[test]
    fn depth_round_trips_bit_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frame_0001.dpt");
        let depth = Image::from_fn(6, 4, 1, |x, y, _| 1.0 / (1 + x + 7 * y) as f32);
        write_dpt(&path, &depth).unwrap();
        let back = read_dpt(&path).unwrap();
        assert_eq!(back.channels(), 1);
        let bits = |i: &Image<f32>| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&depth));
    }

    #[test]
    fn camera_round_trips_exactly_and_projects_like_m_n_x() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("frame_0001.cam");
        let intrinsics = Intrinsics::new(1120.0, 1121.5, 511.5, 217.5).unwrap();
        let rotation = Rotation3::from_euler_angles(0.2, -0.1, 0.05).into_inner();
        let pose = Pose::from_rotation_translation(rotation, Vector3::new(0.1, -2.0, 3.5));
        write_cam(&path, &intrinsics, &pose).unwrap();
        let (k, p) = read_cam(&path).unwrap();
        assert_eq!(k, intrinsics);
        assert_eq!(p.to_row_major(), pose.to_row_major());
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len(), 4 + 21 * 8);
        // x = M·N·X, checked from the raw numbers.
        let num = |i: usize| f64::from_le_bytes(bytes[4 + 8 * i..12 + 8 * i].try_into().unwrap());
        let world = Vector3::new(0.3, 0.4, 5.0);
        let cam: Vec<f64> = (0..3)
            .map(|r| {
                num(9 + 4 * r) * world.x
                    + num(10 + 4 * r) * world.y
                    + num(11 + 4 * r) * world.z
                    + num(12 + 4 * r)
            })
            .collect();
        let u = (num(0) * cam[0] + num(1) * cam[1] + num(2) * cam[2]) / cam[2];
        let (expected_u, _, _) = k.project(&p.world_to_camera_point(&world)).unwrap();
        assert!((u - expected_u).abs() < 1e-9);
    }

    #[test]
    fn bad_cameras_are_rejected_with_the_file_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("broken.cam");
        let intrinsics = Intrinsics::new(100.0, 100.0, 50.0, 50.0).unwrap();
        write_cam(&path, &intrinsics, &Pose::identity()).unwrap();
        let good = std::fs::read(&path).unwrap();

        std::fs::write(&path, &good[..good.len() - 8]).unwrap();
        let err = read_cam(&path).unwrap_err();
        assert!(matches!(err, DataError::Truncated { .. }), "{err}");
        assert!(err.to_string().contains("broken.cam"));

        let mut scaled = good.clone();
        scaled[4 + 9 * 8..4 + 10 * 8].copy_from_slice(&3.0f64.to_le_bytes()); // N[0][0] = 3
        std::fs::write(&path, &scaled).unwrap();
        assert!(matches!(
            read_cam(&path).unwrap_err(),
            DataError::Invalid { .. }
        ));

        let mut nan = good.clone();
        nan[4..12].copy_from_slice(&f64::NAN.to_le_bytes());
        std::fs::write(&path, &nan).unwrap();
        assert!(matches!(
            read_cam(&path).unwrap_err(),
            DataError::NonFiniteHeader { .. }
        ));

        let mut wrong_tag = good;
        wrong_tag[0] ^= 1;
        std::fs::write(&path, &wrong_tag).unwrap();
        assert!(matches!(
            read_cam(&path).unwrap_err(),
            DataError::BadMagic { .. }
        ));
    }
}
