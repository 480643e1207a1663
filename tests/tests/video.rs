//! `tcod infer --save video` and `tcod eval --video`: an animated PNG of the whole sequence
//! that decodes back (png crate) to one frame per sequence frame, all of one size, and labelled
//! per-frame pictures in vis/.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use tcod_e2e::{random_bundle, run_ok_output, synth_sequence, tcod};

/// Runs `tcod`, which must exit 0, and returns what it printed on both streams.
fn run_ok(args: &[&str]) -> String {
    let output = run_ok_output(args);
    String::from_utf8_lossy(&output.stdout).into_owned() + &String::from_utf8_lossy(&output.stderr)
}

/// Frames, and (width, height) of every frame, of an animated PNG.
fn decode_apng(path: &Path) -> (u32, Vec<(u32, u32)>, (u32, u32)) {
    let decoder = png::Decoder::new(BufReader::new(File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let control = reader
        .info()
        .animation_control
        .expect("an animated PNG (acTL chunk)");
    let size = (reader.info().width, reader.info().height);
    let mut buffer = vec![0u8; reader.output_buffer_size().unwrap()];
    let mut frames = Vec::new();
    for _ in 0..control.num_frames {
        let info = reader.next_frame(&mut buffer).unwrap();
        frames.push((info.width, info.height));
    }
    (control.num_frames, frames, size)
}

fn png_size(path: &Path) -> (u32, u32) {
    let reader = png::Decoder::new(BufReader::new(File::open(path).unwrap()))
        .read_info()
        .unwrap();
    (reader.info().width, reader.info().height)
}

#[test]
fn infer_and_eval_write_animated_comparisons_of_the_whole_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let sequence = synth_sequence(root, 4, "64x48", 3);
    let bundle = random_bundle(root);
    let out = root.join("out");
    let printed = run_ok(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--save",
        "npy,vis,video",
    ]);
    let comparison = out.join("comparison.png");
    assert!(
        printed.contains(&comparison.display().to_string()),
        "the run names its comparison: {printed}"
    );
    let (frames, sizes, size) = decode_apng(&comparison);
    assert_eq!(frames, 4, "one frame per sequence frame");
    assert!(sizes.iter().all(|&s| s == size), "{sizes:?}");
    // Four 64-px panels (RGB, input, fused, ground truth) enlarged 4× and a colour bar.
    assert!(size.0 > 4 * 256 && size.0 < 4 * 256 + 200, "{size:?}");
    assert!(size.1 > 192, "{size:?}");
    // The per-frame pictures: five panels (RGB, input, prior, fused, truth) and a bar; the
    // weights picture three panels and one or two bars.
    let first = out.join("vis/000000.png");
    let (w, h) = png_size(&first);
    assert!(w > 5 * 256 && h > 192, "{w}x{h}");
    let (ww, _) = png_size(&out.join("vis/000000_weights.png"));
    assert!(ww > 3 * 256 && ww < w, "{ww}");

    let video = root.join("eval.png");
    let printed = run_ok(&[
        "eval",
        "--sequence",
        sequence.to_str().unwrap(),
        "--pred",
        out.to_str().unwrap(),
        "--video",
        video.to_str().unwrap(),
    ]);
    assert!(printed.contains("animated comparison"), "{printed}");
    let (frames, _, eval_size) = decode_apng(&video);
    assert_eq!(frames, 4);
    assert_eq!(eval_size.0, size.0, "the same four panels and bar");

    // A --video into a missing folder is refused before any work, naming the flag.
    let output = tcod(&[
        "eval",
        "--sequence",
        sequence.to_str().unwrap(),
        "--video",
        root.join("missing/v.png").to_str().unwrap(),
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("--video"), "{stderr}");

    // An .mp4 name would be both the animation and its MP4 beside it: refused.
    let output = tcod(&[
        "eval",
        "--sequence",
        sequence.to_str().unwrap(),
        "--video",
        root.join("v.mp4").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("must end in .png"), "{stderr}");
}
