//! `[[data.sources]]` on a COLMAP dense workspace: `depth_maps` picks its maps, and
//! `align = "sparse"` scales a monocular estimate to the model's points before training reads
//! it; bad combinations are refused naming the field.

use std::path::Path;
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_data::synth::layouts::{
    write_colmap_workspace, write_monocular_estimate, SparseModelOptions,
};
use tcod_data::{DepthFormat, FrameData, SequenceWriter};
use tcod_train::sources::open_sources;
use tcod_train::Recipe;

fn recipe(dir: &Path, sources: &str) -> Result<Recipe, tcod_train::RecipeError> {
    let path = dir.join("recipe.toml");
    let text = format!(
        "network = \"temporal\"\nstage = \"fine-tune\"\nlearning_rate = 1e-6\nbatch_size = 2\ncrop = [32, 48]\nepochs = 1\n\n[data]\nworkers = 1\ncache_frames = 16\n\n{sources}"
    );
    std::fs::write(&path, text).unwrap();
    Recipe::load(&path)
}

/// Mean |d − g| / g where both are valid.
fn relative_error(depth: &tcod_geometry::DepthMap, truth: &tcod_geometry::DepthMap) -> f64 {
    let pairs: Vec<(f32, f32)> = depth
        .data()
        .iter()
        .zip(truth.data())
        .filter(|(&d, &g)| d > 0.0 && g > 0.0)
        .map(|(&d, &g)| (d, g))
        .collect();
    pairs
        .iter()
        .map(|(d, g)| ((d - g).abs() / g) as f64)
        .sum::<f64>()
        / pairs.len() as f64
}

#[test]
fn dense_maps_and_sparse_alignment_as_training_sources() {
    let dir = tempfile::tempdir().unwrap();
    let options = SynthOptions {
        sequences: 1,
        frames: 4,
        width: 64,
        height: 48,
        seed: 8,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let plan = plan_sequences(&options).remove(0);
    let mut writer = SequenceWriter::create(
        dir.path().join("synth"),
        64,
        48,
        plan.camera.intrinsics,
        DepthFormat::Npy,
    )
    .unwrap();
    for i in 0..options.frames {
        let frame = synthesize_frame(&plan, &options, i);
        let rgb = frame.render.rgb.map(|&v| v as f32 / 255.0);
        writer
            .write_frame(FrameData {
                name: &frame.name,
                pose: frame.render.pose,
                rgb: &rgb,
                depth: &frame.estimate,
                gt: Some(&frame.render.depth),
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    let sequence = writer.finish().unwrap();
    let workspace = dir.path().join("ws/dense");
    write_colmap_workspace(&sequence, &workspace, &SparseModelOptions::default()).unwrap();
    let mono = dir.path().join("mono");
    write_monocular_estimate(&sequence, &mono, 2).unwrap();
    let with_sources = recipe(
        dir.path(),
        &format!(
            "[[data.sources]]\nkind = \"colmap\"\nroot = {ws:?}\ndepth_maps = \"photometric\"\n\n\
             [[data.sources]]\nkind = \"colmap\"\nroot = {ws:?}\nestimated = {mono:?}\ninverse = true\nalign = \"sparse\"\nmin_points = 20\n",
            ws = workspace.display().to_string(),
            mono = mono.display().to_string(),
        ),
    )
    .unwrap();
    let sources = open_sources(&with_sources.data).unwrap();
    assert_eq!(sources.training.len(), 2);
    let truth = sequence.read_gt(1).unwrap().unwrap();
    let photometric = sources.training[0].frame(1).unwrap();
    assert_eq!(photometric.gt, truth);
    assert_eq!(photometric.depth, truth.map(|&z| z * 1.02));
    let aligned = sources.training[1].frame(1).unwrap();
    let error = relative_error(&aligned.depth, &truth);
    assert!(error < 0.15, "{error}");

    for (fields, named) in [
        (
            "kind = \"scannet\"\nroot = \"x\"\ndepth_maps = \"geometric\"",
            "depth_maps",
        ),
        (
            "kind = \"colmap\"\nroot = \"x\"\nalign = \"dense\"",
            "align",
        ),
        ("kind = \"colmap\"\nroot = \"x\"\nmin_points = 5", "align"),
        (
            "kind = \"scannet\"\nroot = \"x\"\nalign = \"sparse\"",
            "points",
        ),
        (
            "kind = \"colmap\"\nroot = \"x\"\nestimator = \"mono\"\nalign = \"sparse\"",
            "align",
        ),
    ] {
        let error = recipe(dir.path(), &format!("[[data.sources]]\n{fields}\n")).unwrap_err();
        assert!(error.to_string().contains(named), "{fields}: {error}");
    }
}
