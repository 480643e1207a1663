"""Blender fine-tuning renders for tcod (docs/method.md §3, supplement A3), written as native sequences.

Run with Blender 3.4 or newer (Debian's `blender` package is 3.4.1):

    blender -b -P datasets/blender/render.py -- --out DIR --sequences N --frames F \
        --size WxH --seed S [--samples K] [--baseline B] [--fps R] [--first I]

Every sequence is an indoor room (walls, floor, ceiling, furniture-like boxes, procedurally
textured materials, area and point lights) with several humanoid figures -- procedurally built
armatures (hips, spine, chest, neck, head, arms, legs) with skinned meshes -- that walk, sway,
turn, bend and gesture with random phases, seen by a stereo pair on a random smooth trajectory.
No external assets. Cycles renders on the CPU with denoising off (Debian's Blender is built
without OpenImageDenoise).

Output, per sequence `DIR/seq_NNNN/`:

    scene.json        the scene description (objects, figures, trajectories, settings): the same
                      seed gives the same file, byte for byte
    left/, right/     one native sequence per camera (docs/method.md §4):
        sequence.json   size, intrinsics, OpenCV world-to-camera pose of every frame
        rgb/NNNNNN.png  8-bit RGB
        gt/NNNNNN.npy   ground-truth z-depth in metres (float32 H x W)
        dynamic/NNNNNN.png  mask of the moving figures (255 = figure)
        flow/NNNNNN.flo forward optical flow t -> t+1 in pixels (not for the last frame)

`DIR/probe.json` records what the probe (below) measured. `--describe-only` writes the
scene.json files without rendering.

There is no `depth/`: the estimated depth d_t is made later, by an estimator the user runs on
the renders or by tcod's simulator at training time. `sequence.json` is written last, so an
interrupted sequence never looks complete; a rerun skips complete sequences and renders the
others again.

Conventions, each converted once, here:
- Depth: a probe render at start-up (a plane facing the camera) measures whether the depth
  pass holds z-depth or the distance along the ray; Blender 3.4's Cycles gives z-depth, and the
  script converts ray distance should another version give that.
- Poses: Blender's camera looks down its -Z axis with +Y up and `matrix_world` is
  camera-to-world; the sequences store OpenCV (x right, y down, z forward) world-to-camera.
- Flow: the vector pass holds, per pixel, the motion towards the previous and the next frame in
  Blender's bottom-up pixel coordinates; the same probe measures its signs (by moving the plane)
  and the script stores the forward flow in top-down pixel coordinates.
"""

import argparse
import array
import json
import math
import os
import random
import shutil
import struct
import sys
import time
import zlib

import bmesh
import bpy
from mathutils import Matrix, Vector

SCENE_FORMAT = "tcod-blender-scene/1"
SEQUENCE_FORMAT = "tcod-sequence/1"
CAMERAS = ("left", "right")
FIGURE_PASS_INDEX_BASE = 1  # figures get pass indices 1, 2, ...; everything static is 0


# ----------------------------------------------------------------------------------------------
# Arguments


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="blender -b -P datasets/blender/render.py --",
        description="Renders Blender fine-tuning sequences for tcod as native sequences "
        "(left and right camera each a sequence with rgb/, gt/, dynamic/, flow/).",
        epilog="Writes OUT/seq_NNNN/scene.json (the scene description, the same for the same "
        "seed) and OUT/seq_NNNN/left/ and right/ (native sequences without depth/: sequence.json, "
        "rgb/*.png, gt/*.npy z-depth in metres, dynamic/*.png figure mask, flow/*.flo forward "
        "flow), and OUT/probe.json (what the depth and vector passes were measured to hold). "
        "Complete sequences are skipped on a rerun. Check one with `tcod check OUT/seq_0000/left`.",
    )
    parser.add_argument("--out", required=True, help="output folder (created)")
    parser.add_argument("--sequences", type=int, required=True, help="how many sequences")
    parser.add_argument("--frames", type=int, required=True, help="frames per sequence (>= 2)")
    parser.add_argument("--size", required=True, help="image size WxH, e.g. 1280x720")
    parser.add_argument("--seed", type=int, required=True, help="seed of the scene descriptions")
    parser.add_argument("--samples", type=int, default=64, help="Cycles samples per pixel (64)")
    parser.add_argument(
        "--baseline", type=float, default=0.1, help="stereo baseline in metres (0.1)"
    )
    parser.add_argument("--fps", type=float, default=24.0, help="frames per second (24)")
    parser.add_argument(
        "--first", type=int, default=0, help="index of the first sequence, to split a set (0)"
    )
    parser.add_argument(
        "--describe-only",
        action="store_true",
        help="write each sequence's scene.json and stop (no rendering, no probe)",
    )
    args = parser.parse_args(argv)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        parser.error(f"--size {args.size!r}: expected WxH, e.g. 1280x720")
    if width < 8 or height < 8:
        parser.error(f"--size {args.size!r}: both sides must be at least 8 pixels")
    if args.frames < 2:
        parser.error(f"--frames {args.frames}: a sequence needs at least 2 frames")
    if args.sequences < 1:
        parser.error(f"--sequences {args.sequences}: need at least one")
    if args.samples < 1:
        parser.error(f"--samples {args.samples}: need at least one")
    if not (0.0 < args.baseline < 2.0):
        parser.error(f"--baseline {args.baseline}: expected metres in (0, 2)")
    if not (args.fps > 0.0):
        parser.error(f"--fps {args.fps}: must be positive")
    if args.first < 0:
        parser.error(f"--first {args.first}: must be >= 0")
    args.width, args.height = width, height
    args.out = os.path.abspath(args.out)  # Blender reads relative output paths its own way
    return args


def script_args():
    argv = sys.argv
    return argv[argv.index("--") + 1:] if "--" in argv else []


# ----------------------------------------------------------------------------------------------
# The scene description: plain data from the seed alone (no Blender calls), so it is the same
# for the same seed. Numbers are rounded once so the JSON says exactly what is built.


def rnd(x, digits=5):
    return round(float(x), digits)


def rvec(values, digits=5):
    return [rnd(v, digits) for v in values]


def random_colour(rng, hue_range=(0.0, 1.0), sat=(0.2, 0.6), val=(0.3, 0.8)):
    h = rng.uniform(*hue_range) % 1.0
    s = rng.uniform(*sat)
    v = rng.uniform(*val)
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return rvec(rgb, 4)


def material_spec(rng, kind):
    """A procedural material: a texture between two colours, a bump and a roughness."""
    if kind == "wood":
        base = random_colour(rng, (0.05, 0.11), (0.4, 0.7), (0.25, 0.6))
        texture = "wave"
    elif kind == "plaster":
        base = random_colour(rng, (0.0, 1.0), (0.03, 0.25), (0.55, 0.85))
        texture = "noise"
    elif kind == "tiles":
        base = random_colour(rng, (0.0, 1.0), (0.05, 0.4), (0.4, 0.8))
        texture = "checker"
    elif kind == "brick":
        base = random_colour(rng, (0.0, 0.08), (0.4, 0.7), (0.3, 0.6))
        texture = "brick"
    elif kind == "fabric":
        base = random_colour(rng, (0.0, 1.0), (0.3, 0.8), (0.2, 0.7))
        texture = rng.choice(["noise", "wave", "checker"])
    elif kind == "metal":
        base = random_colour(rng, (0.0, 1.0), (0.0, 0.15), (0.4, 0.8))
        texture = "noise"
    elif kind == "stone":
        base = random_colour(rng, (0.0, 1.0), (0.0, 0.2), (0.3, 0.7))
        texture = "voronoi"
    elif kind == "skin":
        base = random_colour(rng, (0.03, 0.09), (0.25, 0.6), (0.3, 0.85))
        texture = "noise"
    elif kind == "cloth":
        base = random_colour(rng, (0.0, 1.0), (0.2, 0.8), (0.15, 0.8))
        texture = rng.choice(["noise", "wave", "checker"])
    else:
        raise ValueError(kind)
    shade = rng.uniform(0.55, 0.85)
    return {
        "kind": kind,
        "texture": texture,
        "colour": base,
        "colour2": rvec([c * shade for c in base], 4),
        "scale": rnd(rng.uniform(2.0, 8.0) if kind not in ("tiles", "brick") else rng.uniform(1.0, 3.0)),
        "roughness": rnd(rng.uniform(0.3, 0.6) if kind == "metal" else rng.uniform(0.5, 0.95)),
        "metallic": rnd(rng.uniform(0.6, 1.0) if kind == "metal" else 0.0),
        "bump": rnd(rng.uniform(0.05, 0.3)),
    }


def box(center, size):
    return {"center": rvec(center), "size": rvec(size)}


def furniture(rng, kind, width, depth):
    """Boxes of one furniture-like piece in its own frame (x along the wall, y out of it, z up)."""
    boxes = []
    if kind == "table":
        height = rng.uniform(0.7, 0.8)
        top = 0.04
        boxes.append(box((0, 0, height - top / 2), (width, depth, top)))
        leg = 0.05
        for sx in (-1, 1):
            for sy in (-1, 1):
                boxes.append(box((sx * (width / 2 - leg), sy * (depth / 2 - leg), (height - top) / 2),
                                 (leg, leg, height - top)))
    elif kind == "cabinet":
        height = rng.uniform(0.8, 1.9)
        boxes.append(box((0, 0, height / 2), (width, depth, height)))
        boxes.append(box((0, depth / 2 + 0.01, height * 0.5), (width * 0.9, 0.02, height * 0.85)))
    elif kind == "shelf":
        height = rng.uniform(1.2, 2.2)
        side = 0.03
        for sx in (-1, 1):
            boxes.append(box((sx * (width / 2 - side / 2), 0, height / 2), (side, depth, height)))
        boxes.append(box((0, -depth / 2 + 0.01, height / 2), (width, 0.02, height)))
        levels = rng.randint(3, 5)
        for k in range(levels + 1):
            z = side / 2 + k * (height - side) / levels
            boxes.append(box((0, 0, z), (width, depth, side)))
            if 0 < k < levels + 1 and k < levels:
                # a few books or boxes on the shelf
                x = -width / 2 + side
                while x < width / 2 - 0.15:
                    w = rng.uniform(0.05, 0.2)
                    h = rng.uniform(0.12, min(0.3, (height - side) / levels - 0.05))
                    if rng.random() < 0.8:
                        boxes.append(box((x + w / 2, 0, z + side / 2 + h / 2), (w * 0.9, depth * 0.8, h)))
                    x += w
    elif kind == "sofa":
        seat = rng.uniform(0.4, 0.5)
        boxes.append(box((0, 0, seat / 2), (width, depth, seat)))
        boxes.append(box((0, -depth / 2 + 0.1, seat + 0.25), (width, 0.2, 0.5)))
        for sx in (-1, 1):
            boxes.append(box((sx * (width / 2 - 0.1), 0, seat + 0.1), (0.2, depth, 0.2)))
    elif kind == "crates":
        z = 0.0
        size = min(width, depth)
        for _ in range(rng.randint(1, 3)):
            s = size * rng.uniform(0.6, 1.0)
            boxes.append(box((rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), z + s / 2), (s, s, s)))
            z += s
            size = s
    elif kind == "lamp":
        height = rng.uniform(1.3, 1.8)
        boxes.append(box((0, 0, 0.02), (0.3, 0.3, 0.04)))
        boxes.append(box((0, 0, height / 2), (0.04, 0.04, height)))
        boxes.append(box((0, 0, height + 0.1), (0.35, 0.35, 0.25)))
    else:
        raise ValueError(kind)
    return boxes


FURNITURE_SIZES = {
    "table": ((1.0, 1.8), (0.6, 0.9)),
    "cabinet": ((0.6, 1.4), (0.4, 0.6)),
    "shelf": ((0.8, 1.6), (0.3, 0.4)),
    "sofa": ((1.6, 2.2), (0.8, 0.95)),
    "crates": ((0.5, 0.8), (0.5, 0.8)),
    "lamp": ((0.4, 0.4), (0.4, 0.4)),
}
FURNITURE_MATERIALS = {
    "table": "wood",
    "cabinet": "wood",
    "shelf": "wood",
    "sofa": "fabric",
    "crates": "wood",
    "lamp": "metal",
}


def room_description(rng):
    size_x = rng.uniform(6.5, 9.0)
    size_y = rng.uniform(6.0, 8.5)
    height = rng.uniform(2.6, 3.2)
    room = {
        "size": rvec((size_x, size_y, height)),
        "floor": material_spec(rng, rng.choice(["wood", "tiles", "stone"])),
        "walls": [material_spec(rng, rng.choice(["plaster", "plaster", "brick", "tiles"])) for _ in range(4)],
        "ceiling": material_spec(rng, "plaster"),
    }
    # Furniture along the side and back walls; the strip near the front wall (y < -Y/2 + 2.2)
    # stays free for the camera.
    pieces = []
    slots = []
    y_front = -size_y / 2 + 2.2
    for wall in ("back", "left", "right"):
        if wall == "back":
            start, end = -size_x / 2 + 0.2, size_x / 2 - 0.2
        else:
            start, end = y_front, size_y / 2 - 0.2
        position = start + rng.uniform(0.0, 0.6)
        while True:
            kind = rng.choice(list(FURNITURE_SIZES))
            (w0, w1), (d0, d1) = FURNITURE_SIZES[kind]
            width, depth = rng.uniform(w0, w1), rng.uniform(d0, d1)
            if position + width > end:
                break
            slots.append((wall, position + width / 2, kind, width, depth))
            position += width + rng.uniform(0.1, 1.2)
    for index, (wall, along, kind, width, depth) in enumerate(slots):
        gap = 0.02
        if wall == "back":
            location, angle = (along, size_y / 2 - depth / 2 - gap), math.pi
        elif wall == "left":
            location, angle = (-size_x / 2 + depth / 2 + gap, along), -math.pi / 2
        else:
            location, angle = (size_x / 2 - depth / 2 - gap, along), math.pi / 2
        pieces.append({
            "name": f"furniture_{index:02d}_{kind}",
            "kind": kind,
            "location": rvec((location[0], location[1], 0.0)),
            "rotation_z": rnd(angle),
            "boxes": furniture(rng, kind, width, depth),
            "material": material_spec(rng, FURNITURE_MATERIALS[kind]),
        })
    # Pictures on the walls: thin textured panels.
    pictures = []
    for index in range(rng.randint(2, 5)):
        wall = rng.choice(["back", "left", "right"])
        w, h = rng.uniform(0.4, 1.2), rng.uniform(0.3, 0.9)
        z = rng.uniform(1.3, min(2.2, height - h / 2 - 0.1))
        if wall == "back":
            loc, angle = (rng.uniform(-size_x / 2 + 1, size_x / 2 - 1), size_y / 2 - 0.012), 0.0
        elif wall == "left":
            loc, angle = (-size_x / 2 + 0.012, rng.uniform(y_front, size_y / 2 - 1)), math.pi / 2
        else:
            loc, angle = (size_x / 2 - 0.012, rng.uniform(y_front, size_y / 2 - 1)), -math.pi / 2
        pictures.append({
            "name": f"picture_{index:02d}",
            "location": rvec((loc[0], loc[1], z)),
            "rotation_z": rnd(angle),
            "size": rvec((w, 0.02, h)),
            "material": material_spec(rng, rng.choice(["fabric", "stone", "tiles"])),
        })
    room["furniture"] = pieces
    room["pictures"] = pictures
    lights = []
    for index in range(rng.randint(1, 3)):
        lights.append({
            "name": f"ceiling_light_{index}",
            "type": "AREA",
            "location": rvec((rng.uniform(-size_x / 3, size_x / 3), rng.uniform(-size_y / 3, size_y / 3), height - 0.02)),
            "size": rnd(rng.uniform(0.6, 1.4)),
            "power": rnd(rng.uniform(250.0, 600.0)),
            "colour": random_colour(rng, (0.05, 0.15), (0.0, 0.25), (1.0, 1.0)),
        })
    lights.append({
        "name": "lamp_light",
        "type": "POINT",
        "location": rvec((rng.uniform(-size_x / 3, size_x / 3), rng.uniform(0, size_y / 3), rng.uniform(1.5, 2.2))),
        "size": rnd(rng.uniform(0.05, 0.2)),
        "power": rnd(rng.uniform(60.0, 200.0)),
        "colour": random_colour(rng, (0.05, 0.12), (0.1, 0.4), (1.0, 1.0)),
    })
    room["lights"] = lights
    return room


def figure_region(room):
    size_x, size_y, _ = room["size"]
    return (-size_x / 2 + 1.4, size_x / 2 - 1.4, -size_y / 2 + 2.6, size_y / 2 - 1.4)


def figure_description(rng, index, room, centres):
    x0, x1, y0, y1 = figure_region(room)
    # Centres apart from the other figures' so that their paths rarely cross.
    for _ in range(50):
        centre = (rng.uniform(x0, x1), rng.uniform(y0, y1))
        if all(math.dist(centre, c) > 1.2 for c in centres):
            break
    centres.append(centre)
    walking = rng.random() < 0.7
    margin = min(centre[0] - x0, x1 - centre[0], centre[1] - y0, y1 - centre[1])
    radius = max(0.3, min(rng.uniform(0.6, 1.5), margin + 0.5)) if walking else 0.0
    speed = rng.uniform(0.6, 1.2) if walking else 0.0
    height = rng.uniform(1.55, 1.9)
    return {
        "name": f"figure_{index}",
        "pass_index": FIGURE_PASS_INDEX_BASE + index,
        "height": rnd(height),
        "build": rnd(rng.uniform(0.85, 1.2)),
        "motion": "walk" if walking else "idle",
        "path": {
            "centre": rvec(centre),
            "radius": rnd(radius),
            "start_angle": rnd(rng.uniform(0, 2 * math.pi)),
            # angular speed (rad/s); its sign is the walking direction
            "angular_speed": rnd((speed / radius if walking else 0.0) * rng.choice([-1, 1])),
            "heading": rnd(rng.uniform(0, 2 * math.pi)),  # idle figures' mean heading
        },
        "gait": {
            "cadence": rnd(speed / (0.75 * height) if walking else 0.0),  # gait cycles per second
            "phase": rnd(rng.uniform(0, 2 * math.pi)),
            "leg_swing": rnd(rng.uniform(0.35, 0.55) if walking else 0.0),
            "knee": rnd(rng.uniform(0.4, 0.8) if walking else 0.1),
            "arm_swing": rnd(rng.uniform(0.2, 0.45) if walking else 0.0),
        },
        "sway": {"amplitude": rnd(rng.uniform(0.04, 0.12 if walking else 0.25)),
                 "frequency": rnd(rng.uniform(0.2, 0.6)), "phase": rnd(rng.uniform(0, 2 * math.pi))},
        "turn": {"amplitude": rnd(0.0 if walking else rng.uniform(0.4, 1.2)),
                 "frequency": rnd(rng.uniform(0.1, 0.35)), "phase": rnd(rng.uniform(0, 2 * math.pi))},
        "bend": {"amplitude": rnd(rng.uniform(0.1, 0.35) if walking else rng.uniform(0.3, 0.8)),
                 "frequency": rnd(rng.uniform(0.15, 0.45)), "phase": rnd(rng.uniform(0, 2 * math.pi))},
        "head": {"amplitude": rnd(rng.uniform(0.3, 0.8)),
                 "frequency": rnd(rng.uniform(0.2, 0.6)), "phase": rnd(rng.uniform(0, 2 * math.pi))},
        "gesture": {"amplitude": rnd(rng.uniform(0.2, 0.6) if walking else rng.uniform(0.6, 1.6)),
                    "frequency": rnd(rng.uniform(0.2, 0.6)), "phase": rnd(rng.uniform(0, 2 * math.pi)),
                    "side": rng.choice(["left", "right", "both"])},
        "materials": {
            "skin": material_spec(rng, "skin"),
            "shirt": material_spec(rng, "cloth"),
            "trousers": material_spec(rng, "cloth"),
            "shoes": material_spec(rng, "fabric"),
        },
    }


def sinusoid_sum(rng, amplitude, frequency_range):
    """Two sinusoids per axis: a smooth random path, as (amplitude, frequency, phase) triples."""
    terms = []
    for axis_amplitude in amplitude:
        axis = []
        for k in range(2):
            axis.append(rvec((axis_amplitude * rng.uniform(0.4, 1.0) / (k + 1),
                              rng.uniform(*frequency_range) * (k + 1),
                              rng.uniform(0, 2 * math.pi))))
        terms.append(axis)
    return terms


def camera_description(rng, room, frames, fps, baseline):
    size_x, size_y, height = room["size"]
    duration = frames / fps
    # The rig starts by hand-picked rules (near the front wall, at eye height, looking into the
    # room), then follows a random smooth path: a drift plus two sinusoids per axis.
    position = (rng.uniform(-0.8, 0.8), -size_y / 2 + rng.uniform(0.9, 1.5), rng.uniform(1.2, 1.8))
    target = (rng.uniform(-1.0, 1.0), rng.uniform(0.0, 1.5), rng.uniform(0.8, 1.3))
    drift = (rng.uniform(-0.4, 0.4), rng.uniform(-0.1, 0.3), rng.uniform(-0.1, 0.1))
    return {
        "baseline": rnd(baseline),
        "focal_length_mm": rnd(rng.uniform(22.0, 32.0)),
        "sensor_width_mm": 36.0,
        "start_position": rvec(position),
        "start_target": rvec(target),
        "drift": rvec(drift),  # m/s
        "position_terms": sinusoid_sum(rng, (0.25, 0.15, 0.08), (0.15, 0.4)),
        "target_terms": sinusoid_sum(rng, (0.7, 0.4, 0.25), (0.1, 0.35)),
        "roll_amplitude": rnd(rng.uniform(0.0, 0.05)),
        "roll_frequency": rnd(rng.uniform(0.1, 0.3)),
        "roll_phase": rnd(rng.uniform(0, 2 * math.pi)),
        "duration": rnd(duration),
    }


def scene_description(seed, index, args):
    rng = random.Random(seed * 1_000_003 + index)
    room = room_description(rng)
    centres = []
    figures = [figure_description(rng, k, room, centres) for k in range(rng.randint(2, 4))]
    camera = camera_description(rng, room, args.frames, args.fps, args.baseline)
    scene = {
        "format": SCENE_FORMAT,
        "seed": seed,
        "sequence": index,
        "frames": args.frames,
        "fps": args.fps,
        "width": args.width,
        "height": args.height,
        "samples": args.samples,
        "cycles_seed": rng.randrange(1 << 30),
        "room": room,
        "figures": figures,
        "camera": camera,
    }
    # The sampled trajectories, for inspection (the renderer evaluates the same functions).
    scene["trajectories"] = {
        "camera_rig": [],
        "figures": {f["name"]: [] for f in figures},
    }
    for frame in range(args.frames):
        t = frame / args.fps
        rig = rig_pose(camera, room, t)
        scene["trajectories"]["camera_rig"].append(
            {"frame": frame, "position": rvec(rig[0]), "target": rvec(rig[1]), "roll": rnd(rig[2])})
        for f in figures:
            x, y, heading, bob = figure_root(f, t)
            scene["trajectories"]["figures"][f["name"]].append(
                {"frame": frame, "position": rvec((x, y, bob)), "heading": rnd(heading)})
    return scene


# ----------------------------------------------------------------------------------------------
# Motion: smooth functions of time, shared by the description and the renderer


def evaluate_terms(terms, t):
    return [sum(a * math.sin(2 * math.pi * f * t + p) for a, f, p in axis) for axis in terms]


def rig_pose(camera, room, t):
    """Camera rig position, look-at target and roll at time t (seconds)."""
    size_x, size_y, height = room["size"]
    offset = evaluate_terms(camera["position_terms"], t)
    position = [camera["start_position"][i] + camera["drift"][i] * t + offset[i] for i in range(3)]
    # Keep the rig inside the free strip of the room.
    position[0] = min(max(position[0], -size_x / 2 + 0.5), size_x / 2 - 0.5)
    position[1] = min(max(position[1], -size_y / 2 + 0.4), -size_y / 2 + 2.0)
    position[2] = min(max(position[2], 0.6), height - 0.4)
    aim = evaluate_terms(camera["target_terms"], t)
    target = [camera["start_target"][i] + aim[i] for i in range(3)]
    roll = camera["roll_amplitude"] * math.sin(2 * math.pi * camera["roll_frequency"] * t + camera["roll_phase"])
    return position, target, roll


def figure_root(figure, t):
    """World position (x, y), heading (direction of travel, radians) and hip bob of a figure."""
    path = figure["path"]
    gait = figure["gait"]
    if figure["motion"] == "walk":
        angle = path["start_angle"] + path["angular_speed"] * t
        x = path["centre"][0] + path["radius"] * math.cos(angle)
        y = path["centre"][1] + path["radius"] * math.sin(angle)
        heading = angle + math.copysign(math.pi / 2, path["angular_speed"])
    else:
        x, y = path["centre"]
        turn = figure["turn"]
        heading = path["heading"] + turn["amplitude"] * math.sin(2 * math.pi * turn["frequency"] * t + turn["phase"])
    phase = 2 * math.pi * gait["cadence"] * t + gait["phase"]
    bob = 0.012 * figure["height"] * math.cos(2 * phase) if figure["motion"] == "walk" else 0.0
    return x, y, heading, bob


def wave(spec, t):
    return spec["amplitude"] * math.sin(2 * math.pi * spec["frequency"] * t + spec["phase"])


def bump_wave(spec, t):
    """A smooth pulse in [0, amplitude]: bends and gestures come and go."""
    s = max(0.0, math.sin(2 * math.pi * spec["frequency"] * t + spec["phase"]))
    return spec["amplitude"] * s * s


def figure_pose(figure, t):
    """Bone rotations (XYZ Euler, bone-local; +X bends a bone's tip forward) at time t."""
    gait = figure["gait"]
    phase = 2 * math.pi * gait["cadence"] * t + gait["phase"]
    bend = bump_wave(figure["bend"], t)
    sway = wave(figure["sway"], t)
    gesture = bump_wave(figure["gesture"], t)
    pose = {
        "hips": (0.0, 0.08 * math.sin(phase) * (gait["leg_swing"] > 0), 0.0),
        "spine": (0.6 * bend, 0.1 * math.sin(phase), sway),
        "chest": (0.4 * bend, -0.15 * math.sin(phase), 0.5 * sway),
        "neck": (0.1 * bend, 0.0, 0.0),
        "head": (0.15 * math.sin(2 * math.pi * figure["head"]["frequency"] * 0.7 * t),
                 wave(figure["head"], t), -0.3 * sway),
    }
    for side, sign, leg_phase in (("right", 1.0, phase), ("left", -1.0, phase + math.pi)):
        swing = gait["leg_swing"] * math.sin(leg_phase)
        knee = gait["knee"] * (0.5 + 0.5 * math.sin(leg_phase + math.pi / 2)) if gait["leg_swing"] else gait["knee"] * (0.5 + 0.5 * math.sin(2 * math.pi * figure["sway"]["frequency"] * t + sign))
        raised = gesture if figure["gesture"]["side"] in (side, "both") else 0.0
        pose[f"thigh.{side}"] = (swing + 0.4 * bend, 0.0, 0.0)
        pose[f"shin.{side}"] = (-knee - 0.5 * bend, 0.0, 0.0)
        pose[f"foot.{side}"] = (0.25 * math.sin(leg_phase) * (gait["leg_swing"] > 0), 0.0, 0.0)
        pose[f"upper_arm.{side}"] = (-gait["arm_swing"] * math.sin(leg_phase) + raised, 0.0, -sign * (0.12 + 0.5 * raised))
        pose[f"forearm.{side}"] = (0.25 + 0.2 * gait["arm_swing"] * (1 + math.sin(leg_phase)) + 0.6 * raised, 0.0, 0.0)
        pose[f"hand.{side}"] = (0.1 * math.sin(leg_phase + 1.0), 0.0, 0.0)
    return pose


# ----------------------------------------------------------------------------------------------
# Building the scene in Blender


def clear_blender():
    for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.materials, bpy.data.lights,
                       bpy.data.cameras, bpy.data.armatures, bpy.data.actions):
        for block in list(collection):
            collection.remove(block)
    for image in list(bpy.data.images):
        if image.type == "IMAGE":  # not the render result, which Blender keeps
            bpy.data.images.remove(image)


def make_material(name, spec, coordinates="Object"):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    coords = nodes.new("ShaderNodeTexCoord")
    mapping = nodes.new("ShaderNodeMapping")
    mapping.inputs["Scale"].default_value = (spec["scale"],) * 3
    links.new(coords.outputs[coordinates], mapping.inputs["Vector"])
    kind = spec["texture"]
    if kind == "wave":
        tex = nodes.new("ShaderNodeTexWave")
        tex.inputs["Distortion"].default_value = 6.0
        tex.inputs["Detail"].default_value = 4.0
        factor = tex.outputs["Fac"]
    elif kind == "checker":
        tex = nodes.new("ShaderNodeTexChecker")
        tex.inputs["Color1"].default_value = (1, 1, 1, 1)
        tex.inputs["Color2"].default_value = (0, 0, 0, 1)
        factor = tex.outputs["Fac"]
    elif kind == "brick":
        tex = nodes.new("ShaderNodeTexBrick")
        factor = tex.outputs["Fac"]
    elif kind == "voronoi":
        tex = nodes.new("ShaderNodeTexVoronoi")
        factor = tex.outputs["Distance"]
    else:
        tex = nodes.new("ShaderNodeTexNoise")
        tex.inputs["Detail"].default_value = 6.0
        factor = tex.outputs["Fac"]
    links.new(mapping.outputs["Vector"], tex.inputs["Vector"])
    mix = nodes.new("ShaderNodeMixRGB")
    mix.inputs["Color1"].default_value = (*spec["colour"], 1.0)
    mix.inputs["Color2"].default_value = (*spec["colour2"], 1.0)
    links.new(factor, mix.inputs["Fac"])
    links.new(mix.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = spec["roughness"]
    bsdf.inputs["Metallic"].default_value = spec["metallic"]
    bump = nodes.new("ShaderNodeBump")
    bump.inputs["Strength"].default_value = spec["bump"]
    links.new(factor, bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return material


def add_box(bm, center, size):
    matrix = Matrix.Translation(center) @ Matrix.Diagonal((*size, 1.0))
    bmesh.ops.create_cube(bm, size=1.0, matrix=matrix)


def mesh_object(name, bm, material, location=(0, 0, 0), rotation_z=0.0, pass_index=0):
    mesh = bpy.data.meshes.new(name)
    bm.to_mesh(mesh)
    bm.free()
    obj = bpy.data.objects.new(name, mesh)
    obj.data.materials.append(material)
    obj.location = location
    obj.rotation_euler = (0.0, 0.0, rotation_z)
    obj.pass_index = pass_index
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build_room(room):
    size_x, size_y, height = room["size"]
    # A closed box seen from inside: floor, ceiling and four walls as separate textured objects.
    surfaces = [
        ("floor", (0, 0, -0.05), (size_x, size_y, 0.1), room["floor"]),
        ("ceiling", (0, 0, height + 0.05), (size_x, size_y, 0.1), room["ceiling"]),
        ("wall_back", (0, size_y / 2 + 0.05, height / 2), (size_x, 0.1, height), room["walls"][0]),
        ("wall_front", (0, -size_y / 2 - 0.05, height / 2), (size_x, 0.1, height), room["walls"][1]),
        ("wall_left", (-size_x / 2 - 0.05, 0, height / 2), (0.1, size_y, height), room["walls"][2]),
        ("wall_right", (size_x / 2 + 0.05, 0, height / 2), (0.1, size_y, height), room["walls"][3]),
    ]
    for name, center, size, spec in surfaces:
        bm = bmesh.new()
        add_box(bm, center, size)
        mesh_object(name, bm, make_material(name, spec))
    for piece in room["furniture"] + room["pictures"]:
        bm = bmesh.new()
        for b in piece.get("boxes", [{"center": (0, 0, 0), "size": piece.get("size")}]):
            add_box(bm, b["center"], b["size"])
        mesh_object(piece["name"], bm, make_material(piece["name"], piece["material"]),
                    piece["location"], piece["rotation_z"])
    for spec in room["lights"]:
        light = bpy.data.lights.new(spec["name"], spec["type"])
        light.energy = spec["power"]
        light.color = spec["colour"]
        if spec["type"] == "AREA":
            light.size = spec["size"]
        else:
            light.shadow_soft_size = spec["size"]
        obj = bpy.data.objects.new(spec["name"], light)
        obj.location = spec["location"]
        bpy.context.scene.collection.objects.link(obj)


# The skeleton of a figure one unit tall, facing +y (its right is +x): name, parent, head, tail.
def skeleton():
    bones = [
        ("hips", None, (0, 0, 0.53), (0, 0, 0.60)),
        ("spine", "hips", (0, 0, 0.60), (0, 0, 0.71)),
        ("chest", "spine", (0, 0, 0.71), (0, 0, 0.82)),
        ("neck", "chest", (0, 0, 0.82), (0, 0.005, 0.87)),
        ("head", "neck", (0, 0.005, 0.87), (0, 0.01, 1.0)),
    ]
    for side, s in (("right", 1.0), ("left", -1.0)):
        bones += [
            (f"upper_arm.{side}", "chest", (s * 0.115, 0, 0.81), (s * 0.13, 0, 0.64)),
            (f"forearm.{side}", f"upper_arm.{side}", (s * 0.13, 0, 0.64), (s * 0.135, 0.01, 0.48)),
            (f"hand.{side}", f"forearm.{side}", (s * 0.135, 0.01, 0.48), (s * 0.135, 0.015, 0.415)),
            (f"thigh.{side}", "hips", (s * 0.055, 0, 0.53), (s * 0.06, 0.005, 0.285)),
            (f"shin.{side}", f"thigh.{side}", (s * 0.06, 0.005, 0.285), (s * 0.06, -0.01, 0.05)),
            (f"foot.{side}", f"shin.{side}", (s * 0.06, -0.01, 0.05), (s * 0.065, 0.09, 0.015)),
        ]
    return bones


# Body parts: (bone, material, radius or None for an ellipsoid given by centre and radii).
def body_parts(build):
    parts = [
        ("hips", "trousers", {"centre": (0, 0, 0.55), "radii": (0.1 * build, 0.072 * build, 0.075)}),
        ("spine", "shirt", {"centre": (0, 0, 0.655), "radii": (0.092 * build, 0.066 * build, 0.08)}),
        ("chest", "shirt", {"centre": (0, 0, 0.76), "radii": (0.115 * build, 0.072 * build, 0.085)}),
        ("neck", "skin", {"radius": 0.03}),
        ("head", "skin", {"centre": (0, 0.008, 0.935), "radii": (0.058, 0.068, 0.074)}),
    ]
    for side in ("right", "left"):
        parts += [
            (f"upper_arm.{side}", "shirt", {"radius": 0.034 * build}),
            (f"forearm.{side}", "skin", {"radius": 0.028 * build}),
            (f"hand.{side}", "skin", {"radius": 0.022}),
            (f"thigh.{side}", "trousers", {"radius": 0.055 * build}),
            (f"shin.{side}", "trousers", {"radius": 0.041 * build}),
            (f"foot.{side}", "shoes", {"radius": 0.03}),
        ]
    return parts


def segment_distance(p, a, b):
    ab = b - a
    t = max(0.0, min(1.0, (p - a).dot(ab) / max(ab.length_squared, 1e-12)))
    return (p - (a + ab * t)).length


def build_figure(figure):
    scale = figure["height"]
    name = figure["name"]
    bones = skeleton()
    armature = bpy.data.armatures.new(name + "_armature")
    rig = bpy.data.objects.new(name + "_rig", armature)
    bpy.context.scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    for bone_name, parent, head, tail in bones:
        bone = armature.edit_bones.new(bone_name)
        bone.head = Vector(head) * scale
        bone.tail = Vector(tail) * scale
        # Bone Z forward, so +X rotation bends the tip forward (the foot, along y: Z down).
        along_y = abs((Vector(tail) - Vector(head)).normalized().y) > 0.7
        bone.align_roll(Vector((0, 0, -1)) if along_y else Vector((0, 1, 0)))
        if parent:
            bone.parent = armature.edit_bones[parent]
            bone.use_connect = (Vector(head) - Vector([b for b in bones if b[0] == parent][0][3])).length < 1e-9
    bpy.ops.object.mode_set(mode="OBJECT")

    segments = {b[0]: (Vector(b[2]) * scale, Vector(b[3]) * scale) for b in bones}
    parents = {b[0]: b[1] for b in bones}
    children = {b[0]: [c[0] for c in bones if c[1] == b[0]] for b in bones}
    slots = ["skin", "shirt", "trousers", "shoes"]
    bm = bmesh.new()
    # Which bone's part each vertex belongs to, kept in a layer: bmesh reuses the slots of the
    # vertices a sphere merges away, so creation order is not the final vertex order.
    part_layer = bm.verts.layers.int.new("part")
    bone_names = [b[0] for b in bones]
    for bone_name, material, shape in body_parts(figure["build"]):
        if "radius" in shape:
            a, b = segments[bone_name]
            r = shape["radius"] * scale
            direction = b - a
            rotation = direction.to_track_quat("Z", "Y").to_matrix().to_4x4()
            matrix = (Matrix.Translation((a + b) / 2) @ rotation
                      @ Matrix.Diagonal((r, r, direction.length / 2 + 0.6 * r, 1.0)))
        else:
            matrix = (Matrix.Translation(Vector(shape["centre"]) * scale)
                      @ Matrix.Diagonal((*(v * scale for v in shape["radii"]), 1.0)))
        result = bmesh.ops.create_uvsphere(bm, u_segments=16, v_segments=10, radius=1.0, matrix=matrix)
        for vertex in result["verts"]:
            vertex[part_layer] = bone_names.index(bone_name)
            for face in vertex.link_faces:
                face.material_index = slots.index(material)
                face.smooth = True
    mesh = bpy.data.meshes.new(name)
    bm.verts.index_update()
    positions = [v.co.copy() for v in bm.verts]
    vertex_bone = [bone_names[v[part_layer]] for v in bm.verts]
    bm.to_mesh(mesh)
    bm.free()
    body = bpy.data.objects.new(name, mesh)
    for slot in slots:
        body.data.materials.append(make_material(f"{name}_{slot}", figure["materials"][slot], "Generated"))
    body.pass_index = figure["pass_index"]
    body.parent = rig
    bpy.context.scene.collection.objects.link(body)
    # Skin weights: each vertex is shared between its part's bone and the bones next to it, by
    # inverse fourth power of the distance to each bone, so joints bend smoothly.
    groups = {b[0]: body.vertex_groups.new(name=b[0]) for b in bones}
    for index, (position, own) in enumerate(zip(positions, vertex_bone)):
        candidates = [own] + children[own] + ([parents[own]] if parents[own] else [])
        weights = [1.0 / (segment_distance(position, *segments[c]) ** 4 + 1e-10) for c in candidates]
        total = sum(weights)
        for candidate, weight in zip(candidates, weights):
            if weight / total > 0.02:
                groups[candidate].add([index], weight / total, "REPLACE")
    modifier = body.modifiers.new("skin", "ARMATURE")
    modifier.object = rig
    for pose_bone in rig.pose.bones:
        pose_bone.rotation_mode = "XYZ"
    return rig


def animate_figure(figure, rig, frames, fps):
    # One keyframe per frame, and one before and after so the vector pass sees the motion there.
    for frame in range(-1, frames + 1):
        t = frame / fps
        x, y, heading, bob = figure_root(figure, t)
        rig.location = (x, y, bob)
        rig.rotation_euler = (0.0, 0.0, heading - math.pi / 2)
        rig.keyframe_insert("location", frame=frame + 1)
        rig.keyframe_insert("rotation_euler", frame=frame + 1)
        for bone_name, rotation in figure_pose(figure, t).items():
            pose_bone = rig.pose.bones[bone_name]
            pose_bone.rotation_euler = rotation
            pose_bone.keyframe_insert("rotation_euler", frame=frame + 1)
    linear_keyframes(rig)


def linear_keyframes(obj):
    if obj.animation_data and obj.animation_data.action:
        for curve in obj.animation_data.action.fcurves:
            for point in curve.keyframe_points:
                point.interpolation = "LINEAR"


def look_at_matrix(position, target, roll):
    """Blender camera-to-world: the camera looks down its -Z axis, +Y up (world +Z up)."""
    position, target = Vector(position), Vector(target)
    forward = (target - position).normalized()
    right = forward.cross(Vector((0, 0, 1))).normalized()
    up = right.cross(forward)
    right, up = right * math.cos(roll) + up * math.sin(roll), up * math.cos(roll) - right * math.sin(roll)
    rotation = Matrix((right, up, -forward)).transposed()
    return Matrix.Translation(position) @ rotation.to_4x4()


def build_cameras(scene_spec):
    camera = scene_spec["camera"]
    room = scene_spec["room"]
    frames, fps = scene_spec["frames"], scene_spec["fps"]
    objects = {}
    for name, offset in (("left", -0.5), ("right", 0.5)):
        data = bpy.data.cameras.new(name)
        data.lens = camera["focal_length_mm"]
        data.sensor_width = camera["sensor_width_mm"]
        data.sensor_fit = "HORIZONTAL"
        data.clip_start = 0.05
        data.clip_end = 100.0
        obj = bpy.data.objects.new(name, data)
        obj.rotation_mode = "QUATERNION"
        bpy.context.scene.collection.objects.link(obj)
        previous = None
        for frame in range(-1, frames + 1):
            position, target, roll = rig_pose(camera, room, frame / fps)
            rig = look_at_matrix(position, target, roll)
            # The cameras sit at -b/2 and +b/2 along the rig's x (right) axis.
            matrix = rig @ Matrix.Translation((offset * camera["baseline"], 0.0, 0.0))
            location, rotation, _ = matrix.decompose()
            if previous is not None and rotation.dot(previous) < 0:
                rotation.negate()  # keep the quaternions continuous between keyframes
            previous = rotation
            obj.location = location
            obj.rotation_quaternion = rotation
            obj.keyframe_insert("location", frame=frame + 1)
            obj.keyframe_insert("rotation_quaternion", frame=frame + 1)
        linear_keyframes(obj)
        objects[name] = obj
    return objects


def intrinsics_of(camera_object, width, height):
    data = camera_object.data
    fx = data.lens / data.sensor_width * width  # sensor_fit HORIZONTAL, square pixels
    # Pixel centres at integer coordinates: the image centre is at (W/2 - 0.5, H/2 - 0.5).
    return {"fx": fx, "fy": fx, "cx": width / 2 - 0.5, "cy": height / 2 - 0.5}


def opencv_world_to_camera(camera_object):
    """Blender camera-to-world (x right, y up, z backward) -> OpenCV world-to-camera, row-major."""
    m = [[float(camera_object.matrix_world[r][c]) for c in range(4)] for r in range(3)]
    columns = [[m[r][c] for r in range(3)] for c in range(3)]
    # Orthonormalise in double precision (Blender stores float32 matrices).
    def normalise(v):
        n = math.sqrt(sum(x * x for x in v))
        return [x / n for x in v]

    def dot(a, b):
        return sum(x * y for x, y in zip(a, b))

    def cross(a, b):
        return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

    x = normalise(columns[0])
    y = normalise([columns[1][i] - dot(columns[1], x) * x[i] for i in range(3)])
    z = cross(x, y)
    # OpenCV axes: x right (Blender x), y down (-Blender y), z forward (-Blender z).
    cv_columns = [x, [-v for v in y], [-v for v in z]]
    centre = [m[r][3] for r in range(3)]
    # world-to-camera rotation = transpose of camera-to-world's; translation = -R^T c
    rows = cv_columns
    translation = [-dot(row, centre) for row in rows]
    return [rows[0][0], rows[0][1], rows[0][2], translation[0],
            rows[1][0], rows[1][1], rows[1][2], translation[1],
            rows[2][0], rows[2][1], rows[2][2], translation[2],
            0.0, 0.0, 0.0, 1.0]


# ----------------------------------------------------------------------------------------------
# Render settings and passes


def configure_render(scene, width, height, samples, cycles_seed, fps):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False  # Debian's Blender has no OpenImageDenoise
    scene.cycles.use_adaptive_sampling = True
    scene.cycles.seed = cycles_seed
    scene.cycles.use_animated_seed = True
    scene.cycles.max_bounces = 4
    scene.cycles.diffuse_bounces = 3
    scene.cycles.glossy_bounces = 2
    scene.cycles.transmission_bounces = 2
    scene.cycles.transparent_max_bounces = 4
    scene.cycles.caustics_reflective = False
    scene.cycles.caustics_refractive = False
    scene.render.resolution_x = width
    scene.render.resolution_y = height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.fps = max(1, int(round(fps)))
    scene.render.use_motion_blur = False  # the vector pass needs it off
    scene.render.use_persistent_data = True
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.color_depth = "8"
    scene.render.image_settings.compression = 15
    scene.view_settings.view_transform = "Filmic"
    scene.view_settings.look = "None"
    view_layer = scene.view_layers[0]
    view_layer.use_pass_z = True
    view_layer.use_pass_vector = True
    view_layer.use_pass_object_index = True
    world = bpy.data.worlds.new("world") if scene.world is None else scene.world
    world.use_nodes = False
    world.color = (0.02, 0.02, 0.02)
    scene.world = world


def configure_passes(scene, folder):
    """Compositor: the image to the render output; depth, vector and object index as float EXRs
    in `folder` (named data_NNNN.exr and index_NNNN.exr by Blender's frame number)."""
    scene.use_nodes = True
    tree = scene.node_tree
    tree.nodes.clear()
    layers = tree.nodes.new("CompositorNodeRLayers")
    composite = tree.nodes.new("CompositorNodeComposite")
    tree.links.new(layers.outputs["Image"], composite.inputs["Image"])
    output = tree.nodes.new("CompositorNodeOutputFile")
    output.base_path = folder
    output.format.file_format = "OPEN_EXR"
    output.format.color_depth = "32"
    output.format.color_mode = "RGBA"
    output.format.exr_codec = "ZIP"
    output.file_slots.clear()
    # The vector socket is split and recombined: linked straight into a file slot, its fourth
    # component (the next frame's y) is lost. data = (depth, next x, next y, 1).
    split = tree.nodes.new("CompositorNodeSepRGBA")
    tree.links.new(layers.outputs["Vector"], split.inputs[0])
    combine = tree.nodes.new("CompositorNodeCombRGBA")
    tree.links.new(layers.outputs["Depth"], combine.inputs[0])
    tree.links.new(split.outputs[2], combine.inputs[1])
    tree.links.new(split.outputs[3], combine.inputs[2])
    combine.inputs[3].default_value = 1.0
    output.file_slots.new("data_")
    tree.links.new(combine.outputs[0], output.inputs[-1])
    output.file_slots.new("index_")
    tree.links.new(layers.outputs["IndexOB"], output.inputs[-1])


def read_exr_rows(path, width, height):
    """The RGBA float pixels of an EXR as a list of rows, top row first (Blender stores bottom
    row first)."""
    image = bpy.data.images.load(path)
    try:
        image.colorspace_settings.name = "Non-Color"
        image.alpha_mode = "CHANNEL_PACKED"
        if tuple(image.size) != (width, height):
            raise RuntimeError(f"{path}: {tuple(image.size)} pixels, expected {(width, height)}")
        pixels = array.array("f", bytes(4 * 4 * width * height))
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    stride = 4 * width
    return [pixels[(height - 1 - y) * stride:(height - y) * stride] for y in range(height)]


# ----------------------------------------------------------------------------------------------
# Native file writers (no numpy in Debian's Blender)


def write_npy(path, rows, width, height):
    header = f"{{'descr': '<f4', 'fortran_order': False, 'shape': ({height}, {width}), }}"
    header += " " * (63 - (10 + len(header)) % 64) + "\n"
    with open(path, "wb") as f:
        f.write(b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1"))
        for row in rows:
            values = array.array("f", row)
            if sys.byteorder != "little":
                values.byteswap()
            f.write(values.tobytes())


def write_flo(path, rows_u, rows_v, width, height):
    with open(path, "wb") as f:
        f.write(struct.pack("<fii", 202021.25, width, height))
        for u, v in zip(rows_u, rows_v):
            interleaved = array.array("f", bytes(8 * width))
            interleaved[0::2] = u
            interleaved[1::2] = v
            if sys.byteorder != "little":
                interleaved.byteswap()
            f.write(interleaved.tobytes())


def write_mask_png(path, rows, width, height):
    raw = b"".join(b"\x00" + bytes(row) for row in rows)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(raw, 6)))
        f.write(chunk(b"IEND", b""))


def write_json_atomically(path, value):
    temporary = path + ".tmp"
    with open(temporary, "w") as f:
        json.dump(value, f, indent=1, sort_keys=True)
        f.write("\n")
    os.replace(temporary, path)


# ----------------------------------------------------------------------------------------------
# The probe: what the depth and vector passes hold, measured against known geometry


def probe_passes(folder):
    """Renders a plane 5 m in front of a camera, moved between two frames by a known amount, and
    returns (depth kind, forward-flow signs): "z" when the depth pass is z-depth, "ray" when it
    is the distance along the ray; (sx, sy) such that the forward flow in top-down pixels is
    (sx * next_x, sy * next_y) of the vector pass."""
    clear_blender()
    scene = bpy.context.scene
    width, height, distance, lens = 64, 48, 5.0, 20.0
    configure_render(scene, width, height, 1, 0, 24.0)
    scene.render.use_persistent_data = False
    camera_data = bpy.data.cameras.new("probe_camera")
    camera_data.lens, camera_data.sensor_width, camera_data.sensor_fit = lens, 36.0, "HORIZONTAL"
    camera = bpy.data.objects.new("probe_camera", camera_data)
    scene.collection.objects.link(camera)
    scene.camera = camera
    bm = bmesh.new()
    bmesh.ops.create_grid(bm, x_segments=1, y_segments=1, size=100.0)
    mesh = bpy.data.meshes.new("probe_plane")
    bm.to_mesh(mesh)
    bm.free()
    plane = bpy.data.objects.new("probe_plane", mesh)
    scene.collection.objects.link(plane)
    shift = (0.1, 0.2)  # metres the plane moves right and up between frames 1 and 2
    for frame, offset in ((0, (0, 0)), (1, (0, 0)), (2, shift)):
        plane.location = (offset[0], offset[1], -distance)
        plane.keyframe_insert("location", frame=frame)
    linear_keyframes(plane)
    configure_passes(scene, folder)
    scene.frame_set(1)
    bpy.ops.render.render()
    rows = read_exr_rows(os.path.join(folder, "data_0001.exr"), width, height)
    clear_blender()
    focal = lens / 36.0 * width
    x, y = 0, 0  # the top-left pixel, far from the axis
    u, v = x - (width / 2 - 0.5), y - (height / 2 - 0.5)
    measured = rows[y][4 * x]
    centre = rows[height // 2][4 * (width // 2)]
    ray = distance * math.sqrt(1 + (u / focal) ** 2 + (v / focal) ** 2)
    if abs(measured - distance) < 1e-3 * distance and abs(centre - distance) < 1e-2:
        depth_kind = "z"
    elif abs(measured - ray) < 1e-3 * ray:
        depth_kind = "ray"
    else:
        raise RuntimeError(f"depth probe: the pass holds {measured} at a corner, neither the z-depth "
                           f"{distance} nor the ray length {ray}; cannot convert it")
    # The plane moves right (+x) and up: in top-down pixels the flow is (+, -).
    expected = (focal * shift[0] / distance, -focal * shift[1] / distance)
    next_x, next_y = rows[height // 2][4 * (width // 2) + 1], rows[height // 2][4 * (width // 2) + 2]
    signs = []
    for got, want in ((next_x, expected[0]), (next_y, expected[1])):
        if abs(abs(got) - abs(want)) > 0.02 * abs(want):
            raise RuntimeError(f"vector probe: the pass moves {got} px where {want} px was expected")
        signs.append(1.0 if got * want > 0 else -1.0)
    return depth_kind, tuple(signs)


# ----------------------------------------------------------------------------------------------
# Rendering a sequence


def render_sequence(scene_spec, out_dir, temp_dir, depth_kind, flow_signs):
    clear_blender()
    scene = bpy.context.scene
    width, height, frames = scene_spec["width"], scene_spec["height"], scene_spec["frames"]
    configure_render(scene, width, height, scene_spec["samples"], scene_spec["cycles_seed"], scene_spec["fps"])
    configure_passes(scene, temp_dir)
    build_room(scene_spec["room"])
    for figure in scene_spec["figures"]:
        animate_figure(figure, build_figure(figure), frames, scene_spec["fps"])
    cameras = build_cameras(scene_spec)
    scene.frame_start, scene.frame_end = 1, frames

    ray_factor = None
    if depth_kind == "ray":
        k = intrinsics_of(cameras["left"], width, height)
        ray_factor = [[1.0 / math.sqrt(1 + ((x - k["cx"]) / k["fx"]) ** 2 + ((y - k["cy"]) / k["fy"]) ** 2)
                       for x in range(width)] for y in range(height)]

    metas = {}
    for name, camera in cameras.items():
        folder = os.path.join(out_dir, name)
        for sub in ("rgb", "gt", "dynamic", "flow"):
            os.makedirs(os.path.join(folder, sub), exist_ok=True)
        metas[name] = {
            "format": SEQUENCE_FORMAT,
            "width": width,
            "height": height,
            "intrinsics": intrinsics_of(camera, width, height),
            "frames": [],
        }
    for frame in range(frames):
        scene.frame_set(frame + 1)
        for name, camera in cameras.items():
            started = time.time()
            scene.camera = camera
            frame_name = f"{frame:06d}"
            folder = os.path.join(out_dir, name)
            scene.render.filepath = os.path.join(folder, "rgb", frame_name + ".png")
            bpy.ops.render.render(write_still=True)
            data = read_exr_rows(os.path.join(temp_dir, f"data_{frame + 1:04d}.exr"), width, height)
            index = read_exr_rows(os.path.join(temp_dir, f"index_{frame + 1:04d}.exr"), width, height)
            depth = [row[0::4] for row in data]
            if ray_factor is not None:
                depth = [array.array("f", (d * c for d, c in zip(row, factors)))
                         for row, factors in zip(depth, ray_factor)]
            write_npy(os.path.join(folder, "gt", frame_name + ".npy"), depth, width, height)
            mask = [[255 if v > 0.5 else 0 for v in row[0::4]] for row in index]
            write_mask_png(os.path.join(folder, "dynamic", frame_name + ".png"), mask, width, height)
            if frame + 1 < frames:
                sx, sy = flow_signs
                u = [array.array("f", (sx * v for v in row[1::4])) for row in data]
                v = [array.array("f", (sy * v for v in row[2::4])) for row in data]
                write_flo(os.path.join(folder, "flow", frame_name + ".flo"), u, v, width, height)
            metas[name]["frames"].append({"name": frame_name, "world_to_camera": opencv_world_to_camera(camera)})
            print(f"  frame {frame + 1}/{frames} {name}: {time.time() - started:.2f} s", flush=True)
    for name in cameras:
        write_json_atomically(os.path.join(out_dir, name, "sequence.json"), metas[name])


def sequence_complete(out_dir, scene_spec):
    path = os.path.join(out_dir, "scene.json")
    if not os.path.isfile(path):
        return False
    with open(path) as f:
        if json.load(f) != json.loads(json.dumps(scene_spec)):
            return False
    return all(os.path.isfile(os.path.join(out_dir, c, "sequence.json")) for c in CAMERAS)


def main():
    args = parse_args(script_args())
    os.makedirs(args.out, exist_ok=True)
    if args.describe_only:
        for index in range(args.first, args.first + args.sequences):
            out_dir = os.path.join(args.out, f"seq_{index:04d}")
            os.makedirs(out_dir, exist_ok=True)
            write_json_atomically(os.path.join(out_dir, "scene.json"), scene_description(args.seed, index, args))
            print(f"sequence {index}: {out_dir}/scene.json", flush=True)
        return
    temp_dir = os.path.join(os.path.abspath(args.out), ".render-tmp")
    os.makedirs(temp_dir, exist_ok=True)
    depth_kind, flow_signs = probe_passes(temp_dir)
    print(f"probe: the depth pass holds {'z-depth' if depth_kind == 'z' else 'the distance along the ray'}; "
          f"forward flow = ({flow_signs[0]:+.0f}, {flow_signs[1]:+.0f}) x the vector pass's next-frame "
          "motion (rows flipped to top-down)", flush=True)
    write_json_atomically(os.path.join(args.out, "probe.json"), {
        "blender": bpy.app.version_string,
        "depth_pass": "z-depth" if depth_kind == "z" else "ray distance",
        "forward_flow_signs": list(flow_signs),
    })
    total_started = time.time()
    for index in range(args.first, args.first + args.sequences):
        spec = scene_description(args.seed, index, args)
        out_dir = os.path.join(args.out, f"seq_{index:04d}")
        if sequence_complete(out_dir, spec):
            print(f"sequence {index}: complete in {out_dir}, skipped", flush=True)
            continue
        if os.path.isdir(out_dir):
            unknown = set(os.listdir(out_dir)) - {"scene.json", *CAMERAS}
            if unknown:
                raise SystemExit(f"error: {out_dir} holds files this script did not write ({sorted(unknown)}); "
                                 "remove them or choose another --out")
            for camera in CAMERAS:
                shutil.rmtree(os.path.join(out_dir, camera), ignore_errors=True)
        os.makedirs(out_dir, exist_ok=True)
        write_json_atomically(os.path.join(out_dir, "scene.json"), spec)
        print(f"sequence {index} ({index - args.first + 1}/{args.sequences}): {len(spec['figures'])} figures, "
              f"{len(spec['room']['furniture'])} furniture pieces -> {out_dir}", flush=True)
        started = time.time()
        render_sequence(spec, out_dir, temp_dir, depth_kind, flow_signs)
        per_frame = (time.time() - started) / (2 * args.frames)
        print(f"sequence {index}: {per_frame:.2f} s per camera frame", flush=True)
    shutil.rmtree(temp_dir, ignore_errors=True)
    print(f"done: {args.sequences} sequences in {time.time() - total_started:.1f} s", flush=True)


if __name__ == "__main__":
    try:
        main()
    except SystemExit as exit_:
        # Blender ignores the script's exit status; leave with it ourselves.
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
        if isinstance(exit_.code, str):
            print(exit_.code, file=sys.stderr)
        sys.stdout.flush()
        os._exit(code)
    except Exception:
        import traceback

        traceback.print_exc()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)
