//! `datasets/blender/render.py` with a real Blender: one sequence × 4 frames at 96×64 with few
//! samples, checked with `tcod check` (z-depth, OpenCV world-to-camera poses, forward flow),
//! its moving figures against their mask, the stereo baseline, the determinism of the scene
//! description, and a few fine-tuning steps of `configs/temporal-finetune.toml` on it.
//!
//! Without Blender the tests skip, saying so, except in CI (`CI` set and not `0`/`false`, as
//! `.ci/run` exports it), where a missing Blender is a failure: `.ci/run` installs it.
//! `BLENDER` names the executable (default `blender` on the `PATH`).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use tcod_data::Sequence;
use tcod_e2e::tcod;
use tcod_geometry::sampling::sample_depth;
use tcod_geometry::{is_valid_depth, nalgebra::Vector3};

const SEED: &str = "7";
const BASELINE: f64 = 0.12;
const RENDER_ARGS: [&str; 12] = [
    "--sequences",
    "1",
    "--frames",
    "4",
    "--size",
    "96x64",
    "--seed",
    SEED,
    "--samples",
    "8",
    "--baseline",
    "0.12",
];

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| !v.is_empty() && v != "0" && v.to_lowercase() != "false")
}

/// The Blender executable, or `None` (after saying so) where it is absent outside CI.
fn blender() -> Option<PathBuf> {
    let program = std::env::var_os("BLENDER")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("blender"));
    let found = Command::new(&program)
        .args(["-b", "--factory-startup", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some(program);
    }
    assert!(
        !in_ci(),
        "CI is set but Blender ({}) does not run: .ci/run installs it with apt-get",
        program.display()
    );
    eprintln!(
        "note: Blender ({}) is not installed; skipping the Blender render tests",
        program.display()
    );
    None
}

/// Runs the render script with `args` after `--`; panics with its output when it fails.
fn run_script(blender: &Path, out: &Path, args: &[&str]) -> String {
    let script = repo_root().join("datasets/blender/render.py");
    let output = Command::new(blender)
        .args(["-b", "--factory-startup", "-P"])
        .arg(&script)
        .arg("--")
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .expect("Blender starts");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(
        output.status.success(),
        "render.py {args:?} failed: {}\n{}",
        String::from_utf8_lossy(&output.stderr),
        stdout
    );
    stdout
}

/// The sequence folder `seq_0000` of the shared test render (made once per test binary).
fn rendered() -> Option<&'static Path> {
    static RENDER: OnceLock<Option<PathBuf>> = OnceLock::new();
    RENDER
        .get_or_init(|| {
            let blender = blender()?;
            let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("blender-render");
            if out.exists() {
                std::fs::remove_dir_all(&out).unwrap();
            }
            let started = std::time::Instant::now();
            let log = run_script(&blender, &out, &RENDER_ARGS);
            eprintln!(
                "rendered 1 sequence x 4 frames x 2 cameras at 96x64 in {:.1} s\n{}",
                started.elapsed().as_secs_f64(),
                log.lines()
                    .filter(|l| l.starts_with("probe") || l.starts_with("sequence"))
                    .collect::<Vec<_>>()
                    .join("\n")
            );
            Some(out.join("seq_0000"))
        })
        .as_deref()
}

fn check_json(dir: &Path) -> (Option<i32>, Value) {
    let output = tcod(&["check", dir.to_str().unwrap(), "--format", "json"]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let report: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| {
        panic!(
            "tcod check prints one JSON object ({e}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    });
    (output.status.code(), report)
}

#[test]
fn both_cameras_reproject_their_static_scene_within_one_percent() {
    let Some(seq) = rendered() else { return };
    let probe: Value = serde_json::from_str(
        &std::fs::read_to_string(seq.parent().unwrap().join("probe.json")).unwrap(),
    )
    .unwrap();
    eprintln!("probe: {probe}");
    for camera in ["left", "right"] {
        let dir = seq.join(camera);
        assert!(
            !dir.join("depth").exists(),
            "{camera}: no depth/ (d_t comes later)"
        );
        let (code, report) = check_json(&dir);
        let error = report["median_reprojection_error"].as_f64().unwrap();
        eprintln!(
            "{camera}: median static reprojection error {:.4} %, hypotheses {}, flow {}",
            error * 100.0,
            report["hypotheses"],
            report["flow"]
        );
        assert_eq!(
            report["warnings"],
            Value::Array(vec![]),
            "{camera}: {report}"
        );
        assert_eq!(code, Some(0), "{camera}: {report}");
        assert!(error < 0.01, "{camera}: static error {error} ≥ 1 %");
        assert_eq!(report["depth_source"], "gt");
        assert!(report["has_dynamic"].as_bool().unwrap() && report["has_flow"].as_bool().unwrap());
        assert!(
            report["points_compared"].as_u64().unwrap() > 2000,
            "{report}"
        );
        // The stored poses fit better than every reinterpretation (inverted, OpenGL axes).
        for hypothesis in report["hypotheses"].as_array().unwrap().iter().skip(1) {
            let other = hypothesis["median_reprojection_error"].as_f64().unwrap();
            assert!(other > 3.0 * error, "{camera}: {hypothesis} vs {error}");
        }
    }
}

/// Median of a non-empty list.
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Relative depth errors of frame `from`'s pixels reprojected into frame `to` (bilinear depth
/// there), split into pixels the mask marks as moving and static ones; static pixels that land
/// on a figure of frame `to` (occluded by it) are left out.
fn reprojection_errors(seq: &Sequence, from: usize, to: usize) -> (Vec<f64>, Vec<f64>) {
    let depth = seq.read_gt(from).unwrap().unwrap();
    let mask = seq.read_dynamic(from).unwrap().unwrap();
    let target = seq.read_gt(to).unwrap().unwrap();
    let target_mask = seq.read_dynamic(to).unwrap().unwrap();
    let k = seq.intrinsics();
    let (mut moving, mut fixed) = (Vec::new(), Vec::new());
    for y in 0..seq.height() {
        for x in 0..seq.width() {
            let z = depth.get(x, y, 0);
            assert!(
                is_valid_depth(z),
                "the closed room gives every pixel a depth"
            );
            let world = seq
                .pose(from)
                .camera_to_world_point(&k.unproject(x as f64, y as f64, z as f64));
            let camera: Vector3<f64> = seq.pose(to).world_to_camera_point(&world);
            let Some((u, v, zt)) = k.project(&camera) else {
                continue;
            };
            let Some(d) = sample_depth(&target, u, v) else {
                continue;
            };
            let error = (zt - d as f64).abs() / d as f64;
            let (tx, ty) = (u.round() as usize, v.round() as usize);
            if mask.get(x, y, 0) > 0 {
                moving.push(error);
            } else if target_mask.get(tx, ty, 0) == 0 {
                fixed.push(error);
            }
        }
    }
    (moving, fixed)
}

#[test]
fn the_figures_are_in_the_mask_and_really_move() {
    let Some(seq) = rendered() else { return };
    for camera in ["left", "right"] {
        let seq = Sequence::open(seq.join(camera)).unwrap();
        for i in 0..seq.frame_count() {
            let mask = seq.read_dynamic(i).unwrap().unwrap();
            let share = mask.data().iter().filter(|&&m| m > 0).count() as f64
                / (seq.width() * seq.height()) as f64;
            assert!(
                (0.01..0.8).contains(&share),
                "{camera} frame {i}: the figures cover {share} of the image"
            );
        }
        let (moving, fixed) = reprojection_errors(&seq, 0, seq.frame_count() - 1);
        let (moving_median, fixed_median) = (median(moving.clone()), median(fixed.clone()));
        // Unmasked pixels that do not reproject: occlusion edges only, never a whole figure.
        let fixed_outliers =
            fixed.iter().filter(|&&e| e > 0.05).count() as f64 / fixed.len() as f64;
        let moving_large =
            moving.iter().filter(|&&e| e > 0.05).count() as f64 / moving.len() as f64;
        eprintln!(
            "{camera}: frame 0 -> {}: figures' median error {:.2} % ({:.0} % of them above 5 %), \
             static {:.4} % ({:.1} % above 5 %)",
            seq.frame_count() - 1,
            moving_median * 100.0,
            moving_large * 100.0,
            fixed_median * 100.0,
            fixed_outliers * 100.0
        );
        assert!(fixed_median < 0.01, "{camera}: static {fixed_median}");
        assert!(
            fixed_outliers < 0.03,
            "{camera}: {fixed_outliers} of the static pixels move: the mask misses moving parts"
        );
        assert!(
            moving_large > 0.25 && moving_median > 10.0 * fixed_median,
            "{camera}: the figures barely move: median {moving_median}, {moving_large} above 5 %"
        );
    }
}

#[test]
fn the_right_camera_sits_one_baseline_to_the_right_of_the_left() {
    let Some(seq) = rendered() else { return };
    let left = Sequence::open(seq.join("left")).unwrap();
    let right = Sequence::open(seq.join("right")).unwrap();
    assert_eq!(left.intrinsics(), right.intrinsics());
    assert_eq!(left.frame_count(), right.frame_count());
    let scene: Value =
        serde_json::from_str(&std::fs::read_to_string(seq.join("scene.json")).unwrap()).unwrap();
    assert_eq!(scene["camera"]["baseline"].as_f64(), Some(BASELINE));
    for i in 0..left.frame_count() {
        // The right camera's centre in the left camera's frame: (b, 0, 0), same orientation.
        let centre = left.pose(i).world_to_camera_point(&right.pose(i).centre());
        assert!(
            (centre - Vector3::new(BASELINE, 0.0, 0.0)).norm() < 1e-5,
            "frame {i}: right centre at {centre} in the left camera"
        );
        let relative = left.pose(i).rotation() * right.pose(i).rotation().transpose();
        assert!(
            (relative - tcod_geometry::nalgebra::Matrix3::identity()).norm() < 1e-5,
            "frame {i}: the cameras are not parallel: {relative}"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_scene_description() {
    let Some(seq) = rendered() else { return };
    let blender = blender().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let describe = |name: &str, seed: &str| {
        let out = dir.path().join(name);
        let mut args = RENDER_ARGS.to_vec();
        args[7] = seed;
        args.push("--describe-only");
        run_script(&blender, &out, &args);
        std::fs::read_to_string(out.join("seq_0000/scene.json")).unwrap()
    };
    let rendered_scene = std::fs::read_to_string(seq.join("scene.json")).unwrap();
    let first = describe("a", SEED);
    let again = describe("b", SEED);
    let other = describe("c", "8");
    assert_eq!(first, again, "two descriptions of seed {SEED} differ");
    assert_eq!(
        first, rendered_scene,
        "the render's scene.json is not its seed's description"
    );
    assert_ne!(first, other, "seeds 7 and 8 describe the same scene");
    let scene: Value = serde_json::from_str(&first).unwrap();
    let figures = scene["figures"].as_array().unwrap();
    assert!(figures.len() >= 2, "several figures: {}", figures.len());
    assert_eq!(
        scene["trajectories"]["camera_rig"]
            .as_array()
            .unwrap()
            .len(),
        4,
        "one rig pose per frame"
    );
}

/// bad-2 of a matched sequence against its ground truth: the share of pixels with ground truth
/// whose disparity (focal·baseline/z) is missing or more than 2 px off, and the mean |error| in
/// pixels over the pixels the matcher kept.
fn bad2_and_error(matched: &Path) -> (f64, f64) {
    let seq = Sequence::open(matched).unwrap();
    let scale = seq.intrinsics().fx * BASELINE;
    let (mut bad, mut total, mut kept, mut error) = (0usize, 0usize, 0usize, 0f64);
    for i in 0..seq.frame_count() {
        let estimate = seq.read_depth(i).unwrap();
        let truth = seq
            .read_gt(i)
            .unwrap()
            .expect("the render has ground truth");
        for (&z, &t) in estimate.data().iter().zip(truth.data()) {
            if !is_valid_depth(t) {
                continue;
            }
            total += 1;
            if !is_valid_depth(z) {
                bad += 1;
                continue;
            }
            let off = (scale / z as f64 - scale / t as f64).abs();
            bad += usize::from(off > 2.0);
            kept += 1;
            error += off;
        }
    }
    (bad as f64 / total.max(1) as f64, error / kept.max(1) as f64)
}

/// The renders' path-tracing noise differs between the two cameras, so it decides an
/// unsmoothed census: the matcher measures that and smooths the pairs first (tcod-stereo's
/// `prefilter`). At this render's 8 samples the measured bad-2 was 87 % unsmoothed (OpenCV's
/// SGBM 77 %) and 32 % smoothed; since smoothed pairs take the stricter uniqueness margin, the
/// stiffer P1 and the edge erosion (tcod-stereo's `smoothed_*` settings, which trade coverage
/// for a lower mean error), 54 % at a mean error of 0.51 px over the pixels kept.
#[test]
fn the_matcher_smooths_the_noisy_renders_and_matches_most_of_them() {
    let Some(seq) = rendered() else { return };
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, prefilter: &str| -> ((f64, f64), String) {
        let out = dir.path().join(name);
        let (left, right) = (seq.join("left"), seq.join("right"));
        let output = tcod(&[
            "stereo",
            "--left",
            left.to_str().unwrap(),
            "--right",
            right.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--prefilter",
            prefilter,
        ]);
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        assert!(
            output.status.success(),
            "tcod stereo --prefilter {prefilter}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        (bad2_and_error(&out), stdout)
    };
    let ((smoothed, smoothed_error), summary) = run("auto", "auto");
    let ((unsmoothed, unsmoothed_error), _) = run("off", "off");
    eprintln!(
        "bad-2 / mean error: {smoothed:.3} / {smoothed_error:.3} px measured and smoothed, \
         {unsmoothed:.3} / {unsmoothed_error:.3} px unsmoothed"
    );
    assert!(
        summary.contains("4 of 4 pairs smoothed before the census"),
        "{summary}"
    );
    assert!(smoothed < 0.6, "bad-2 {smoothed}");
    assert!(smoothed < unsmoothed - 0.3, "{smoothed} vs {unsmoothed}");
    // The stricter settings of smoothed pairs keep fewer pixels for a lower error on those kept.
    assert!(smoothed_error < 0.6, "mean error {smoothed_error} px");
}

/// The trained f32 tensors of a safetensors file, by name: batch norm's running statistics,
/// which every training forward pass moves whatever the learning rate, are left out.
fn safetensors(path: &Path) -> Vec<(String, Vec<f32>)> {
    let bytes = std::fs::read(path).unwrap();
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&bytes[8..8 + header_len]).unwrap();
    let data = &bytes[8 + header_len..];
    let mut tensors: Vec<(String, Vec<f32>)> = header
        .as_object()
        .unwrap()
        .iter()
        .filter(|(name, info)| {
            *name != "__metadata__" && !name.contains("running_") && info["dtype"] == "F32"
        })
        .map(|(name, info)| {
            let range = &info["data_offsets"];
            let (start, end) = (
                range[0].as_u64().unwrap() as usize,
                range[1].as_u64().unwrap() as usize,
            );
            let values = data[start..end]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            (name.clone(), values)
        })
        .collect();
    tensors.sort_by(|a, b| a.0.cmp(&b.0));
    tensors
}

/// `configs/temporal-finetune.toml` with tiny crops and batches, two steps, no VGG term (its
/// weights are a download), and the render as its only source.
fn finetune_recipe(render: &Path, learning_rate: &str) -> String {
    let text = std::fs::read_to_string(repo_root().join("configs/temporal-finetune.toml")).unwrap();
    let mut replaced = text.clone();
    for (key, value) in [
        ("learning_rate", learning_rate),
        ("batch_size", "2"),
        ("crop", "[48, 64]"),
        ("checkpoint_every", "2"),
        ("epochs", "1\nsteps = 2"),
        ("vgg", "0.0"),
        ("workers", "1"),
    ] {
        let line = replaced
            .lines()
            .find(|l| l.split('=').next().is_some_and(|k| k.trim() == key))
            .unwrap_or_else(|| panic!("configs/temporal-finetune.toml has no `{key} =` line"))
            .to_string();
        replaced = replaced.replacen(&line, &format!("{key} = {value}"), 1);
    }
    let root = render.join("seq_*").join("*");
    format!(
        "{replaced}\n[[data.sources]]\nkind = \"blender\"\nroot = {:?}\nestimator = \"stereo\"\n",
        root.to_str().unwrap()
    )
}

#[test]
fn a_few_fine_tuning_steps_run_on_the_renders_from_a_checkpoint() {
    let Some(seq) = rendered() else { return };
    let render = seq.parent().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let train = |name: &str, learning_rate: &str, init: Option<&Path>| -> PathBuf {
        let recipe = dir.path().join(format!("{name}.toml"));
        std::fs::write(&recipe, finetune_recipe(render, learning_rate)).unwrap();
        let out = dir.path().join(name);
        let mut args = vec![
            "train".to_string(),
            "temporal".into(),
            "--config".into(),
            recipe.to_str().unwrap().into(),
            "--out".into(),
            out.to_str().unwrap().into(),
        ];
        if let Some(init) = init {
            args.extend(["--init".into(), init.to_str().unwrap().into()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let output = tcod(&args);
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success(),
            "tcod {args:?} failed: {}\n{stdout}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!(stdout.contains("2 steps"), "{stdout}");
        let losses: Vec<f64> = std::fs::read_to_string(out.join("log.jsonl"))
            .unwrap()
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter_map(|v| v.get("loss").and_then(Value::as_f64))
            .collect();
        assert!(
            !losses.is_empty() && losses.iter().all(|l| l.is_finite() && *l > 0.0),
            "{name}: losses {losses:?}"
        );
        out
    };
    // A checkpoint that differs clearly from a fresh initialisation (two large steps), then the
    // fine-tuning recipe's own learning rate from it.
    let checkpoint = train("checkpoint", "1e-3", None);
    let finetuned = train("finetuned", "1e-6", Some(&checkpoint));
    let fresh = train("fresh", "1e-6", None);
    let weights = |run: &Path| safetensors(&run.join("final/temporal.safetensors"));
    let (start, after, scratch) = (weights(&checkpoint), weights(&finetuned), weights(&fresh));
    let distance = |a: &[(String, Vec<f32>)], b: &[(String, Vec<f32>)]| {
        let (mut diff, mut norm) = (0.0f64, 0.0f64);
        for ((name_a, x), (name_b, y)) in a.iter().zip(b) {
            assert_eq!(name_a, name_b);
            for (p, q) in x.iter().zip(y) {
                diff += ((p - q) as f64).powi(2);
                norm += (*p as f64).powi(2);
            }
        }
        (diff / norm).sqrt()
    };
    let moved = distance(&start, &after);
    let from_scratch = distance(&start, &scratch);
    eprintln!(
        "fine-tuning moved the checkpoint by {moved:.2e} (relative); a fresh start is {from_scratch:.2e} away"
    );
    assert_eq!(start.len(), after.len());
    assert!(
        moved > 0.0,
        "two fine-tuning steps left every weight unchanged"
    );
    assert!(
        moved < 0.1 * from_scratch,
        "the fine-tuned weights ({moved}) are not near the checkpoint they started from ({from_scratch})"
    );
}
