"""``gtsam-ip record SCENE --out PATH``: record a simulated tabletop sequence."""

from __future__ import annotations

import argparse
from pathlib import Path

from gtsam_ip.cli.common import add_write_options, check_output, progress, write_options

HELP = """\
Record a scene of the pybullet tabletop (headless) as an RGB-D sequence with ground
truth: camera pose, object poses and an instance mask per frame, and the scene
document (scene, seed, renderer, noise model, objects with their meshes).

SCENE is a scene file (YAML, see docs/scenes.md) or the name of a shipped scene in
datasets/scenes/ (one_object, two_objects, three_objects, four_objects,
moving_camera, textureless_box, pybullet_meshes, row_of_four, cluster_four,
cans_and_box, mixed_cluster_three).

A push scene renders the initial frame and one frame when the scene is at rest after
each push (pusher out of view); --during-pushes adds frames during the pushes. A
moving-camera scene renders its camera trajectory. --frames N caps a push scene at N
frames and runs a trajectory back and forth to exactly N frames.

The same scene, seed and renderer give the same frames, bit for bit. The EGL renderer
is used where it loads, else TinyRenderer (about half a pixel apart); the one used is
recorded in the scene document."""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "record",
        help="record a simulated scene to a sequence",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scene", metavar="SCENE", help="scene YAML file or shipped scene name")
    p.add_argument("--out", type=Path, required=True, metavar="PATH", help="output sequence")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (%(default)s)")
    p.add_argument("--frames", type=int, metavar="N", help="number of frames (see above)")
    p.add_argument(
        "--renderer",
        choices=("auto", "egl", "tiny"),
        default="auto",
        help="pybullet renderer: EGL (fast, CPU via Mesa) or TinyRenderer (%(default)s)",
    )
    p.add_argument("--no-noise", action="store_true", help="switch the sensor noise model off")
    p.add_argument(
        "--during-pushes", action="store_true", help="also render frames during the pushes"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_write_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gtsam_ip.cli.info_cmd import format_info, sequence_info
    from gtsam_ip.errors import InputError
    from gtsam_ip.io.registry import detect_write_format, open_sequence, write_sequence
    from gtsam_ip.paths import SCENES_DIR, resolve_data_file
    from gtsam_ip.sim.noise import NoiseConfig
    from gtsam_ip.sim.recorder import Recorder
    from gtsam_ip.sim.scene import load_scene

    if args.frames is not None and args.frames < 1:
        raise InputError(None, f"--frames must be at least 1, got {args.frames}")
    check_output(args.out, args.overwrite)
    fmt = args.format or detect_write_format(args.out)
    scene = load_scene(resolve_data_file(args.scene, SCENES_DIR, (".yaml", ".yml")))
    noise = NoiseConfig(enabled=not args.no_noise)
    with Recorder(
        scene,
        seed=args.seed,
        renderer=args.renderer,
        noise=noise,
        render_during_pushes=True if args.during_pushes else None,
        max_frames=args.frames,
    ) as rec:
        frames = progress(rec.frames(), rec.num_frames, f"record {scene.name}", args.quiet)
        n = write_sequence(args.out, frames, rec.ground_truth(), fmt, write_options(args))
        renderer = rec.renderer
    print(f"recorded {n} frames of scene '{scene.name}' with the {renderer} renderer")
    with open_sequence(args.out, fmt) as source:
        print(format_info(sequence_info(source, sample=0, quiet=True)))
    return 0
