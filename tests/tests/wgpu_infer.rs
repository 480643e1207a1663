//! `tcod infer --device wgpu` against `tcod infer --device flex` on a small synthetic sequence
//! (issue 17 at pipeline level): the same bundle, the same frames, the fused depth compared
//! frame by frame.
//!
//! Frame 0 has no prior (it is its own prior, so d_o = d_t whatever Θ and Φ say); frame 1 is
//! the first fused frame, where Θ and Φ decide the output. From frame 1 on, the two runs can
//! only part through the discrete decisions of the point-cloud update (α < 0.5 keeps a point,
//! else its pixel replaces it; points under ε are removed, pixels with γ < ε never become
//! points): the networks agree to ~1e-6, and one decision flipped by such an error changes
//! the few pixels its point covers in every later prior.
//!
//! 128×96 is above the size where burn's GroupNorm broke on wgpu (Θ's outer layer norm holds
//! 24·96·128 = 294,912 > 2¹⁸ values), so the fault of issue 17 fails this test.
//!
//! The `tcod` of `cargo test --workspace` has wgpu compiled in (this crate's manifest says
//! why). Without a wgpu adapter the test skips, except in CI (`CI` set), where that is a failure.

use std::path::Path;

use tcod_e2e::{random_bundle, read_npy_f32, synth_sequence, tcod};

/// Frames of the sequence: frame 0, the first fused frame and four later ones (about 6 s a
/// frame on lavapipe at this size, 2 cores).
const FRAMES: usize = 6;
/// `WIDTHxHEIGHT` for `tcod synth`.
const SIZE: &str = "128x96";
/// Largest |wgpu − flex| / flex per valid pixel of the first fused frame.
const FIRST_FUSED_TOLERANCE: f32 = 1e-4;
/// A pixel of a later frame "differs" when its relative difference exceeds this, or when it
/// is valid in one run only.
const PIXEL_TOLERANCE: f32 = 1e-4;
/// Largest share of differing pixels in a later frame. Measured: 0 (every pixel within 1e-6
/// of flex in all 10 frames of a 128×96 sequence, for random-init and for the demo's trained
/// bundle; no α within 1e-3 of 0.5 and no γ within 1e-3·ε with random init, so no decision is
/// near flipping). 0.5 % (61 pixels here) leaves room for a handful of flipped decisions on a
/// GPU whose reductions round differently; the GroupNorm fault gave 27–65 %.
const LATER_FRAME_SHARE: f64 = 0.005;

/// How one frame of the wgpu run compares with the flex run.
struct FrameDifference {
    /// Largest |wgpu − flex| / flex over the pixels valid in both.
    max_relative: f32,
    /// Pixels over [`PIXEL_TOLERANCE`] or valid in one run only.
    differing: usize,
    pixels: usize,
}

fn compare(wgpu: &[f32], flex: &[f32]) -> FrameDifference {
    assert_eq!(
        wgpu.len(),
        flex.len(),
        "the two runs' frames differ in size"
    );
    let mut max_relative = 0.0f32;
    let mut differing = 0;
    for (&w, &f) in wgpu.iter().zip(flex) {
        if (w > 0.0) != (f > 0.0) {
            differing += 1;
            continue;
        }
        if f > 0.0 {
            let relative = (w - f).abs() / f;
            max_relative = max_relative.max(relative);
            differing += usize::from(relative > PIXEL_TOLERANCE);
        }
    }
    FrameDifference {
        max_relative,
        differing,
        pixels: flex.len(),
    }
}

fn infer(sequence: &Path, bundle: &Path, out: &Path, device: &str) -> std::process::Output {
    tcod(&[
        "infer",
        "--input",
        sequence.to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
        "--output",
        out.to_str().unwrap(),
        "--device",
        device,
        "--save",
        "npy",
    ])
}

#[test]
fn infer_on_wgpu_matches_flex_on_the_first_fused_frame_and_stays_close() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let sequence = synth_sequence(root, FRAMES, SIZE, 3);
    let bundle = random_bundle(root);

    let wgpu_out = root.join("wgpu");
    let output = infer(&sequence, &bundle, &wgpu_out, "wgpu");
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            !stderr.contains("cargo feature `wgpu`"),
            "the tcod binary under test has no wgpu: build it in the same cargo call as these \
             tests (`cargo test --workspace`; tests/Cargo.toml says why): {stderr}"
        );
        if stderr.contains("no wgpu adapter") {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but this machine has no wgpu adapter (install Mesa's \
                 mesa-vulkan-drivers): {stderr}"
            );
            eprintln!("note: no wgpu adapter, skipping the wgpu pipeline test: {stderr}");
            return;
        }
        panic!("tcod infer --device wgpu failed: {stderr}");
    }
    let flex_out = root.join("flex");
    let output = infer(&sequence, &bundle, &flex_out, "flex");
    assert!(
        output.status.success(),
        "tcod infer --device flex failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );

    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sequence.join("sequence.json")).unwrap())
            .unwrap();
    let names: Vec<&str> = meta["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), FRAMES);
    for (i, name) in names.iter().enumerate() {
        let file = format!("depth/{name}.npy");
        let flex = read_npy_f32(&flex_out.join(&file));
        let difference = compare(&read_npy_f32(&wgpu_out.join(&file)), &flex);
        let valid = flex.iter().filter(|&&d| d > 0.0).count();
        assert!(
            valid * 2 > flex.len(),
            "frame {name}: only {valid} valid pixels"
        );
        eprintln!(
            "frame {name}: max relative difference {:.2e}, {} of {} pixels over {PIXEL_TOLERANCE:e}",
            difference.max_relative, difference.differing, difference.pixels
        );
        if i <= 1 {
            // Frame 0 is d_t itself on both devices; frame 1 is the first fused frame.
            assert_eq!(
                difference.differing, 0,
                "frame {name}: some pixels differ (or are valid in one run only)"
            );
            assert!(
                difference.max_relative <= FIRST_FUSED_TOLERANCE,
                "frame {name}: wgpu differs from flex by {:.2e} relative",
                difference.max_relative
            );
        } else {
            let share = difference.differing as f64 / difference.pixels as f64;
            assert!(
                share <= LATER_FRAME_SHARE,
                "frame {name}: {:.2} % of the pixels differ by more than {PIXEL_TOLERANCE:e} \
                 (bound {:.1} %)",
                100.0 * share,
                100.0 * LATER_FRAME_SHARE
            );
        }
    }
}
