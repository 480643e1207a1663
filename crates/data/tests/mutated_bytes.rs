//! Property tests: every reader of `formats` and `Sequence::open`, fed valid files with a few
//! structured mutations (bytes overwritten with boundary values, cuts, insertions, a copied
//! block), returns an image or an error that names the file — never a panic, never an image of
//! another size than its header's, never a hang. Case counts are bounded so CI stays fast.

use proptest::prelude::*;
use std::path::Path;
use tcod_data::formats::{exr, flo, npy, pfm, ply, png16, rgb, sintel, Endian};
use tcod_data::{DataError, Sequence};
use tcod_geometry::{Image, Intrinsics, Pose};

type Reader = fn(&Path) -> Result<(), DataError>;

/// One change to a file's bytes; positions are fractions of the length so every mutation fits.
#[derive(Clone, Debug)]
enum Mutation {
    Set { at: f64, value: u8 },
    Cut { at: f64 },
    Insert { at: f64, bytes: Vec<u8> },
    CopyBlock { from: f64, to: f64, length: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let fraction = 0.0..1.0f64;
    let boundary = prop_oneof![
        Just(0u8),
        Just(0xff),
        Just(0x7f),
        Just(0x80),
        Just(b'9'),
        Just(b'-'),
        any::<u8>()
    ];
    prop_oneof![
        4 => (fraction.clone(), boundary).prop_map(|(at, value)| Mutation::Set { at, value }),
        1 => fraction.clone().prop_map(|at| Mutation::Cut { at }),
        1 => (fraction.clone(), prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(at, bytes)| Mutation::Insert { at, bytes }),
        1 => (fraction.clone(), fraction, 1..64usize)
            .prop_map(|(from, to, length)| Mutation::CopyBlock { from, to, length }),
    ]
}

fn apply(bytes: &mut Vec<u8>, mutation: &Mutation) {
    let index = |f: f64, len: usize| ((f * len as f64) as usize).min(len.saturating_sub(1));
    if bytes.is_empty() {
        return;
    }
    match mutation {
        Mutation::Set { at, value } => {
            let i = index(*at, bytes.len());
            bytes[i] = *value;
        }
        Mutation::Cut { at } => bytes.truncate(index(*at, bytes.len())),
        Mutation::Insert { at, bytes: extra } => {
            let i = index(*at, bytes.len());
            bytes.splice(i..i, extra.iter().copied());
        }
        Mutation::CopyBlock { from, to, length } => {
            let (from, to) = (index(*from, bytes.len()), index(*to, bytes.len()));
            let block: Vec<u8> = bytes[from..(from + length).min(bytes.len())].to_vec();
            let end = (to + block.len()).min(bytes.len());
            bytes[to..end].copy_from_slice(&block[..end - to]);
        }
    }
}

/// (file name, valid bytes, reader) for every format.
fn samples() -> Vec<(&'static str, Vec<u8>, Reader)> {
    let dir = tempfile::tempdir().unwrap();
    let depth = Image::from_fn(9, 7, 1, |x, y, _| 0.5 + (x * y) as f32 * 0.01);
    let colour = Image::from_fn(9, 7, 3, |x, y, c| ((x + y + c) % 4) as f32 / 3.0);
    let flow = Image::from_fn(9, 7, 2, |x, _, c| x as f32 - c as f32);
    let path = |name: &str| dir.path().join(name);
    npy::write_npy(path("a.npy"), &depth).unwrap();
    png16::write_png16_depth(path("a16.png"), &depth).unwrap();
    rgb::write_rgb(path("a.png"), &colour).unwrap();
    rgb::write_rgb(path("a.jpg"), &colour).unwrap();
    flo::write_flo(path("a.flo"), &flow).unwrap();
    exr::write_exr(path("a.exr"), &depth).unwrap();
    pfm::write_pfm(path("a.pfm"), &colour, Endian::Little).unwrap();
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
    let read = |name: &str| std::fs::read(path(name)).unwrap();
    // A reader's image must have the size of a header it trusts: checked by `Image` itself
    // (data length = width × height × channels), and here by the channel count.
    vec![
        ("x.npy", read("a.npy"), |p| {
            npy::read_npy(p).map(|i| assert_eq!(i.channels(), 1))
        }),
        ("x16.png", read("a16.png"), |p| {
            png16::read_png16_depth(p).map(|i| assert_eq!(i.channels(), 1))
        }),
        ("x.png", read("a.png"), |p| {
            rgb::read_rgb(p).map(|i| assert_eq!(i.channels(), 3))
        }),
        ("x.jpg", read("a.jpg"), |p| {
            rgb::read_rgb(p).map(|i| assert_eq!(i.channels(), 3))
        }),
        ("m.png", read("a.png"), |p| {
            rgb::read_mask(p).map(|i| assert_eq!(i.channels(), 1))
        }),
        ("x.flo", read("a.flo"), |p| {
            flo::read_flo(p).map(|i| assert_eq!(i.channels(), 2))
        }),
        ("x.exr", read("a.exr"), |p| exr::read_exr(p).map(drop)),
        ("x.pfm", read("a.pfm"), |p| pfm::read_pfm(p).map(drop)),
        ("x.dpt", read("a.dpt"), |p| {
            sintel::read_dpt(p).map(|i| assert_eq!(i.channels(), 1))
        }),
        ("x.cam", read("a.cam"), |p| sintel::read_cam(p).map(drop)),
        ("x.ply", read("a.ply"), |p| ply::read_ply(p).map(drop)),
    ]
}

fn check_reader(name: &str, valid: &[u8], read: Reader, mutations: &[Mutation]) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    let mut bytes = valid.to_vec();
    for m in mutations {
        apply(&mut bytes, m);
    }
    std::fs::write(&path, &bytes).unwrap();
    if let Err(error) = read(&path) {
        assert_eq!(error.path(), path, "{name}: {error}");
        assert!(error.to_string().contains(name), "{name}: {error}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn every_reader_survives_mutated_bytes(mutations in prop::collection::vec(mutation(), 1..4)) {
        for (name, valid, read) in samples() {
            check_reader(name, &valid, read, &mutations);
        }
    }

    #[test]
    fn sequence_json_survives_mutated_bytes(mutations in prop::collection::vec(mutation(), 1..4)) {
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("seq");
        let depth = Image::from_fn(8, 6, 1, |_, _, _| 2.0f32);
        let colour = Image::from_fn(8, 6, 3, |_, _, _| 0.5f32);
        let k = Intrinsics::new(8.0, 8.0, 4.0, 3.0).unwrap();
        let mut writer =
            tcod_data::SequenceWriter::create(&seq, 8, 6, k, tcod_data::DepthFormat::Npy).unwrap();
        for name in ["a", "b"] {
            writer
                .write_frame(tcod_data::FrameData {
                    name,
                    pose: Pose::identity(),
                    rgb: &colour,
                    depth: &depth,
                    gt: None,
                    flow: None,
                    dynamic: None,
                })
                .unwrap();
        }
        writer.finish().unwrap();
        let json = seq.join("sequence.json");
        let mut bytes = std::fs::read(&json).unwrap();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        std::fs::write(&json, &bytes).unwrap();
        match Sequence::open(&seq) {
            Err(error) => prop_assert!(error.to_string().contains(&seq.display().to_string()), "{}", error),
            // A sequence that still opens must still be consistent with its files or say why.
            Ok(sequence) => {
                if let Err(error) = sequence.verify() {
                    prop_assert!(error.to_string().contains(&seq.display().to_string()), "{}", error);
                }
            }
        }
    }
}
