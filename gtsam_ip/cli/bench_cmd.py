"""``gtsam-ip bench SCENE... --out DIR``: closed-loop episodes on Ray, one table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gtsam_ip.cli.common import check_output, one_line_errors, positive_int

HELP = """\
Benchmark the closed loop: one episode (gtsam-ip simulate) per scene, policy and seed, run
as Ray tasks on a local Ray (--workers processes, default one per core) or on a cluster
(--address). Each episode writes its folder (DIR/episodes/<scene>/<policy>/seed<k>, the
recording only with --keep-bags); a failed episode is reported with its error and the
others go on. SCENE is a scene file or a shipped scene's name; 'all' stands for every
shipped scene of 2 to 4 objects with a robot, a fixed camera and no room.

Outputs, written atomically when every episode is done (an interrupted benchmark leaves
no DIR):

  DIR/results.jsonl   one row per episode (objects discovered, pushes, grasps, decision
                      times, the end reason, or the error)
  DIR/table.md        per scene and policy, over the seeds, and per policy over every
  DIR/table.csv       scene: objects discovered (count and share; beside it, what the
                      first frame's segmentation alone discovers, the 'none' baseline),
                      purity of the discovered, pushes per object, grasps attempted and
                      succeeded, decision latency median and p95, wall time per
                      interaction; with 'random' and a policy of ours, the pushes
                      each needed for the same discovery (per scene and seed, until
                      the k-th object was discovered, k the fewer either found)
  DIR/bench.json      the table, that comparison and the run's settings
  DIR/discovery_curve.png
                      the share of the objects discovered against the pushes made
                      per object, one line per policy, the first frame's
                      segmentation alone dashed

The scenes and the configurations are checked before Ray starts: a scene the closed loop
cannot run (no 'robot:', a camera trajectory), a bad --config or --loop-config is one line
and exit 1, two different scene files of one name a usage error (exit 2). Exit status 1
also when any episode failed (DIR is written all the same, each error in results.jsonl),
0 when every episode ran.

Needs Ray, an optional extra: pip install 'gtsam-ip[bench]'."""


def add_parser(sub) -> None:
    from gtsam_ip.interaction.policies import POLICIES

    p = sub.add_parser(
        "bench",
        help="closed-loop episodes over scenes, policies and seeds (Ray)",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "scenes",
        nargs="+",
        metavar="SCENE",
        help="scene files or shipped scene names (all: every shipped 2-4 object scene with "
        "a robot and a fixed camera)",
    )
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--seeds", type=positive_int, default=5, metavar="K", help="seeds 0..K-1 (%(default)s)"
    )
    p.add_argument(
        "--policy",
        nargs="+",
        choices=tuple(POLICIES),
        default=list(POLICIES),
        metavar="NAME",
        help=f"policies ({', '.join(POLICIES)}; default: all)",
    )
    p.add_argument("--address", metavar="ADDR", help="a Ray cluster's address (default: local)")
    p.add_argument(
        "--workers", type=positive_int, metavar="N", help="local Ray processes (default: cores)"
    )
    p.add_argument(
        "--max-pushes", type=positive_int, metavar="N", help="push budget of each episode"
    )
    p.add_argument("--config", type=Path, metavar="FILE", help="perception configuration")
    p.add_argument("--loop-config", type=Path, metavar="FILE", help="closed-loop configuration")
    p.add_argument("--keep-bags", action="store_true", help="keep each episode's recording")
    p.add_argument("--overwrite", action="store_true", help="replace an existing DIR")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=one_line_errors(run))


def bench_scenes() -> list[str]:
    """Every shipped scene of 2 to 4 objects with a robot, a fixed camera and no room."""
    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.sim.scene import load_scene

    out = []
    for path in sorted(SCENES_DIR.glob("*.yaml")):
        scene = load_scene(path)
        if scene.robot is not None and scene.camera_trajectory is None:
            if 2 <= len(scene.objects) <= 4 and scene.room is None:
                out.append(path.stem)
    return out


def check_scenes(names: list[str]) -> list[str]:
    """The benchmark's scenes, ``all`` expanded, each loaded and checked for the closed loop
    (the Fetch, a fixed camera) before any episode runs, in order, a file named twice (by
    any of its names) once. UsageError for two different files of one name: their episodes
    would share a folder."""
    from gtsam_ip.cli.common import UsageError
    from gtsam_ip.interaction.env import closed_loop_scene
    from gtsam_ip.paths import SCENES_DIR, resolve_data_file
    from gtsam_ip.sim.scene import load_scene

    by_file: dict[Path, str] = {}
    by_stem: dict[str, str] = {}
    for name in names:
        for scene in bench_scenes() if name == "all" else [name]:
            path = resolve_data_file(scene, SCENES_DIR, (".yaml", ".yml"))
            key = path.resolve()
            if key in by_file:
                continue
            stem = Path(scene).stem
            if stem in by_stem:
                raise UsageError(
                    f"scenes {by_stem[stem]} and {scene} are different files of one name, "
                    f"{stem}: their episodes would share DIR/episodes/{stem} (rename one)"
                )
            closed_loop_scene(load_scene(path))  # a scene the closed loop cannot run: now
            by_file[key] = by_stem[stem] = scene
    return list(by_file.values())


def run(args: argparse.Namespace) -> int:
    from gtsam_ip.interaction.bench import (
        format_comparison,
        format_table,
        import_ray,
        run_bench,
    )
    from gtsam_ip.interaction.config import load_interaction_config
    from gtsam_ip.io.atomic import atomic_output
    from gtsam_ip.pipeline import load_config

    import_ray()  # before any work: say how to install it
    check_output(args.out, args.overwrite)
    # Every input checked before Ray starts: the episodes would each fail alike.
    scenes = check_scenes(args.scenes)
    load_config(args.config)
    load_interaction_config(args.loop_config, args.max_pushes)
    say = (lambda _line: None) if args.quiet else (lambda line: print(line, flush=True))
    with atomic_output(args.out, overwrite=args.overwrite) as tmp:
        tmp.mkdir()
        result = run_bench(
            scenes,
            list(dict.fromkeys(args.policy)),
            args.seeds,
            tmp,
            address=args.address,
            workers=args.workers,
            max_pushes=args.max_pushes,
            keep_bags=args.keep_bags,
            pipeline_config=args.config,
            loop_config=args.loop_config,
            progress=say,
        )
    print(format_table(result["table"]))
    for c in result["same_discovery"]:
        print(format_comparison(c))
    rows = result["rows"]
    failed = sum("error" in r for r in rows)
    unpacked = sum("unpack_error" in r for r in rows)
    print(
        f"{len(rows)} episodes in {result['wall_s']:.0f} s, {failed} failed; results in {args.out}"
    )
    if failed or unpacked:
        what = f"{failed} of {len(rows)} episodes failed" if failed else ""
        if unpacked:
            what += ("; " if what else "") + f"{unpacked} episode folders could not be written"
        print(f"gtsam-ip bench: error: {what} (see {args.out / 'results.jsonl'})", file=sys.stderr)
        return 1
    return 0
