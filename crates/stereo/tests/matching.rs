//! The matcher against pairs with exact disparity: shifted textured planes, an occluding
//! rectangle, and the properties every output must keep (determinism, SIMD = portable, no
//! panics on odd inputs).

use tcod_geometry::Image;
use tcod_stereo::synthetic::{textured_pair, with_noise, Foreground, PairSpec};
use tcod_stereo::{match_pair, match_pair_with, score, Config, Isa, Paths, StereoError};

fn occluding_spec(width: usize, height: usize) -> PairSpec {
    PairSpec {
        width,
        height,
        background: (6.0, 12.0),
        foreground: Some(Foreground {
            x0: width * 3 / 8,
            y0: height / 4,
            x1: width * 3 / 4,
            y1: height * 3 / 4,
            disparity: 24.0,
        }),
        seed: 3,
    }
}

fn config(max_disparity: usize) -> Config {
    Config::with_max_disparity(max_disparity)
}

/// Pixels whose true match lies inside the right image and is not hidden.
fn visible(pair: &tcod_stereo::synthetic::SyntheticPair) -> Vec<bool> {
    let width = pair.truth.width();
    pair.occluded
        .iter()
        .enumerate()
        .map(|(i, &hidden)| !hidden && (i % width) as f32 >= pair.truth.data()[i] + 4.0)
        .collect()
}

#[test]
fn a_constant_shift_is_recovered_exactly() {
    let spec = PairSpec {
        width: 96,
        height: 64,
        background: (9.0, 9.0),
        foreground: None,
        seed: 1,
    };
    let pair = textured_pair(&spec);
    let disparity = match_pair(&pair.left, &pair.right, &config(32)).unwrap();
    let mask = visible(&pair);
    let scores = score(&disparity, &pair.truth, 0.5, Some(&mask));
    assert!(scores.bad < 0.01, "{scores:?}");
    assert!(scores.mean_abs_error < 0.1, "{scores:?}");
    // Off-by-one or sign errors move every pixel by a pixel or more.
    let exact = disparity
        .data()
        .iter()
        .zip(&mask)
        .filter(|&(&d, &m)| m && (d - 9.0).abs() < 0.25)
        .count();
    assert!(exact as f64 > 0.95 * mask.iter().filter(|&&m| m).count() as f64);
}

#[test]
fn a_tilted_plane_and_an_occluder_score_well() {
    let pair = textured_pair(&occluding_spec(128, 96));
    for paths in [Paths::Four, Paths::Eight] {
        let config = Config {
            paths,
            ..config(48)
        };
        let disparity = match_pair(&pair.left, &pair.right, &config).unwrap();
        let mask = visible(&pair);
        let scores = score(&disparity, &pair.truth, 2.0, Some(&mask));
        assert!(scores.bad < 0.05, "{paths:?}: {scores:?}");
        assert!(scores.mean_abs_error < 0.35, "{paths:?}: {scores:?}");
    }
}

#[test]
fn swapped_images_find_nothing_consistent() {
    // A flipped disparity sign: matching right against left searches the wrong direction.
    let pair = textured_pair(&occluding_spec(128, 96));
    let disparity = match_pair(&pair.right, &pair.left, &config(48)).unwrap();
    let scores = score(&disparity, &pair.truth, 2.0, Some(&visible(&pair)));
    assert!(scores.bad > 0.8, "{scores:?}");
}

#[test]
fn the_left_right_check_marks_the_occluded_strip_invalid() {
    let pair = textured_pair(&occluding_spec(128, 96));
    let width = pair.truth.width();
    let occluded_in_view: Vec<usize> = (0..pair.occluded.len())
        .filter(|&i| pair.occluded[i] && (i % width) as f32 >= pair.truth.data()[i])
        .collect();
    assert!(
        occluded_in_view.len() > 200,
        "the fixture has an occluded strip"
    );
    let invalid_share = |disparity: &Image<f32>| {
        occluded_in_view
            .iter()
            .filter(|&&i| disparity.data()[i] == 0.0)
            .count() as f64
            / occluded_in_view.len() as f64
    };
    let checked = match_pair(&pair.left, &pair.right, &config(48)).unwrap();
    let unchecked = match_pair(
        &pair.left,
        &pair.right,
        &Config {
            lr_max_diff: None,
            speckle_size: 0,
            uniqueness: 0,
            ..config(48)
        },
    )
    .unwrap();
    assert!(invalid_share(&checked) > 0.7, "{}", invalid_share(&checked));
    assert!(
        invalid_share(&unchecked) < 0.2,
        "{}",
        invalid_share(&unchecked)
    );
}

#[test]
fn the_output_is_the_same_for_any_thread_count() {
    let pair = textured_pair(&occluding_spec(100, 70));
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| match_pair(&pair.left, &pair.right, &config(40)).unwrap())
    };
    let one = run(1);
    for threads in [2, 4] {
        let other = run(threads);
        let same = one
            .data()
            .iter()
            .zip(other.data())
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "{threads} threads differ from 1");
    }
}

#[test]
fn every_instruction_set_gives_the_portable_bits() {
    let pair = textured_pair(&occluding_spec(90, 60));
    for paths in [Paths::Four, Paths::Eight] {
        let config = Config {
            paths,
            ..config(37)
        };
        let portable = match_pair_with(Isa::Portable, &pair.left, &pair.right, &config).unwrap();
        for isa in Isa::ALL.into_iter().filter(|isa| isa.is_available()) {
            let other = match_pair_with(isa, &pair.left, &pair.right, &config).unwrap();
            let same = portable
                .data()
                .iter()
                .zip(other.data())
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{} differs from portable ({paths:?})", isa.name());
        }
    }
}

#[test]
fn odd_and_tiny_images_give_valid_output() {
    for (width, height) in [(1, 1), (1, 9), (9, 1), (2, 3), (17, 13), (33, 7)] {
        let pair = textured_pair(&PairSpec {
            width,
            height,
            background: (2.0, 2.0),
            foreground: None,
            seed: 5,
        });
        for max_disparity in [1, 3, 64] {
            let disparity = match_pair(&pair.left, &pair.right, &config(max_disparity)).unwrap();
            assert_eq!(disparity.size(), (width, height));
            assert!(disparity
                .data()
                .iter()
                .all(|&d| d.is_finite() && d >= 0.0 && d < max_disparity as f32));
        }
    }
}

#[test]
fn bad_inputs_are_named_errors() {
    let pair = textured_pair(&occluding_spec(32, 24));
    assert_eq!(
        match_pair(&pair.left, &pair.right, &config(0)).unwrap_err(),
        StereoError::EmptyDisparityRange
    );
    let small = Image::<u8>::new(31, 24, 1);
    let error = match_pair(&pair.left, &small, &config(8)).unwrap_err();
    assert!(matches!(
        error,
        StereoError::SizeMismatch {
            right_width: 31,
            ..
        }
    ));
    assert!(error.to_string().contains("32x24") && error.to_string().contains("31x24"));
    let empty = Image::<u8>::new(0, 0, 1);
    assert!(matches!(
        match_pair(&empty, &empty, &config(8)).unwrap_err(),
        StereoError::EmptyImage { .. }
    ));
    let two = Image::<u8>::new(32, 24, 2);
    assert!(matches!(
        match_pair(&two, &two, &config(8)).unwrap_err(),
        StereoError::Channels { channels: 2, .. }
    ));
    let bad_p1 = Config {
        p1: 200,
        p2: 100,
        ..config(8)
    };
    assert!(matches!(
        match_pair(&pair.left, &pair.right, &bad_p1).unwrap_err(),
        StereoError::Setting { name: "p1", .. }
    ));
}

#[test]
fn a_smoothed_noisy_pair_keeps_fewer_but_more_accurate_pixels() {
    let pair = textured_pair(&occluding_spec(160, 120));
    let (left, right) = (
        with_noise(&pair.left, 40, 1),
        with_noise(&pair.right, 40, 2),
    );
    let run = |smoothed_uniqueness| {
        let config = Config {
            smoothed_uniqueness,
            ..config(32)
        };
        let mut matcher = tcod_stereo::Matcher::new(config);
        let disparity = matcher.match_pair(&left, &right).unwrap();
        assert!(
            matcher.last_prefilter_sigma().is_some(),
            "the noise is measured"
        );
        score(&disparity, &pair.truth, 2.0, Some(&visible(&pair)))
    };
    // The plain margin (5 %) against the default stricter one on smoothed pairs (measured:
    // 90 % valid with a mean error of 0.67 px against 70 % and 0.43 px).
    let (plain, strict) = (run(5), run(Config::default().smoothed_uniqueness));
    assert!(strict.density < plain.density - 0.1, "{plain:?} {strict:?}");
    assert!(
        strict.mean_abs_error < 0.8 * plain.mean_abs_error,
        "{plain:?} {strict:?}"
    );
    // Still most of the visible pixels, most of them right.
    assert!(strict.density > 0.6 && strict.bad < 0.4, "{strict:?}");
}
