//! Θ and Φ samples: the reprojected prior against exact geometry, the augmentation's contract,
//! determinism, alignment through crops and flips, and the loader.

mod support;

use std::sync::Arc;

use support::{AnalyticScene, Motion, OBJECT_Z};
use tcod_fusion::doubles::FixedAlpha;
use tcod_geometry::{is_valid_depth, Image};
use tcod_train::augment::{Augmentation, ColourJitter};
use tcod_train::samples::phi::{phi_sample, PhiInput};
use tcod_train::samples::{SampleGenerator, SampleSettings, ThetaSample};
use tcod_train::sources::sequence::SequenceSource;

fn settings(crop: Option<[usize; 2]>, augment: bool, augmentation: Augmentation) -> SampleSettings {
    SampleSettings {
        crop,
        frame_offset: [1, 7],
        augment,
        augmentation,
        seed: 11,
        fusion: Default::default(),
    }
}

fn generator(scene: AnalyticScene, settings: SampleSettings) -> SampleGenerator {
    SampleGenerator::new(vec![Arc::new(scene) as Arc<dyn SequenceSource>], settings).unwrap()
}

const MOVING: Motion = Motion {
    camera_step: 0.04,
    yaw_step: 0.01,
    object_step: 0.12,
};

/// Relative depth error of d_p against g on static wall pixels visible in both frames.
#[test]
fn the_prior_is_the_ground_truth_of_t_minus_k_seen_from_t() {
    let scene = AnalyticScene::new(96, 64, 10, MOVING);
    let samples = generator(
        AnalyticScene::new(96, 64, 10, MOVING),
        settings(None, false, Augmentation::default()),
    );
    let mut checked = 0;
    for index in 0..samples.len() {
        let sample = samples.theta_sample(0, index).unwrap();
        let meta = &sample.meta;
        assert_ne!(meta.k, 0);
        assert!(meta.k.unsigned_abs() <= 7);
        let source_frame = (meta.t as i64 - meta.k) as usize;
        let (_, object_t, _) = scene.render(meta.t);
        let (_, object_s, _) = scene.render(source_frame);
        // Static pixels: wall in frame t, and the object covers neither frame's view of them:
        // take wall pixels away from both objects' silhouettes by a margin.
        let near_object = |mask: &Image<u8>, x: usize, y: usize| {
            let r = 3i64;
            (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let (xx, yy) = (x as i64 + dx, y as i64 + dy);
                    xx >= 0
                        && yy >= 0
                        && (xx as usize) < mask.width()
                        && (yy as usize) < mask.height()
                        && mask.get(xx as usize, yy as usize, 0) > 0
                })
            })
        };
        let (mut within, mut total) = (0usize, 0usize);
        for y in 0..64 {
            for x in 0..96 {
                let (p, g) = (sample.prior_depth.get(x, y, 0), sample.gt.get(x, y, 0));
                if p == 0.0 || near_object(&object_t, x, y) || near_object(&object_s, x, y) {
                    continue;
                }
                total += 1;
                within += usize::from(((p - g) / g).abs() < 0.005);
            }
        }
        assert!(total > 1500, "sample {index}: only {total} static pixels");
        assert_eq!(
            within, total,
            "sample {index} (k = {}): static pixels outside 0.5 %",
            meta.k
        );
        checked += 1;
    }
    assert_eq!(checked, 10);
}

#[test]
fn pixels_nothing_projects_to_are_zero_in_depth_and_colour() {
    // A large yaw: part of frame t looks where frame t−k never did.
    let motion = Motion {
        camera_step: 0.0,
        yaw_step: 0.05,
        object_step: 0.0,
    };
    let samples = generator(
        AnalyticScene::new(96, 64, 8, motion),
        settings(None, false, Augmentation::default()),
    );
    let sample = samples.theta_sample(0, 0).unwrap(); // t = 0: k < 0, the view turned away
    let empty: Vec<usize> = (0..sample.prior_depth.pixel_count())
        .filter(|&i| sample.prior_depth.data()[i] == 0.0)
        .collect();
    assert!(
        empty.len() > 96 * 2,
        "expected an unseen band, got {} empty pixels",
        empty.len()
    );
    for &i in &empty {
        let (x, y) = (i % 96, i / 96);
        assert_eq!(sample.prior_rgb.pixel(x, y), &[0.0, 0.0, 0.0]);
    }
    // The unseen band is a contiguous side of the image (the yaw direction), not scattered.
    let columns: std::collections::BTreeSet<usize> = empty.iter().map(|i| i % 96).collect();
    let (first, last) = (*columns.first().unwrap(), *columns.last().unwrap());
    assert!(
        first == 0 || last == 95,
        "unseen columns {first}..{last} touch no border"
    );
}

#[test]
fn a_moving_object_appears_at_its_old_place_and_the_bce_target_favours_d_t_there() {
    let scene = AnalyticScene::new(96, 64, 10, MOVING);
    let samples = generator(
        AnalyticScene::new(96, 64, 10, MOVING),
        settings(None, false, Augmentation::default()),
    );
    let mut found = 0;
    for index in 0..samples.len() {
        let sample = samples.theta_sample(0, index).unwrap();
        let meta = &sample.meta;
        if meta.k.unsigned_abs() < 2 {
            continue;
        }
        let (_, object_t, _) = scene.render(meta.t);
        // Pixels where d_p shows the object (its depth) but frame t sees the wall there.
        let (mut ghost, mut favour_d_t) = (0usize, 0usize);
        for y in 0..64 {
            for x in 0..96 {
                let p = sample.prior_depth.get(x, y, 0) as f64;
                let g = sample.gt.get(x, y, 0) as f64;
                let d = sample.depth.get(x, y, 0) as f64;
                let object_depth = p > 0.0 && p < OBJECT_Z * 1.3;
                if object_depth && object_t.get(x, y, 0) == 0 && g > 4.0 {
                    ghost += 1;
                    favour_d_t += usize::from((d - g).abs() < (p - g).abs());
                }
            }
        }
        if ghost > 20 {
            found += 1;
            assert_eq!(
                favour_d_t, ghost,
                "sample {index}: the BCE target must pick d_t on the ghost"
            );
        }
    }
    assert!(
        found >= 3,
        "the object's old place showed in only {found} samples"
    );
}

fn augmentation_without_noise() -> Augmentation {
    Augmentation {
        shot_noise: false,
        flip: true,
        ..Augmentation::default()
    }
}

/// The plain and the augmented version of one sample share the crop (drawn before the
/// augmentation), so they compare pixel by pixel.
fn plain_and_augmented(index: usize) -> (ThetaSample, ThetaSample, SampleGenerator) {
    let crop = Some([48, 64]);
    let plain = generator(
        AnalyticScene::new(96, 64, 10, MOVING),
        settings(crop, false, augmentation_without_noise()),
    );
    let augmented = generator(
        AnalyticScene::new(96, 64, 10, MOVING),
        settings(crop, true, augmentation_without_noise()),
    );
    let a = plain.theta_sample(3, index).unwrap();
    let b = augmented.theta_sample(3, index).unwrap();
    (a, b, augmented)
}

#[test]
fn the_depth_scale_multiplies_all_three_depths_and_keeps_the_bce_target() {
    for index in 0..10 {
        let (plain, aug, _) = plain_and_augmented(index);
        assert_eq!(plain.meta.crop, aug.meta.crop);
        let s = aug.meta.depth_scale;
        assert!((0.2..=2.0).contains(&s), "scale {s}");
        let width = plain.gt.width();
        let source_x = |x: usize| if aug.meta.flip { width - 1 - x } else { x };
        for y in 0..plain.gt.height() {
            for x in 0..width {
                let sx = source_x(x);
                for (name, a, b) in [
                    ("d_t", &plain.depth, &aug.depth),
                    ("d_p", &plain.prior_depth, &aug.prior_depth),
                    ("g", &plain.gt, &aug.gt),
                ] {
                    let (a, b) = (a.get(sx, y, 0), b.get(x, y, 0));
                    assert!(
                        (a * s - b).abs() <= 1e-5 * b.abs().max(1.0),
                        "{name} at ({x},{y}): {a}·{s} vs {b}"
                    );
                }
                let target = |s: &ThetaSample, x| {
                    let (d, p, g) = (
                        s.depth.get(x, y, 0),
                        s.prior_depth.get(x, y, 0),
                        s.gt.get(x, y, 0),
                    );
                    (d - g).abs() < (p - g).abs()
                };
                if is_valid_depth(plain.prior_depth.get(sx, y, 0)) {
                    assert_eq!(
                        target(&plain, sx),
                        target(&aug, x),
                        "BCE target at ({x},{y})"
                    );
                }
            }
        }
    }
}

#[test]
fn c_t_and_c_p_get_the_same_colour_transform() {
    let mut flips = [false, false];
    for index in 0..10 {
        let (plain, aug, _) = plain_and_augmented(index);
        flips[usize::from(aug.meta.flip)] = true;
        let colour = &aug.meta.colour;
        assert_ne!(
            colour,
            &ColourJitter::identity(),
            "sample {index} drew no colour change"
        );
        let width = plain.rgb.width();
        for y in 0..plain.rgb.height() {
            for x in 0..width {
                let sx = if aug.meta.flip { width - 1 - x } else { x };
                let pairs = [
                    ("c_t", plain.rgb.pixel(sx, y), aug.rgb.pixel(x, y)),
                    (
                        "c_p",
                        plain.prior_rgb.pixel(sx, y),
                        aug.prior_rgb.pixel(x, y),
                    ),
                ];
                for (name, input, output) in pairs {
                    if name == "c_p" && plain.prior_depth.get(sx, y, 0) == 0.0 {
                        assert_eq!(output, &[0.0, 0.0, 0.0], "empty prior pixels stay black");
                        continue;
                    }
                    let expected = colour.apply_pixel([input[0], input[1], input[2]]);
                    for c in 0..3 {
                        assert!(
                            (expected[c] - output[c]).abs() < 1e-5,
                            "{name} at ({x},{y}) of sample {index}: {expected:?} vs {output:?}"
                        );
                    }
                }
            }
        }
    }
    assert!(
        flips[0] && flips[1],
        "flip never (or always) happened in 10 samples"
    );
}

#[test]
fn crops_and_flips_keep_every_map_aligned() {
    let motion = Motion {
        camera_step: 0.0,
        yaw_step: 0.0,
        object_step: 0.0,
    };
    let marker = (40, 30);
    let make = || {
        let mut scene = AnalyticScene::new(96, 64, 6, motion);
        scene.marker = Some(marker);
        scene
    };
    let augmentation = Augmentation {
        colour_jitter: false,
        shot_noise: false,
        flip: true,
        ..Augmentation::default()
    };
    let samples = generator(make(), settings(Some([40, 56]), true, augmentation));
    let mut checked = 0;
    for index in 0..samples.len() {
        for epoch in 0..4 {
            let sample = samples.theta_sample(epoch, index).unwrap();
            let [cx, cy, cw, ch] = sample.meta.crop;
            assert!(cx + cw <= 96 && cy + ch <= 64);
            let inside = (cx..cx + cw).contains(&marker.0) && (cy..cy + ch).contains(&marker.1);
            if !inside {
                continue;
            }
            let mut x = marker.0 - cx;
            if sample.meta.flip {
                x = cw - 1 - x;
            }
            let y = marker.1 - cy;
            // The marker is the nearest depth (1 m, before the 2.5 m object and the 6 m wall) of every
            // depth map ...
            for (name, map) in [
                ("d_t", &sample.depth),
                ("d_p", &sample.prior_depth),
                ("g", &sample.gt),
            ] {
                let nearest = (0..map.pixel_count())
                    .filter(|&i| map.data()[i] > 0.0)
                    .min_by(|&a, &b| map.data()[a].total_cmp(&map.data()[b]))
                    .unwrap();
                assert_eq!(
                    (nearest % cw, nearest / cw),
                    (x, y),
                    "{name}, epoch {epoch}, sample {index}"
                );
            }
            // ... and the red pixel of both colour images.
            for (name, rgb) in [("c_t", &sample.rgb), ("c_p", &sample.prior_rgb)] {
                assert_eq!(rgb.pixel(x, y), &[1.0, 0.0, 0.0], "{name}");
            }
            checked += 1;
        }
    }
    assert!(checked >= 5, "the marker was inside only {checked} crops");
}

#[test]
fn the_same_seed_epoch_and_index_give_the_same_bytes() {
    let make = || {
        generator(
            AnalyticScene::new(96, 64, 10, MOVING),
            settings(Some([48, 64]), true, Augmentation::default()),
        )
    };
    let (a, b) = (make(), make());
    for index in [0, 4, 9] {
        let (x, y) = (
            a.theta_sample(2, index).unwrap(),
            b.theta_sample(2, index).unwrap(),
        );
        assert_eq!(x, y, "sample {index}");
        assert_ne!(
            x,
            a.theta_sample(3, index).unwrap(),
            "another epoch gave the same sample"
        );
    }
}

#[test]
fn phi_samples_blend_with_theta_in_inverse_depth_or_take_d_t() {
    let samples = generator(
        AnalyticScene::new(96, 64, 10, MOVING),
        settings(None, false, Augmentation::default()),
    );
    let theta = samples.theta_sample(0, 5).unwrap();
    let fused = phi_sample(
        theta.clone(),
        PhiInput::Fused,
        Some(&FixedAlpha(0.25)),
        true,
    )
    .unwrap();
    for i in (0..theta.gt.pixel_count()).step_by(37) {
        let (d, p) = (theta.depth.data()[i], theta.prior_depth.data()[i]);
        let expected = if p > 0.0 {
            1.0 / (0.25 / d + 0.75 / p)
        } else {
            d
        };
        let got = fused.depth.data()[i];
        assert!(
            (got - expected).abs() < 1e-4 * expected,
            "pixel {i}: {got} vs {expected}"
        );
    }
    let metric = phi_sample(
        theta.clone(),
        PhiInput::Fused,
        Some(&FixedAlpha(0.25)),
        false,
    )
    .unwrap();
    let i = (0..theta.gt.pixel_count())
        .find(|&i| theta.prior_depth.data()[i] > 0.0)
        .unwrap();
    let expected = 0.25 * theta.depth.data()[i] + 0.75 * theta.prior_depth.data()[i];
    assert!((metric.depth.data()[i] - expected).abs() < 1e-5);
    let plain = phi_sample(theta.clone(), PhiInput::Depth, None, true).unwrap();
    assert_eq!(plain.depth, theta.depth);
    assert_eq!(plain.gt, theta.gt);
    let err = phi_sample(theta, PhiInput::Fused, None, true).unwrap_err();
    assert!(err.to_string().contains("phi_input"), "{err}");
}

#[test]
fn frames_smaller_than_the_crop_and_empty_offset_ranges_are_refused() {
    let err = SampleGenerator::new(
        vec![Arc::new(AnalyticScene::new(96, 64, 10, MOVING)) as Arc<dyn SequenceSource>],
        settings(Some([128, 128]), true, Augmentation::default()),
    )
    .err()
    .unwrap();
    let message = err.to_string();
    assert!(
        message.contains("96×64") && message.contains("crop"),
        "{message}"
    );

    let mut bad = settings(None, true, Augmentation::default());
    bad.frame_offset = [4, 2];
    let err = SampleGenerator::new(
        vec![Arc::new(AnalyticScene::new(96, 64, 10, MOVING)) as Arc<dyn SequenceSource>],
        bad,
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("min_frame_offset"), "{err}");

    let mut far = settings(None, true, Augmentation::default());
    far.frame_offset = [7, 7];
    let err = SampleGenerator::new(
        vec![Arc::new(AnalyticScene::new(96, 64, 4, MOVING)) as Arc<dyn SequenceSource>],
        far,
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("has 4 frames"), "{err}");
}
