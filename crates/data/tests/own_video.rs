//! Own video: a synthetic sequence rewritten as a COLMAP dense workspace and in the TUM RGB-D
//! layout reads back as itself, and its monocular version scaled by the workspace's sparse
//! points is about as accurate as the same estimate aligned per frame to the ground truth.

use std::path::Path;
use tcod_data::datasets::colmap::{Colmap, ColmapOptions, DenseMaps};
use tcod_data::datasets::colmap_points::{read_points_text, write_points_text};
use tcod_data::datasets::estimated::{DepthEncoding, EstimatedDepth, EstimatedFolder};
use tcod_data::datasets::sparse_alignment::{
    BelowMinimum, FrameStatus, SparseAlignOptions, SparsePoints, SparselyAligned,
};
use tcod_data::datasets::tum::{Tum, TumOptions};
use tcod_data::datasets::DatasetSequence;
use tcod_data::synth::generate::{generate, Preset, SynthOptions};
use tcod_data::synth::layouts::{
    write_colmap_workspace, write_monocular_estimate, write_tum_layout, SparseModelOptions,
};
use tcod_data::Sequence;
use tcod_geometry::alignment::fit_scale_shift;
use tcod_geometry::{is_valid_depth, DepthMap};

const FRAMES: usize = 6;

fn synthetic(dir: &Path) -> Sequence {
    let options = SynthOptions {
        sequences: 1,
        frames: FRAMES,
        width: 96,
        height: 64,
        seed: 11,
        ..SynthOptions::from_preset(Preset::Quickstart)
    };
    let written = generate(&options, dir, &indicatif::ProgressBar::hidden()).unwrap();
    Sequence::open(&written[0]).unwrap()
}

fn max_pose_error(a: &tcod_geometry::Pose, b: &tcod_geometry::Pose) -> f64 {
    (a.world_to_camera() - b.world_to_camera()).abs().max()
}

fn colmap(workspace: &Path, dense_maps: DenseMaps) -> Colmap {
    Colmap::open(
        workspace,
        ColmapOptions {
            dense_maps,
            align_scale: false,
            ..ColmapOptions::default()
        },
    )
    .unwrap()
}

#[test]
fn a_dense_workspace_reads_back_as_the_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let sequence = synthetic(&dir.path().join("synth"));
    let workspace = dir.path().join("ws/dense");
    write_colmap_workspace(&sequence, &workspace, &SparseModelOptions::default()).unwrap();
    for (kind, factor) in [
        (DenseMaps::Geometric, 1.0f32),
        (DenseMaps::Photometric, 1.02),
    ] {
        let reader = colmap(&workspace, kind);
        assert_eq!(reader.frame_count(), FRAMES);
        for i in 0..FRAMES {
            assert_eq!(reader.frame_name(i), sequence.frame_name(i));
            assert!(max_pose_error(&reader.pose(i), sequence.pose(i)) < 1e-12);
            let depth = reader.read_frame(i).unwrap().depth.unwrap();
            let truth = sequence.read_gt(i).unwrap().unwrap();
            assert_eq!(depth, truth.map(|&z| z * factor), "{kind:?} frame {i}");
        }
        assert!(reader.summary().notes[0].contains(kind.name()));
    }
    let observed = colmap(&workspace, DenseMaps::Geometric)
        .sparse_points()
        .unwrap();
    assert!(
        observed.iter().all(|points| points.len() >= 30),
        "{:?}",
        observed.iter().map(Vec::len).collect::<Vec<_>>()
    );
    // With the scale alignment on, the maps (in the model's unit) agree with the poses as
    // they are.
    let aligned = Colmap::open(&workspace, ColmapOptions::default()).unwrap();
    assert!((aligned.scale() - 1.0).abs() < 0.02, "{}", aligned.scale());

    // A track that names an image the model lacks is an error naming the file and the point.
    let points_file = workspace.join("sparse/points3D.txt");
    let mut points = read_points_text(&points_file).unwrap();
    points[3].track.push((77, 0));
    write_points_text(&points_file, &points).unwrap();
    let error = Colmap::open(&workspace, ColmapOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        error.contains("points3D.txt")
            && error.contains(&format!("point {} → image 77", points[3].id)),
        "{error}"
    );
    // A missing depth map is named.
    std::fs::write(&points_file, "").unwrap();
    let map = workspace.join(format!(
        "stereo/depth_maps/{}.png.geometric.bin",
        sequence.frame_name(2)
    ));
    std::fs::remove_file(&map).unwrap();
    let error = Colmap::open(&workspace, ColmapOptions::default())
        .unwrap_err()
        .to_string();
    assert!(error.contains(sequence.frame_name(2)), "{error}");
}

#[test]
fn a_tum_copy_converts_back_to_the_original_poses() {
    let dir = tempfile::tempdir().unwrap();
    let sequence = synthetic(&dir.path().join("synth"));
    let tum_dir = dir.path().join("tum");
    write_tum_layout(&sequence, &tum_dir, Some(3), 5).unwrap();
    let reader = Tum::open(&tum_dir, TumOptions::new(*sequence.intrinsics())).unwrap();
    // Frame 3 has no pose: left out and named; the repeated rgb.txt line counted.
    assert_eq!(reader.frame_count(), FRAMES - 1);
    let dropped = reader.summary().dropped.join("\n");
    assert!(
        dropped.contains("1000.100000") && dropped.contains("no pose"),
        "{dropped}"
    );
    let warnings = reader.summary().warnings.join("\n");
    assert!(
        warnings.contains("1 repeated timestamps in the colour list"),
        "{warnings}"
    );
    let kept: Vec<usize> = (0..FRAMES).filter(|&i| i != 3).collect();
    let mut worst: f64 = 0.0;
    for (read, &original) in kept.iter().enumerate() {
        worst = worst.max(max_pose_error(&reader.pose(read), sequence.pose(original)));
        let frame = reader.read_frame(read).unwrap();
        let truth = sequence.read_gt(original).unwrap().unwrap();
        let depth = frame.gt.unwrap();
        let depth_error = depth
            .data()
            .iter()
            .zip(truth.data())
            .filter(|(_, &t)| is_valid_depth(t) && t < 13.0)
            .map(|(&d, &t)| (d - t).abs())
            .fold(0.0f32, f32::max);
        // Half a PNG unit of rounding (and the f32 of the division).
        assert!(depth_error <= 1.1e-4, "frame {read}: {depth_error}");
        assert_eq!(frame.rgb, sequence.read_rgb8(original).unwrap());
    }
    eprintln!("TUM copy: largest pose entry error {worst:.3e}");
    assert!(worst < 1e-6, "{worst}");
    // A tolerance below the jitter leaves frames without depth, named.
    let strict = Tum::open(
        &tum_dir,
        TumOptions {
            tolerance: 1e-9,
            ..TumOptions::new(*sequence.intrinsics())
        },
    );
    match strict {
        Ok(reader) => assert!(reader
            .summary()
            .warnings
            .iter()
            .any(|w| w.contains("no depth map"))),
        Err(error) => assert!(error.to_string().contains("no colour frame"), "{error}"),
    }
    // Without the lists: rgb/ and depth/ named by timestamp, beside a trajectory named on
    // its own (as a SLAM system writes one next to any image + depth folder).
    let trajectory = dir.path().join("slam.txt");
    std::fs::rename(tum_dir.join("groundtruth.txt"), &trajectory).unwrap();
    std::fs::remove_file(tum_dir.join("rgb.txt")).unwrap();
    std::fs::remove_file(tum_dir.join("depth.txt")).unwrap();
    let folders = Tum::open(
        &tum_dir,
        TumOptions {
            poses: Some(trajectory),
            ..TumOptions::new(*sequence.intrinsics())
        },
    )
    .unwrap();
    assert_eq!(folders.frame_count(), FRAMES - 1);
    for (read, &original) in kept.iter().enumerate() {
        assert_eq!(folders.frame_name(read), reader.frame_name(read));
        assert!(max_pose_error(&folders.pose(read), sequence.pose(original)) < 1e-6);
    }
    assert!(folders.summary().notes[0].contains("timestamps from the file names"));
}

/// Pooled mean |d − g| / g over the pixels where both are valid.
fn rae(predictions: &[DepthMap], truths: &[DepthMap]) -> f64 {
    let (mut sum, mut count) = (0.0, 0usize);
    for (p, g) in predictions.iter().zip(truths) {
        for (&d, &t) in p.data().iter().zip(g.data()) {
            if is_valid_depth(d) && is_valid_depth(t) {
                sum += ((d - t).abs() / t) as f64;
                count += 1;
            }
        }
    }
    sum / count as f64
}

/// The estimate aligned per frame to the ground truth (scale and shift in inverse depth).
fn aligned_to_truth(estimate: &DepthMap, truth: &DepthMap) -> DepthMap {
    let inverse = |m: &DepthMap| -> Vec<f32> { m.data().iter().map(|&d| 1.0 / d).collect() };
    let mask: Vec<bool> = estimate
        .data()
        .iter()
        .zip(truth.data())
        .map(|(&d, &t)| is_valid_depth(d) && is_valid_depth(t))
        .collect();
    let fit = fit_scale_shift(&inverse(estimate), &inverse(truth), &mask).unwrap();
    estimate.map(|&d| {
        let inverse = fit.apply(1.0 / d as f64);
        if is_valid_depth(d) && inverse > 0.0 {
            (1.0 / inverse) as f32
        } else {
            0.0
        }
    })
}

#[test]
fn monocular_depth_scaled_by_sparse_points_is_nearly_as_good_as_aligned_to_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let sequence = synthetic(&dir.path().join("synth"));
    let workspace = dir.path().join("ws/dense");
    write_colmap_workspace(
        &sequence,
        &workspace,
        &SparseModelOptions {
            points: 300,
            ..SparseModelOptions::default()
        },
    )
    .unwrap();
    let mono = dir.path().join("mono");
    let factors = write_monocular_estimate(&sequence, &mono, 3).unwrap();
    let open = || {
        Colmap::open(
            &workspace,
            ColmapOptions {
                depth: Some(EstimatedFolder::new(&mono, DepthEncoding::Inverse).unwrap()),
                align_scale: false,
                ..ColmapOptions::default()
            },
        )
        .unwrap()
    };
    let reader = open();
    let observed = reader.sparse_points().unwrap();
    let aligned = SparselyAligned::new(
        Box::new(open()),
        EstimatedDepth::Own,
        &SparsePoints::Observed(observed.clone()),
        SparseAlignOptions::default(),
    )
    .unwrap();
    assert_eq!(aligned.frame_count(), FRAMES);
    let truths: Vec<DepthMap> = (0..FRAMES)
        .map(|i| sequence.read_gt(i).unwrap().unwrap())
        .collect();
    let raw: Vec<DepthMap> = (0..FRAMES)
        .map(|i| reader.read_frame(i).unwrap().depth.unwrap())
        .collect();
    let sparse: Vec<DepthMap> = (0..FRAMES)
        .map(|i| aligned.read_frame(i).unwrap().depth.unwrap())
        .collect();
    let oracle: Vec<DepthMap> = raw
        .iter()
        .zip(&truths)
        .map(|(e, t)| aligned_to_truth(e, t))
        .collect();
    let (rae_sparse, rae_oracle, rae_raw) = (
        rae(&sparse, &truths),
        rae(&oracle, &truths),
        rae(&raw, &truths),
    );
    eprintln!(
        "RAE: sparse {rae_sparse:.5}, per-frame to ground truth {rae_oracle:.5} (ratio {:.3}), unaligned {rae_raw:.5}; factors {factors:?}",
        rae_sparse / rae_oracle
    );
    for fit in &aligned.report().frames {
        eprintln!(
            "  {} {} points, {} inliers, residual {:.3}%",
            fit.name,
            fit.points,
            fit.inliers,
            100.0 * fit.median_relative_residual.unwrap()
        );
    }
    assert!(
        rae_sparse <= 1.1 * rae_oracle,
        "{rae_sparse} vs {rae_oracle}"
    );
    assert!(rae_raw > 3.0 * rae_sparse);

    // The same points as a world-coordinate file, projected into every frame (no tracks):
    // points hidden behind surfaces are outliers the fit rejects.
    let world = SparsePoints::read_world(&workspace.join("sparse/points3D.txt")).unwrap();
    let projected = SparselyAligned::new(
        Box::new(open()),
        EstimatedDepth::Own,
        &world,
        SparseAlignOptions::default(),
    )
    .unwrap();
    let from_world: Vec<DepthMap> = (0..FRAMES)
        .map(|i| projected.read_frame(i).unwrap().depth.unwrap())
        .collect();
    let rae_world = rae(&from_world, &truths);
    eprintln!("RAE with the points projected from a world file: {rae_world:.5}");
    assert!(rae_world <= 1.1 * rae_oracle, "{rae_world} vs {rae_oracle}");

    // Smoothing applies the moving median of the neighbours' fits.
    let smoothed = SparselyAligned::new(
        Box::new(open()),
        EstimatedDepth::Own,
        &SparsePoints::Observed(observed.clone()),
        SparseAlignOptions {
            smoothing: 1,
            ..SparseAlignOptions::default()
        },
    )
    .unwrap();
    let fits = &smoothed.report().frames;
    let scales: Vec<f64> = fits.iter().map(|f| f.fitted.unwrap().scale).collect();
    let mut window = scales[1..4].to_vec();
    window.sort_by(f64::total_cmp);
    assert_eq!(fits[2].applied.unwrap().scale, window[1]);
    assert_eq!(fits[2].fitted, aligned.report().frames[2].fitted);

    // A frame without points: left unscaled (named) or dropped, as asked.
    let mut thinned = observed.clone();
    thinned[2].clear();
    for (policy, frames, status) in [
        (BelowMinimum::Keep, FRAMES, FrameStatus::Unscaled),
        (BelowMinimum::Drop, FRAMES - 1, FrameStatus::Dropped),
    ] {
        let aligned = SparselyAligned::new(
            Box::new(open()),
            EstimatedDepth::Own,
            &SparsePoints::Observed(thinned.clone()),
            SparseAlignOptions {
                below_minimum: policy,
                ..SparseAlignOptions::default()
            },
        )
        .unwrap();
        assert_eq!(aligned.frame_count(), frames);
        assert_eq!(aligned.report().frames[2].status, status);
        let warning = aligned.summary().warnings.join("\n");
        assert!(warning.contains(sequence.frame_name(2)), "{warning}");
        if policy == BelowMinimum::Keep {
            assert_eq!(aligned.read_frame(2).unwrap().depth.unwrap(), raw[2]);
        } else {
            assert!((0..frames).all(|i| aligned.frame_name(i) != sequence.frame_name(2)));
        }
    }
    // Every frame below the minimum and dropped: an error, not an empty sequence.
    let error = SparselyAligned::new(
        Box::new(open()),
        EstimatedDepth::Own,
        &SparsePoints::Observed(vec![Vec::new(); FRAMES]),
        SparseAlignOptions {
            below_minimum: BelowMinimum::Drop,
            ..SparseAlignOptions::default()
        },
    )
    .err()
    .unwrap();
    assert!(
        error.to_string().contains("every frame would be dropped"),
        "{error}"
    );
}
