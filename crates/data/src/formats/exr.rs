//! OpenEXR depth: one float channel (the `exr` crate).
//!
//! Written: a single-layer image with one 32-bit float channel named `Z`, losslessly compressed
//! (so every bit, NaN payloads included, survives).
//! Read: the first layer of the file, from its largest resolution level. The channel taken is, in
//! this order: `Z`; a channel whose last dot-separated part is `Z` (Blender's `ViewLayer.Depth.Z`);
//! `Y`; `R`; otherwise the only channel of a one-channel file. f16 samples are widened to f32;
//! u32 samples, deep data and files where none of the rules picks a channel are `Unsupported`.
//!
//! Before decoding, the size the header claims is compared with the file length: a file cannot
//! hold more than [`MAX_COMPRESSION_RATIO`] times its length in samples, so a tiny file claiming a
//! huge image is refused as `Truncated` instead of being allocated.

use super::io::read_bytes;
use crate::error::DataError;
use ::exr::prelude::{
    AnyChannel, AnyChannels, Encoding, Error as ExrError, FlatSamples, Image, Layer,
    LayerAttributes, ReadChannels, ReadLayers, SmallVec, WritableImage,
};
use std::path::Path;
use tcod_geometry::Image as GeoImage;

/// The most raw sample bytes one file byte may stand for (zlib peaks near 1032:1).
pub const MAX_COMPRESSION_RATIO: u64 = 2048;

/// EXR files start with these four bytes.
const MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

/// Writes a one-channel image as an EXR with a float channel `Z`.
pub fn write_exr(path: impl AsRef<Path>, image: &GeoImage<f32>) -> Result<(), DataError> {
    let path = path.as_ref();
    if image.channels() != 1 {
        return Err(DataError::unsupported(
            path,
            format!("EXR depth has one channel, got {}", image.channels()),
        ));
    }
    let channel = AnyChannel::new("Z", FlatSamples::F32(image.data().to_vec()));
    let layer = Layer::new(
        (image.width(), image.height()),
        LayerAttributes::default(),
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(vec![channel])),
    );
    Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|e| match e {
            ExrError::Io(error) => DataError::io(path, error),
            other => DataError::invalid(path, format!("cannot encode EXR: {other}")),
        })
}

/// Reads the depth channel of an EXR file (see the module docs for which channel).
pub fn read_exr(path: impl AsRef<Path>) -> Result<GeoImage<f32>, DataError> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    if bytes.len() < 4 || bytes[..4] != MAGIC {
        return Err(DataError::BadMagic {
            path: path.to_path_buf(),
            format: "OpenEXR",
            expected: "\\x76\\x2f\\x31\\x01".into(),
            found: super::npy::printable_prefix(&bytes, 4),
        });
    }
    check_claimed_size(path, &bytes)?;
    // The decoder is third-party; a panic inside it must still come out as an error.
    let decoded = std::panic::catch_unwind(|| {
        ::exr::prelude::read()
            .no_deep_data()
            .largest_resolution_level()
            .all_channels()
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(&bytes))
    })
    .map_err(|_| DataError::decode(path, "the EXR decoder panicked"))?
    .map_err(|e| decode_error(path, &bytes, e))?;
    let layer = decoded.layer_data;
    let (width, height) = (layer.size.x(), layer.size.y());
    let channels = &layer.channel_data.list;
    let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
    let index = pick_channel(&names).ok_or_else(|| {
        DataError::unsupported(
            path,
            format!("no depth channel (Z, *.Z, Y or R) among {names:?}"),
        )
    })?;
    let data = match &channels[index].sample_data {
        FlatSamples::F32(values) => values.clone(),
        FlatSamples::F16(values) => values.iter().map(|v| v.to_f32()).collect(),
        FlatSamples::U32(_) => {
            return Err(DataError::unsupported(
                path,
                format!("channel {} holds u32, not float", names[index]),
            ));
        }
    };
    GeoImage::from_vec(width, height, 1, data).map_err(|e| DataError::invalid(path, e.to_string()))
}

/// Which channel holds depth, by the rules of the module docs.
fn pick_channel(names: &[String]) -> Option<usize> {
    let exact = |wanted: &str| names.iter().position(|n| n == wanted);
    exact("Z")
        .or_else(|| names.iter().position(|n| n.rsplit('.').next() == Some("Z")))
        .or_else(|| exact("Y"))
        .or_else(|| exact("R"))
        .or_else(|| (names.len() == 1).then_some(0))
}

fn check_claimed_size(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    let meta = ::exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
        .map_err(|e| decode_error(path, bytes, e))?;
    let mut claimed: u64 = 0;
    for header in meta.headers.iter() {
        let pixels = (header.layer_size.x() as u64).saturating_mul(header.layer_size.y() as u64);
        let sample_bytes: u64 = header
            .channels
            .list
            .iter()
            .map(|c| c.sample_type.bytes_per_sample() as u64)
            .sum();
        claimed = claimed.saturating_add(pixels.saturating_mul(sample_bytes));
    }
    let limit = (bytes.len() as u64).saturating_mul(MAX_COMPRESSION_RATIO);
    if claimed > limit {
        return Err(DataError::truncated(
            path,
            claimed / MAX_COMPRESSION_RATIO,
            bytes.len() as u64,
        ));
    }
    Ok(())
}

fn decode_error(path: &Path, bytes: &[u8], error: ExrError) -> DataError {
    match error {
        ExrError::Io(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            DataError::truncated(path, bytes.len() as u64 + 1, bytes.len() as u64)
        }
        ExrError::NotSupported(what) => DataError::unsupported(path, format!("EXR {what}")),
        other => DataError::decode(path, other),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(image: &GeoImage<f32>) -> Vec<u32> {
        image.data().iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn depth_round_trips_bit_exactly_in_a_channel_named_z() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.exr");
        let mut depth =
            GeoImage::from_fn(13, 7, 1, |x, y, _| 0.5 + x as f32 * 0.123 + y as f32 * 3.7);
        depth.set(3, 3, 0, f32::NAN);
        depth.set(4, 3, 0, 0.0);
        depth.set(5, 3, 0, f32::INFINITY);
        write_exr(&path, &depth).unwrap();
        let back = read_exr(&path).unwrap();
        assert_eq!(back.size(), (13, 7));
        assert_eq!(bits(&back), bits(&depth));
        let meta = ::exr::meta::MetaData::read_from_file(&path, false).unwrap();
        let names: Vec<String> = meta.headers[0]
            .channels
            .list
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        assert_eq!(names, ["Z"]);
    }

    #[test]
    fn channel_choice_follows_the_documented_order() {
        let names = |list: &[&str]| list.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(pick_channel(&names(&["B", "G", "R", "Z"])), Some(3));
        assert_eq!(pick_channel(&names(&["ViewLayer.Depth.Z", "Y"])), Some(0));
        assert_eq!(pick_channel(&names(&["A", "Y"])), Some(1));
        assert_eq!(pick_channel(&names(&["B", "G", "R"])), Some(2));
        assert_eq!(pick_channel(&names(&["depth"])), Some(0));
        assert_eq!(pick_channel(&names(&["U", "V"])), None);
    }

    #[test]
    fn reads_an_f16_channel_named_y() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("y.exr");
        use ::exr::prelude::f16;
        let values: Vec<f16> = (0..12).map(|i| f16::from_f32(i as f32 * 0.5)).collect();
        let layer = Layer::new(
            (4, 3),
            LayerAttributes::default(),
            Encoding::UNCOMPRESSED,
            AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new(
                "Y",
                FlatSamples::F16(values),
            )])),
        );
        Image::from_layer(layer).write().to_file(&path).unwrap();
        let depth = read_exr(&path).unwrap();
        assert_eq!(depth.get(3, 2, 0), 5.5);
    }

    #[test]
    fn bad_magic_and_truncation_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.exr");
        std::fs::write(&path, b"\x89PNG\r\n\x1a\n").unwrap();
        let err = read_exr(&path).unwrap_err();
        assert!(matches!(err, DataError::BadMagic { .. }), "{err}");
        assert!(err.to_string().contains("bad.exr"));

        let good = dir.path().join("good.exr");
        write_exr(&good, &GeoImage::filled(32, 32, 1, 1.25f32)).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        for cut in [bytes.len() / 2, 40, 6] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let err = read_exr(&path).unwrap_err();
            assert!(
                matches!(err, DataError::Truncated { .. } | DataError::Decode { .. }),
                "cut at {cut}: {err}"
            );
        }
    }
}
