//! `[[data.sources]] estimator = "sgm"`: a Sintel stereo-layout fixture (left and right views
//! of one synthetic rig) gets its `d_t` from tcod's matcher, computed once into the run's
//! cache (never into the data set) and read back from it on the next opening.

use std::path::Path;

use tcod_data::formats::rgb::write_rgb8;
use tcod_data::formats::sintel::{write_cam, write_dpt};
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_train::sources::open_sources;
use tcod_train::Recipe;

const FRAMES: usize = 3;

/// Sintel's stereo layout: final_left, final_right, depth and camdata_left of one scene.
fn write_sintel_stereo(root: &Path) {
    let options = SynthOptions {
        sequences: 1,
        frames: FRAMES,
        width: 96,
        height: 64,
        seed: 5,
        stereo: true,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let plans = plan_sequences(&options);
    let training = root.join("training");
    for d in ["final_left", "final_right", "depth", "camdata_left"] {
        std::fs::create_dir_all(training.join(d).join("market_2")).unwrap();
    }
    // The depth set's reader reads the left images from final/ too.
    std::fs::create_dir_all(training.join("final").join("market_2")).unwrap();
    for i in 0..FRAMES {
        let left = synthesize_frame(&plans[0], &options, i);
        let right = synthesize_frame(&plans[1], &options, i);
        let name = format!("frame_{:04}", i + 1);
        for side in ["final", "final_left"] {
            write_rgb8(
                training.join(format!("{side}/market_2/{name}.png")),
                &left.render.rgb,
            )
            .unwrap();
        }
        write_rgb8(
            training.join(format!("final_right/market_2/{name}.png")),
            &right.render.rgb,
        )
        .unwrap();
        write_dpt(
            training.join(format!("depth/market_2/{name}.dpt")),
            &left.render.depth,
        )
        .unwrap();
        write_cam(
            training.join(format!("camdata_left/market_2/{name}.cam")),
            &plans[0].camera.intrinsics,
            &left.render.pose,
        )
        .unwrap();
    }
}

fn recipe(sources: &str) -> Recipe {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recipe.toml");
    let text = format!(
        "network = \"temporal\"\nstage = \"fine-tune\"\nlearning_rate = 1e-6\nbatch_size = 2\ncrop = [32, 48]\nepochs = 1\n\n[data]\nworkers = 1\ncache_frames = 16\n\n{sources}"
    );
    std::fs::write(&path, text).unwrap();
    Recipe::load(&path).unwrap()
}

#[test]
fn the_matcher_supplies_d_t_once_into_the_run_cache() {
    let dir = tempfile::tempdir().unwrap();
    let sintel = dir.path().join("sintel");
    write_sintel_stereo(&sintel);
    let mut recipe = recipe(&format!(
        "[[data.sources]]\nkind = \"sintel\"\nroot = {:?}\npass = \"final\"\nestimator = \"sgm\"\n",
        sintel.display().to_string()
    ));
    // Without a run folder to cache into, the source is refused with the reason.
    let error = open_sources(&recipe.data).err().expect("no cache folder");
    assert!(error.to_string().contains("sgm"), "{error}");

    let cache = dir.path().join("run/sgm-cache");
    recipe.data.sources[0].sgm_cache = Some(cache.clone());
    let sources = open_sources(&recipe.data).unwrap();
    assert_eq!(sources.training.len(), 1);
    let maps = cache.join("market_2");
    assert!(maps.join("complete").is_file());
    assert!(maps.join("frame_0002.npy").is_file());
    assert!(!sintel.join("training/sgm-cache").exists());
    for index in 0..FRAMES {
        let frame = sources.training[0].frame(index).unwrap();
        let mut errors: Vec<f32> = frame
            .depth
            .data()
            .iter()
            .zip(frame.gt.data())
            .filter(|(&d, &t)| d > 0.0 && t > 0.0)
            .map(|(&d, &t)| (d - t).abs() / t)
            .collect();
        assert!(
            errors.len() > frame.gt.data().len() / 2,
            "frame {index}: {} valid",
            errors.len()
        );
        errors.sort_by(f32::total_cmp);
        let median = errors[errors.len() / 2];
        assert!(
            median < 0.1,
            "frame {index}: median relative error {median}"
        );
        assert_ne!(frame.depth, frame.gt);
    }
    // A second opening reads the cache instead of matching again.
    let written = std::fs::metadata(maps.join("frame_0001.npy"))
        .unwrap()
        .modified()
        .unwrap();
    open_sources(&recipe.data).unwrap();
    let again = std::fs::metadata(maps.join("frame_0001.npy"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(written, again);
}

#[test]
fn sgm_is_refused_where_there_are_no_stereo_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recipe.toml");
    std::fs::write(
        &path,
        "network = \"temporal\"\nstage = \"fine-tune\"\nlearning_rate = 1e-6\nbatch_size = 2\ncrop = [32, 48]\nepochs = 1\n\n[[data.sources]]\nkind = \"scannet\"\nroot = \"/nowhere\"\nestimator = \"sgm\"\n",
    )
    .unwrap();
    let error = Recipe::load(&path).expect_err("refused");
    assert!(error.to_string().contains("estimator"), "{error}");
}
