//! Every reader on damaged input: truncated at every length, randomly corrupted, or with a header
//! claiming a huge image. Each must return (an error or an image), never panic or allocate what
//! the header claims.

use rand::{Rng, SeedableRng};
use std::path::Path;
use tcod_data::formats::{exr, flo, npy, pfm, ply, png16, rgb, sintel, Endian};
use tcod_data::DataError;
use tcod_geometry::{Image, Intrinsics, Pose};

type Reader = fn(&Path) -> Result<(), DataError>;

/// (file name, valid bytes, reader) for every format.
fn samples(dir: &Path) -> Vec<(&'static str, Vec<u8>, Reader)> {
    let depth = Image::from_fn(9, 7, 1, |x, y, _| 0.5 + (x * y) as f32 * 0.01);
    let colour = Image::from_fn(9, 7, 3, |x, y, c| ((x + y + c) % 4) as f32 / 3.0);
    let flow = Image::from_fn(9, 7, 2, |x, _, c| x as f32 - c as f32);
    let path = |name: &str| dir.join(name);
    npy::write_npy(path("a.npy"), &depth).unwrap();
    png16::write_png16_depth(path("a16.png"), &depth).unwrap();
    rgb::write_rgb(path("a.png"), &colour).unwrap();
    rgb::write_rgb(path("a.jpg"), &colour).unwrap();
    flo::write_flo(path("a.flo"), &flow).unwrap();
    exr::write_exr(path("a.exr"), &depth).unwrap();
    pfm::write_pfm(path("a.pfm"), &colour, Endian::Big).unwrap();
    sintel::write_dpt(path("a.dpt"), &depth).unwrap();
    let k = Intrinsics::new(10.0, 10.0, 4.0, 3.0).unwrap();
    sintel::write_cam(path("a.cam"), &k, &Pose::identity()).unwrap();
    let points: Vec<ply::PlyPoint> = (0..5)
        .map(|i| ply::PlyPoint {
            position: [i as f32; 3],
            color: [1, 2, 3],
            confidence: 0.5,
        })
        .collect();
    ply::write_ply(path("a.ply"), &points).unwrap();
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap();
    vec![
        ("x.npy", read("a.npy"), |p| npy::read_npy(p).map(drop)),
        ("x16.png", read("a16.png"), |p| {
            png16::read_png16_depth(p).map(drop)
        }),
        ("x.png", read("a.png"), |p| rgb::read_rgb(p).map(drop)),
        ("x.jpg", read("a.jpg"), |p| rgb::read_rgb(p).map(drop)),
        ("m.png", read("a.png"), |p| rgb::read_mask(p).map(drop)),
        ("x.flo", read("a.flo"), |p| flo::read_flo(p).map(drop)),
        ("x.exr", read("a.exr"), |p| exr::read_exr(p).map(drop)),
        ("x.pfm", read("a.pfm"), |p| pfm::read_pfm(p).map(drop)),
        ("x.dpt", read("a.dpt"), |p| sintel::read_dpt(p).map(drop)),
        ("x.cam", read("a.cam"), |p| sintel::read_cam(p).map(drop)),
        ("x.ply", read("a.ply"), |p| ply::read_ply(p).map(drop)),
    ]
}

#[test]
fn truncation_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    for (name, bytes, read) in samples(dir.path()) {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes).unwrap();
        read(&path).unwrap_or_else(|e| panic!("{name} intact: {e}"));
        // Every cut inside the header, then cuts spread over the data.
        let step = (bytes.len() / 50).max(1);
        let cuts = (0..bytes.len().min(96)).chain((96..bytes.len()).step_by(step));
        for cut in cuts.chain([bytes.len() - 1]) {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            match read(&path) {
                Err(e) => assert!(e.to_string().contains(name), "{e}"),
                // Only a PNG's closing IEND chunk (12 bytes, after the pixel data) may go
                // unnoticed.
                Ok(()) => {
                    let tail = if name.ends_with(".png") { 12 } else { 0 };
                    assert!(
                        cut + tail >= bytes.len(),
                        "{name} cut at {cut} of {} reads fine",
                        bytes.len()
                    )
                }
            }
        }
    }
}

#[test]
fn random_corruption_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    for (name, bytes, read) in samples(dir.path()) {
        let path = dir.path().join(name);
        for _ in 0..60 {
            let mut damaged = bytes.clone();
            for _ in 0..rng.gen_range(1..5) {
                let i = rng.gen_range(0..damaged.len());
                damaged[i] = rng.gen();
            }
            std::fs::write(&path, &damaged).unwrap();
            let _ = read(&path); // an image or an error; a panic fails the test
        }
    }
}

/// CRC-32 (ISO-HDLC) as PNG chunks use it.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xffff_ffffu32;
    for &b in bytes {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn huge_claimed_sizes_are_truncation_not_allocation() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.png");
    // A valid PNG whose IHDR (with a correct CRC) claims 40000×25000 = 10⁹ pixels.
    png16::write_png16(&path, &Image::filled(4, 4, 1, 7u16)).unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[16..20].copy_from_slice(&40_000u32.to_be_bytes());
    bytes[20..24].copy_from_slice(&25_000u32.to_be_bytes());
    let crc = crc32(&bytes[12..29]);
    bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = png16::read_png16_depth(&path).unwrap_err();
    assert!(matches!(err, DataError::Truncated { .. }), "{err}");

    let mut flo_bytes = 202021.25f32.to_le_bytes().to_vec();
    flo_bytes.extend_from_slice(&40_000i32.to_le_bytes());
    flo_bytes.extend_from_slice(&25_000i32.to_le_bytes());
    flo_bytes.resize(100, 0);
    let flo_path = dir.path().join("huge.flo");
    std::fs::write(&flo_path, &flo_bytes).unwrap();
    assert!(matches!(
        flo::read_flo(&flo_path).unwrap_err(),
        DataError::Truncated { actual: 100, .. }
    ));

    let pfm_path = dir.path().join("huge.pfm");
    let mut pfm_bytes = b"PF\n40000 25000\n-1\n".to_vec();
    pfm_bytes.resize(100, 0);
    std::fs::write(&pfm_path, &pfm_bytes).unwrap();
    assert!(matches!(
        pfm::read_pfm(&pfm_path).unwrap_err(),
        DataError::Truncated { actual: 100, .. }
    ));
}

#[test]
fn a_huge_exr_header_is_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("huge.exr");
    exr::write_exr(&path, &Image::filled(8, 8, 1, 1.0f32)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // dataWindow is a box2i (xMin, yMin, xMax, yMax) after its name and type.
    let key = b"dataWindow\0box2i\0";
    let at = bytes.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
    let mut huge = bytes.clone();
    huge[at + 8..at + 12].copy_from_slice(&39_999i32.to_le_bytes());
    huge[at + 12..at + 16].copy_from_slice(&24_999i32.to_le_bytes());
    std::fs::write(&path, &huge).unwrap();
    let err = exr::read_exr(&path).unwrap_err();
    assert!(
        matches!(err, DataError::Truncated { .. } | DataError::Decode { .. }),
        "{err}"
    );
}
