//! `[[data.sources]]`: a recipe pointing at a Sintel-layout fixture and at a Blender-style
//! native folder without `depth/` makes Θ samples from them (the simulator supplying `d_t`);
//! sources lacking an estimate or with bad fields are refused naming the field.

use std::path::Path;

use tcod_data::formats::flo::write_flo;
use tcod_data::formats::rgb::write_rgb8;
use tcod_data::formats::sintel::{write_cam, write_dpt};
use tcod_data::synth::generate::{plan_sequences, synthesize_frame, Preset, SynthOptions};
use tcod_data::{DepthFormat, FrameData, SequenceWriter};
use tcod_train::samples::SampleGenerator;
use tcod_train::sources::open_sources;
use tcod_train::Recipe;

const WIDTH: usize = 64;
const HEIGHT: usize = 48;
const FRAMES: usize = 5;

fn frames() -> (
    tcod_geometry::Intrinsics,
    Vec<tcod_data::synth::generate::SynthFrame>,
) {
    let options = SynthOptions {
        sequences: 1,
        frames: FRAMES,
        width: WIDTH,
        height: HEIGHT,
        seed: 3,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let plan = plan_sequences(&options).remove(0);
    let frames = (0..FRAMES)
        .map(|i| synthesize_frame(&plan, &options, i))
        .collect();
    (plan.camera.intrinsics, frames)
}

fn write_sintel(root: &Path) {
    let (intrinsics, frames) = frames();
    let training = root.join("training");
    for d in ["final", "depth", "camdata_left", "flow"] {
        std::fs::create_dir_all(training.join(d).join("market_2")).unwrap();
    }
    for (i, frame) in frames.iter().enumerate() {
        let name = format!("frame_{:04}", i + 1);
        write_rgb8(
            training.join(format!("final/market_2/{name}.png")),
            &frame.render.rgb,
        )
        .unwrap();
        write_dpt(
            training.join(format!("depth/market_2/{name}.dpt")),
            &frame.render.depth,
        )
        .unwrap();
        write_cam(
            training.join(format!("camdata_left/market_2/{name}.cam")),
            &intrinsics,
            &frame.render.pose,
        )
        .unwrap();
        if let Some(flow) = &frame.render.flow {
            write_flo(
                training.join(format!("flow/market_2/{name}.flo")),
                &flow.vectors,
            )
            .unwrap();
        }
    }
}

/// What datasets/blender/render.py writes: rgb, gt, poses and intrinsics, no depth/.
fn write_blender(dir: &Path) {
    let (intrinsics, frames) = frames();
    let mut writer =
        SequenceWriter::create(dir, WIDTH, HEIGHT, intrinsics, DepthFormat::Exr).unwrap();
    for frame in &frames {
        let rgb = frame.render.rgb.map(|&v| v as f32 / 255.0);
        writer
            .write_frame(FrameData {
                name: &frame.name,
                pose: frame.render.pose,
                rgb: &rgb,
                depth: &frame.render.depth,
                gt: Some(&frame.render.depth),
                flow: None,
                dynamic: None,
            })
            .unwrap();
    }
    writer.finish().unwrap();
    std::fs::remove_dir_all(dir.join("depth")).unwrap();
}

fn recipe(sources: &str) -> Result<Recipe, tcod_train::RecipeError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("recipe.toml");
    let text = format!(
        "network = \"temporal\"\nstage = \"fine-tune\"\nlearning_rate = 1e-6\nbatch_size = 2\ncrop = [32, 48]\nepochs = 1\n\n[data]\nworkers = 1\ncache_frames = 16\n\n{sources}"
    );
    std::fs::write(&path, text).unwrap();
    Recipe::load(&path)
}

#[test]
fn a_recipe_with_dataset_sources_makes_samples_from_them() {
    let dir = tempfile::tempdir().unwrap();
    let sintel = dir.path().join("sintel");
    let blender = dir.path().join("renders/scene_000_left");
    write_sintel(&sintel);
    write_blender(&blender);
    let recipe = recipe(&format!(
        "[[data.sources]]\nkind = \"sintel\"\nroot = {:?}\npass = \"final\"\nestimator = \"mono\"\n\n\
         [[data.sources]]\nkind = \"blender\"\npath = {:?}\n\n\
         [[data.sources]]\nkind = \"blender\"\nroot = {:?}\nvalidation = true\nseed = 4\n",
        sintel.display().to_string(),
        dir.path().join("renders/*").display().to_string(),
        blender.display().to_string(),
    ))
    .unwrap();
    assert_eq!(recipe.data.sources.len(), 3);
    let sources = open_sources(&recipe.data).unwrap();
    assert_eq!((sources.training.len(), sources.validation.len()), (2, 1));
    assert!(sources.training[0].name().contains("market_2"));
    for source in &sources.training {
        assert_eq!(source.size(), (WIDTH, HEIGHT));
        assert_eq!(source.frame_count(), FRAMES);
    }
    let (_, truth) = frames();
    for source in sources.training.iter().chain(&sources.validation) {
        let frame = source.frame(2).unwrap();
        assert_eq!(frame.gt, truth[2].render.depth, "{}", source.name());
        assert_eq!(frame.rgb, truth[2].render.rgb);
        assert_ne!(
            frame.depth, frame.gt,
            "d_t is simulated, not the ground truth"
        );
    }

    let generator = SampleGenerator::new(sources.training, recipe.sample_settings(false)).unwrap();
    assert_eq!(generator.len(), 2 * FRAMES);
    let mut covered = 0.0;
    for index in 0..generator.len() {
        let sample = generator.theta_sample(0, index).unwrap();
        assert_eq!(sample.gt.size(), (48, 32));
        let valid = sample.valid.data().iter().filter(|&&v| v > 0).count();
        assert!(valid as f64 > 0.9 * sample.valid.pixel_count() as f64);
        let prior = sample
            .prior_depth
            .data()
            .iter()
            .filter(|&&d| d > 0.0)
            .count();
        covered += prior as f64 / sample.prior_depth.pixel_count() as f64;
    }
    let covered = covered / generator.len() as f64;
    println!("mean prior coverage over the dataset samples: {covered:.3}");
    assert!(
        covered > 0.5,
        "the prior of t−k reprojects into t: {covered}"
    );
}

#[test]
fn sources_without_an_estimate_or_with_bad_fields_are_refused_naming_the_field() {
    let err =
        recipe("[[data.sources]]\nkind = \"flyingthings3d\"\nroot = \"/data/ft3d\"\n").unwrap_err();
    assert!(err.to_string().contains("estimator"), "{err}");
    let err = recipe("[[data.sources]]\nkind = \"sintel\"\nroot = \"x\"\nestimator = \"lidar\"\n")
        .unwrap_err();
    assert!(err.to_string().contains("stereo or mono"), "{err}");
    let err = recipe("[[data.sources]]\nkind = \"flyingthings3d\"\nroot = \"x\"\nsplit = \"VAL\"\nestimator = \"stereo\"\n").unwrap_err();
    assert!(err.to_string().contains("split"), "{err}");
    let err =
        recipe("[[data.sources]]\nkind = \"scannet\"\nroot = \"x\"\nbaseline = 0.1\n").unwrap_err();
    assert!(err.to_string().contains("focal"), "{err}");
    let err = recipe("[[data.sources]]\nkind = \"kitti\"\nroot = \"x\"\n").unwrap_err();
    assert!(err.to_string().contains("kitti"), "{err}");

    // A native folder without depth/ and no estimator named.
    let dir = tempfile::tempdir().unwrap();
    write_blender(&dir.path().join("seq"));
    let recipe = recipe(&format!(
        "[[data.sources]]\nkind = \"native\"\nroot = {:?}\n",
        dir.path().join("seq").display().to_string()
    ))
    .unwrap();
    let err = open_sources(&recipe.data).err().expect("refused");
    assert!(err.to_string().contains("estimator"), "{err}");
}

/// Scene `TRAIN/A/<number>` of a FlyingThings3D root: left camera, camera-to-world matrices in
/// Blender axes (the reader must find that out), disparity for the camera's focal length.
fn write_flyingthings_scene(root: &Path, number: &str, focal: f64) {
    use tcod_data::formats::pfm::write_pfm;
    use tcod_data::formats::Endian;
    use tcod_geometry::camera::pose_to_opengl_camera_to_world;
    let (_, frames) = frames();
    let scene = format!("TRAIN/A/{number}");
    let rgb_dir = root.join("frames_cleanpass").join(&scene).join("left");
    let disparity_dir = root.join("disparity").join(&scene).join("left");
    let camera_dir = root.join("camera_data").join(&scene);
    for dir in [&rgb_dir, &disparity_dir, &camera_dir] {
        std::fs::create_dir_all(dir).unwrap();
    }
    let mut camera_data = String::new();
    for (i, frame) in frames.iter().enumerate() {
        let n = 6 + i;
        write_rgb8(rgb_dir.join(format!("{n:04}.png")), &frame.render.rgb).unwrap();
        let disparity = frame.render.depth.map(|&z| {
            if z > 0.0 {
                (focal / z as f64) as f32
            } else {
                0.0
            }
        });
        write_pfm(
            disparity_dir.join(format!("{n:04}.pfm")),
            &disparity,
            Endian::Little,
        )
        .unwrap();
        let m = pose_to_opengl_camera_to_world(&frame.render.pose);
        let numbers: Vec<String> = (0..16)
            .map(|k| format!("{:e}", m[(k / 4, k % 4)]))
            .collect();
        camera_data += &format!(
            "Frame {n}\nL {}\nR {}\n\n",
            numbers.join(" "),
            numbers.join(" ")
        );
    }
    std::fs::write(camera_dir.join("camera_data.txt"), camera_data).unwrap();
}

#[test]
fn a_flyingthings3d_split_is_read_scene_by_scene_leaving_out_broken_ones() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("FlyingThings3D");
    let (intrinsics, _) = frames();
    for number in ["0000", "0001", "0002"] {
        write_flyingthings_scene(&root, number, intrinsics.fx);
    }
    std::fs::remove_file(root.join("camera_data/TRAIN/A/0002/camera_data.txt")).unwrap();
    let recipe = recipe(&format!(
        "[[data.sources]]\nkind = \"flyingthings3d\"\nroot = {:?}\nsplit = \"TRAIN\"\npass = \"clean\"\nestimator = \"stereo\"\ndataset_focal = {}\n",
        root.display().to_string(),
        intrinsics.fx
    ))
    .unwrap();
    let sources = open_sources(&recipe.data).unwrap();
    assert_eq!(
        sources.training.len(),
        2,
        "0002 has no camera data and is left out"
    );
    let (_, truth) = frames();
    for source in &sources.training {
        let frame = source.frame(3).unwrap();
        assert_eq!(frame.rgb, truth[3].render.rgb);
        let worst = frame
            .gt
            .data()
            .iter()
            .zip(truth[3].render.depth.data())
            .filter(|(_, &t)| t > 0.0)
            .map(|(&r, &t)| ((r - t) / t).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-5,
            "{}: depth from disparity off by {worst}",
            source.name()
        );
        // The convention found on the first scene gives the second its true poses too.
        let relative =
            frame.pose.world_to_camera() * source.frame(0).unwrap().pose.camera_to_world();
        let expected =
            truth[3].render.pose.world_to_camera() * truth[0].render.pose.camera_to_world();
        assert!(
            (relative - expected).abs().max() < 1e-9,
            "{}",
            source.name()
        );
    }
    let generator = SampleGenerator::new(sources.training, recipe.sample_settings(true)).unwrap();
    let sample = generator.theta_sample(0, 3).unwrap();
    assert_eq!(sample.gt.size(), (48, 32));
    assert!(sample.prior_depth.data().iter().any(|&d| d > 0.0));
}
