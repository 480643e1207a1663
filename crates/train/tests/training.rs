//! Training runs on burn-train: the loss falls on a fixed batch, a resumed run reproduces the
//! uninterrupted one, run folders from other recipes are refused, Φ leaves Θ alone, and bad
//! setups fail before the first step.

use std::path::Path;

use tcod_train::recipe::{Network, Recipe};
use tcod_train::run::{train, TrainRequest, TrainSummary};
use tcod_train::sources::config::SyntheticData;

/// A tiny recipe on two synthetic sequences of 4 frames at 48×32 (one held out).
fn tiny(network: Network, fixed_batch: bool) -> Recipe {
    let mut recipe = match network {
        Network::Temporal => Recipe::paper_temporal(),
        Network::Spatial => Recipe::paper_spatial(),
    };
    recipe.learning_rate = 1e-3;
    recipe.weight_decay = 0.0;
    recipe.batch_size = 2;
    recipe.crop = [32, 48];
    recipe.steps = Some(6);
    recipe.checkpoint_every = 3;
    recipe.temporal_loss.vgg = 0.0;
    recipe.data.workers = 1;
    recipe.data.phi_input = tcod_train::samples::PhiInput::Depth;
    recipe.data.synthetic = Some(SyntheticData {
        preset: "quickstart".into(),
        sequences: 1,
        validation_sequences: 1,
        frames: if fixed_batch { 2 } else { 4 },
        width: 48,
        height: 32,
        seed: 3,
        estimator: "stereo".into(),
    });
    if fixed_batch {
        // Two frames, whole-frame crops, no augmentation: every step sees the same batch.
        recipe.augmentation = tcod_train::augment::Augmentation::none();
    }
    recipe
}

fn run(recipe: &Recipe, out: &Path, resume: bool) -> Result<TrainSummary, String> {
    train(TrainRequest {
        recipe: recipe.clone(),
        out: out.to_owned(),
        init: None,
        resume,
        force: false,
        device: tcod_nets::default_device(),
        devices: Vec::new(),
        temporal: None,
    })
    .map_err(|e| e.to_string())
}

#[test]
fn a_few_steps_on_a_fixed_batch_lower_both_losses() {
    for network in [Network::Temporal, Network::Spatial] {
        let dir = tempfile::tempdir().unwrap();
        let mut recipe = tiny(network, true);
        recipe.steps = Some(8);
        recipe.checkpoint_every = 8;
        let summary = run(&recipe, dir.path(), false).unwrap();
        let losses = &summary.losses;
        assert_eq!(losses.len(), 8, "{network:?}: {losses:?}");
        let first = losses[0];
        let last = losses[losses.len() - 1];
        assert!(last < 0.9 * first, "{network:?}: loss {first} → {last}");
        // The run folder: resolved config, log lines, final weights in the release layout.
        let log = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
        let steps: Vec<serde_json::Value> = log
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert!(
            steps.iter().any(|l| l.get("val_loss").is_some()),
            "no validation line"
        );
        let first_line = &steps[0];
        for key in ["step", "epoch", "loss", "lr", "samples_per_s"] {
            assert!(
                first_line.get(key).is_some(),
                "{key} missing in {first_line}"
            );
        }
        let weights = summary.final_weights.unwrap();
        assert!(weights.is_file());
        assert!(dir.path().join("config.toml").is_file());
    }
}

#[test]
fn a_resumed_run_gives_the_losses_of_the_uninterrupted_one() {
    let recipe = tiny(Network::Temporal, false);
    let whole = tempfile::tempdir().unwrap();
    let uninterrupted = run(&recipe, whole.path(), false).unwrap();
    assert_eq!(uninterrupted.losses.len(), 6);

    // The same run as if stopped during its second round: the checkpoints of round 1 only.
    let stopped = tempfile::tempdir().unwrap();
    copy_dir(whole.path(), stopped.path());
    for name in ["model", "optim", "scheduler"] {
        std::fs::remove_file(stopped.path().join(format!("checkpoints/{name}-2.bpk"))).unwrap();
    }
    std::fs::remove_dir_all(stopped.path().join("final")).unwrap();
    let resumed = run(&recipe, stopped.path(), true).unwrap();
    assert_eq!(resumed.resumed_from_step, 3);
    assert_eq!(resumed.losses.len(), 3);
    for (a, b) in resumed.losses.iter().zip(&uninterrupted.losses[3..]) {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "resumed {a} vs {b}"
        );
    }
    // The log holds each step once.
    let log = std::fs::read_to_string(stopped.path().join("log.jsonl")).unwrap();
    let steps: Vec<u64> = log
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("loss").is_some())
        .filter_map(|v| v["step"].as_u64())
        .collect();
    assert_eq!(steps, vec![1, 2, 3, 4, 5, 6]);
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn a_run_folder_of_another_recipe_is_refused_with_the_differing_keys() {
    let dir = tempfile::tempdir().unwrap();
    let mut recipe = tiny(Network::Temporal, true);
    recipe.steps = Some(1);
    recipe.checkpoint_every = 1;
    run(&recipe, dir.path(), false).unwrap();
    let mut other = recipe.clone();
    other.learning_rate = 5e-3;
    let err = run(&other, dir.path(), true).unwrap_err();
    assert!(err.contains("learning_rate"), "{err}");
    // A finished run is trained again only with --force.
    let err = run(&recipe, dir.path(), false).unwrap_err();
    assert!(err.contains("--force") && err.contains("finished"), "{err}");
}

#[test]
fn bad_setups_fail_before_any_step_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let mut recipe = tiny(Network::Temporal, true);
    recipe.temporal_loss.vgg = 0.05;
    let err = run(&recipe, dir.path(), false).unwrap_err();
    assert!(err.contains("vgg_weights"), "{err}");
    assert!(!dir.path().join("log.jsonl").exists(), "a step ran");

    let mut recipe = tiny(Network::Temporal, true);
    recipe.data.sequences = vec!["/nonexistent/sequence".into()];
    let err = run(&recipe, dir.path(), false).unwrap_err();
    assert!(err.contains("/nonexistent/sequence"), "{err}");

    let mut recipe = tiny(Network::Spatial, true);
    recipe.data.phi_input = tcod_train::samples::PhiInput::Fused;
    let err = run(&recipe, dir.path(), false).unwrap_err();
    assert!(err.contains("--temporal"), "{err}");
}

/// Θ trained where the prior is right (reprojected ground truth) and d_t is a noisy estimate
/// learns to keep the prior (α < 0.5); the exported weights, re-imported in either α
/// convention, give the very α of the run's final weights.
#[test]
fn a_theta_that_favours_the_prior_keeps_doing_so_after_export_and_reimport() {
    use tcod_nets::{
        AlphaConvention, FusionNetWeights, Precision, SafetensorsOptions, TemporalFusionNet,
    };
    let dir = tempfile::tempdir().unwrap();
    let mut recipe = tiny(Network::Temporal, true);
    recipe.steps = Some(16);
    recipe.checkpoint_every = 16;
    let summary = run(&recipe, dir.path(), false).unwrap();
    let weights = summary.final_weights.unwrap();

    // A training sample (no augmentation) to ask Θ about.
    let sources = tcod_train::sources::open_sources(&recipe.data).unwrap();
    let generator =
        tcod_train::samples::SampleGenerator::new(sources.training, recipe.sample_settings(false))
            .unwrap();
    let sample = generator.theta_sample(0, 0).unwrap();
    let (width, height) = sample.gt.size();
    let alpha_of = |net: &TemporalFusionNet| {
        net.predict_alpha(
            width,
            height,
            sample.depth.data(),
            sample.rgb.data(),
            sample.prior_depth.data(),
            sample.prior_rgb.data(),
        )
        .unwrap()
    };
    let device = tcod_nets::default_device();
    let trained = TemporalFusionNet::load(&weights, &device).unwrap();
    let alpha = alpha_of(&trained);
    let mean = alpha.iter().map(|&a| a as f64).sum::<f64>() / alpha.len() as f64;
    assert!(
        mean < 0.4,
        "the trained Θ should keep the prior: mean α = {mean}"
    );

    for convention in [AlphaConvention::Paper, AlphaConvention::Release] {
        let path = dir.path().join(format!("{convention:?}.safetensors"));
        trained
            .save_safetensors(
                &path,
                SafetensorsOptions {
                    precision: Precision::F32,
                    convention,
                },
            )
            .unwrap();
        let again = alpha_of(&TemporalFusionNet::load(&path, &device).unwrap());
        let worst = alpha
            .iter()
            .zip(&again)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{convention:?}: α changed by {worst}");
    }
}

/// Two devices through burn-train's multi-device strategy (two CPU devices here): each step
/// takes one batch per device, so its first loss is the single-device loss of the double batch.
#[test]
fn two_devices_split_each_step_like_a_double_batch() {
    let mut recipe = tiny(Network::Temporal, true);
    recipe.steps = Some(2);
    recipe.checkpoint_every = 2;
    recipe.batch_size = 1;
    let dir = tempfile::tempdir().unwrap();
    let device = tcod_nets::default_device();
    let parallel = train(TrainRequest {
        recipe: recipe.clone(),
        out: dir.path().join("parallel"),
        init: None,
        resume: false,
        force: false,
        device: device.clone(),
        devices: vec![device.clone(), device.clone()],
        temporal: None,
    })
    .unwrap();
    assert_eq!(parallel.losses.len(), 2, "one log line per optimiser step");
    let mut double = recipe.clone();
    double.batch_size = 2;
    let single = run(&double, &dir.path().join("single"), false).unwrap();
    let (a, b) = (parallel.losses[0], single.losses[0]);
    assert!(
        (a - b).abs() <= 1e-3 * b.abs(),
        "first step: two devices {a}, one device {b}"
    );
}

/// A checkpoint write killed midway leaves a partial file and no step record: the run resumes
/// from the previous complete checkpoint, and reproduces the uninterrupted run from there.
#[test]
fn a_checkpoint_killed_midway_leaves_the_previous_one_to_resume_from() {
    let recipe = tiny(Network::Temporal, false);
    let whole = tempfile::tempdir().unwrap();
    let uninterrupted = run(&recipe, whole.path(), false).unwrap();

    let broken = tempfile::tempdir().unwrap();
    copy_dir(whole.path(), broken.path());
    let checkpoints = broken.path().join("checkpoints");
    // Round 2's model record was being written when the process died.
    std::fs::remove_file(checkpoints.join("model-2.bpk")).unwrap();
    std::fs::remove_file(checkpoints.join("steps-2.json")).unwrap();
    std::fs::write(checkpoints.join(".model-2.bpk.partial"), b"half a record").unwrap();
    std::fs::remove_dir_all(broken.path().join("final")).unwrap();
    assert_eq!(
        tcod_train::run::checkpoint::complete_rounds(&checkpoints),
        vec![1]
    );
    let resumed = run(&recipe, broken.path(), true).unwrap();
    assert_eq!(resumed.resumed_from_step, 3);
    for (a, b) in resumed.losses.iter().zip(&uninterrupted.losses[3..]) {
        assert!(
            (a - b).abs() <= 1e-6 * b.abs().max(1.0),
            "resumed {a} vs {b}"
        );
    }
}
