#!/usr/bin/env python3
"""tcod's semi-global matcher against OpenCV's StereoSGBM on the same rectified pairs with exact
ground truth, in turns (OpenCV, tcod, OpenCV, tcod, ...) so both see the same machine load.

Pairs come from native stereo sequences with ground truth in .npy (tcod synth --stereo
--depth-format npy writes <name> and <name>_right; a Blender render's left/ and right/ too):

    tcod synth --preset quickstart --sequences 2 --frames 4 --stereo --depth-format npy --out /tmp/rig
    python3 crates/stereo/bench/opencv_sgbm.py --tcod target/release/tcod \
        --sequence /tmp/rig/quickstart_0000 /tmp/rig/quickstart_0000_right --max-disparity 64

or from `tcod bench stereo --save-pair DIR` (DIR/left.png, right.png, truth.npy):

    python3 crates/stereo/bench/opencv_sgbm.py --tcod target/release/tcod --pair DIR --max-disparity 128

Figures: bad-2 (share of pixels with ground truth whose disparity is missing or more than 2 px
off; invalid counts as bad), mean |error| over the pixels each matcher gave, and the median
time of the matcher alone: OpenCV on 2 threads (cv2.setNumThreads(2)), tcod through `tcod bench
stereo --json` with RAYON_NUM_THREADS=2. Needs numpy and opencv-python-headless.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np


def sgbm(max_disparity):
    """OpenCV's SGBM in the issue's setting: 3-way, P1 = 8·3·5², P2 = 32·3·5², block 5."""
    block = 5
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=max_disparity,
        blockSize=block,
        P1=8 * 3 * block * block,
        P2=32 * 3 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )


def opencv_disparity(matcher, left, right):
    raw = matcher.compute(left, right).astype(np.float32) / 16.0
    raw[raw <= 0] = 0.0  # OpenCV marks invalid with minDisparity - 1
    return raw


def scores(estimate, truth):
    has_truth = truth > 0
    given = has_truth & (estimate > 0)
    error = np.abs(estimate - truth)
    bad = has_truth & ~((estimate > 0) & (error <= 2.0))
    return {
        "bad2": float(bad.sum() / max(has_truth.sum(), 1)),
        "mae": float(error[given].mean()) if given.any() else float("nan"),
        "density": float(given.sum() / max(has_truth.sum(), 1)),
    }


def read_sequence_pairs(left_dir, right_dir, frames):
    """(name, left.png, right.png, truth disparity) of a native stereo sequence."""
    with open(os.path.join(left_dir, "sequence.json")) as f:
        left_meta = json.load(f)
    with open(os.path.join(right_dir, "sequence.json")) as f:
        right_meta = json.load(f)
    fx = left_meta["intrinsics"]["fx"]
    w2c_left = np.array(left_meta["frames"][0]["world_to_camera"], dtype=np.float64).reshape(4, 4)
    w2c_right = np.array(right_meta["frames"][0]["world_to_camera"], dtype=np.float64).reshape(4, 4)
    right_centre = np.linalg.inv(w2c_right)[:3, 3]
    baseline = (w2c_left[:3, :3] @ right_centre + w2c_left[:3, 3])[0]
    pairs = []
    names = [f["name"] for f in left_meta["frames"]]
    for name in names[: frames or None]:
        depth = np.load(os.path.join(left_dir, "gt", name + ".npy")).astype(np.float64)
        truth = np.where(depth > 0, fx * baseline / np.maximum(depth, 1e-12), 0.0).astype(np.float32)
        pairs.append(
            (
                os.path.basename(left_dir.rstrip("/")) + "/" + name,
                os.path.join(left_dir, "rgb", name + ".png"),
                os.path.join(right_dir, "rgb", name + ".png"),
                truth,
            )
        )
    return pairs, fx, baseline


def tcod_run(binary, left, right, max_disparity, paths, repeats):
    env = dict(os.environ, RAYON_NUM_THREADS="2")
    with tempfile.TemporaryDirectory() as out:
        target = os.path.join(out, "pair")
        subprocess.run(
            [binary, "stereo", "--left", left, "--right", right, "--out", target,
             "--max-disparity", str(max_disparity), "--paths", paths],
            check=True, env=env, stdout=subprocess.DEVNULL,
        )
        disparity = np.load(os.path.join(target, "disparity.npy"))
    timing = subprocess.run(
        [binary, "bench", "stereo", "--left", left, "--right", right, "--max-disparity",
         str(max_disparity), "--paths", paths, "--repeats", str(repeats), "--json"],
        check=True, env=env, capture_output=True, text=True,
    )
    return disparity, json.loads(timing.stdout)["ms"]


def opencv_run(left_path, right_path, max_disparity, repeats):
    cv2.setNumThreads(2)
    left, right = cv2.imread(left_path), cv2.imread(right_path)
    matcher = sgbm(max_disparity)
    disparity = opencv_disparity(matcher, left, right)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        matcher.compute(left, right)
        times.append((time.perf_counter() - start) * 1e3)
    return disparity, float(np.median(times))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tcod", required=True, help="the tcod binary (a release build)")
    parser.add_argument("--sequence", nargs=2, action="append", default=[], metavar=("LEFT", "RIGHT"))
    parser.add_argument("--pair", action="append", default=[], help="a folder with left.png, right.png, truth.npy")
    parser.add_argument("--frames", type=int, default=0, help="frames per sequence (0: all)")
    parser.add_argument("--max-disparity", type=int, default=64)
    parser.add_argument("--paths", choices=["4", "8"], default="8", help="tcod's aggregation paths")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if args.max_disparity % 16:
        sys.exit("--max-disparity must be a multiple of 16 (OpenCV's numDisparities)")

    pairs = []
    for left_dir, right_dir in args.sequence:
        found, fx, baseline = read_sequence_pairs(left_dir, right_dir, args.frames)
        print(f"{left_dir}: {len(found)} pairs, fx {fx:.1f} px, baseline {baseline:.4f}")
        pairs += found
    for folder in args.pair:
        truth = np.load(os.path.join(folder, "truth.npy")).astype(np.float32)
        pairs.append((folder, os.path.join(folder, "left.png"), os.path.join(folder, "right.png"), truth))
    if not pairs:
        sys.exit("give --sequence LEFT RIGHT or --pair DIR")

    totals = {"opencv": [], "tcod": []}
    print(f"{'pair':40s} {'matcher':8s} {'bad-2 %':>8s} {'MAE px':>8s} {'valid %':>8s} {'ms':>8s}")
    for name, left, right, truth in pairs:
        for matcher in ("opencv", "tcod"):  # in turns, pair by pair
            if matcher == "opencv":
                disparity, ms = opencv_run(left, right, args.max_disparity, args.repeats)
            else:
                disparity, ms = tcod_run(args.tcod, left, right, args.max_disparity, args.paths, args.repeats)
            s = scores(disparity, truth)
            totals[matcher].append((s, ms))
            print(f"{name:40s} {matcher:8s} {100 * s['bad2']:8.2f} {s['mae']:8.3f} {100 * s['density']:8.1f} {ms:8.1f}")
    print()
    for matcher, rows in totals.items():
        bad = np.mean([s["bad2"] for s, _ in rows])
        mae = np.nanmean([s["mae"] for s, _ in rows])
        ms = np.median([ms for _, ms in rows])
        print(f"{matcher:8s} mean bad-2 {100 * bad:.2f} %, mean MAE {mae:.3f} px, median {ms:.1f} ms per pair")


if __name__ == "__main__":
    main()
