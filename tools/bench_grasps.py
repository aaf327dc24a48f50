#!/usr/bin/env python3
"""Benchmark: the antipodal grasp proposals' time on the models of closed-loop episodes.

    python tools/bench_grasps.py [--scenes a b ...] [--seed S] [--repeats R]
                                 [--against REV] [--json]

Each scene's episode is played once with the ``singulate`` policy (seeded; pushes and grasps
as ``gtsam-ip simulate`` makes them), and every grasp proposal the loop asks for is kept: the
map's model (mirror-completed, as the loop proposes on it), the support, the gripper, the
other maps' clouds and the arm's-side test. Then each proposal is timed again, the best of
``--repeats`` calls, by the detector of this checkout and, with ``--against REV``, by the
detector module (``gtsam_ip/grasping/antipodal.py``) of git revision REV, loaded beside it
and called on the same inputs in turn (so both see the machine alike). Prints per proposal
the points in, the candidates out and both times, then the median and mean and the ratio of
the totals, and whether the two give the same candidates (poses and scores to 1e-12).
Nothing is asserted; results belong in docs/benchmarks.md with this command.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _against import REPO, best_of, module_at, print_summary, print_table, summarise  # noqa: E402

DEFAULT_SCENES = ("cans_and_box", "three_objects", "plain_mug")


def _record(scene_name: str, seed: int) -> list[dict]:
    """Every grasp proposal's inputs in one seeded singulate episode of ``scene_name``."""
    from gtsam_ip.grasping.antipodal import AntipodalGrasps
    from gtsam_ip.grasping.base import GraspDetector
    from gtsam_ip.interaction.config import InteractionConfig
    from gtsam_ip.interaction.env import TabletopEnv
    from gtsam_ip.interaction.episode import EpisodeRunner
    from gtsam_ip.interaction.policies import make_policy
    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.sim.scene import load_scene

    calls: list[dict] = []

    class Recording(GraspDetector):
        name = "recording"

        def __init__(self):
            self.inner = AntipodalGrasps()

        def propose(self, points, support, gripper, obstacle_points=None, seed=0, accept=None):
            calls.append(
                dict(
                    points=np.array(points),
                    support=support,
                    gripper=gripper,
                    obstacles=None if obstacle_points is None else np.array(obstacle_points),
                    seed=seed,
                    accept=accept,
                )
            )
            return self.inner.propose(points, support, gripper, obstacle_points, seed, accept)

    cfg = InteractionConfig()
    with TabletopEnv(load_scene(SCENES_DIR / f"{scene_name}.yaml"), seed=seed) as env:
        runner = EpisodeRunner(
            env, make_policy("singulate", cfg), config=cfg, detector=Recording(), seed=seed
        )
        runner.run(scene_name)
    for c in calls:
        c["scene"] = scene_name
    return calls


def _time(detector, c: dict, repeats: int):
    return best_of(
        repeats,
        lambda: detector.propose(
            c["points"], c["support"], c["gripper"], c["obstacles"], c["seed"], c["accept"]
        ),
    )


def _same(a, b) -> bool:
    return len(a) == len(b) and all(
        np.allclose(x.T_base_hand, y.T_base_hand, rtol=0, atol=1e-12)
        and abs(x.score - y.score) <= 1e-12
        for x, y in zip(a, b, strict=True)
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3, help="calls per proposal; the best counts")
    ap.add_argument("--against", metavar="REV", help="also time the detector of this revision")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    sys.path.insert(0, str(REPO))
    from gtsam_ip.grasping import antipodal

    other = (
        module_at(args.against, "gtsam_ip/grasping/antipodal.py", "bench_grasps")
        if args.against
        else None
    )
    calls = [c for s in args.scenes for c in _record(s, args.seed)]
    if not calls:
        print("bench_grasps: the episodes asked for no grasp proposal", file=sys.stderr)
        return 1
    here = antipodal.AntipodalGrasps()
    there = other.AntipodalGrasps() if other else None
    rows = []
    for c in calls:
        row = {"scene": c["scene"], "points": len(c["points"])}
        # In turn, proposal by proposal: both codes see the machine alike.
        if there is not None:
            row["ms_against"], out_against = _time(there, c, args.repeats)
        row["ms"], out = _time(here, c, args.repeats)
        row["candidates"] = len(out)
        if there is not None:
            row["same"] = _same(out, out_against)
        rows.append(row)

    summary = summarise(rows, "proposals", args.against if there is not None else None)
    if args.json:
        print(json.dumps({"summary": summary, "rows": rows}))
        return 0
    columns = [("scene", "scene", 16), ("points", "points", 7), ("candidates", "cands", 6)]
    print_table(rows, columns, args.against if there is not None else None)
    print_summary(summary, "proposals", "candidates")
    return 0


if __name__ == "__main__":
    sys.exit(main())
