#!/usr/bin/env python3
"""Benchmark: planning a push of the Fetch's arm on random tabletop layouts.

    python tools/bench_push.py [--layouts 300] [--seed 0] [--objects 2-5] [--json]

Each layout is the shipped scenes' table (0.6 x 1.0 m top, 0.72 m high, its near edge 0.5 m
in front of base_link) with 2 to 5 boxes (sides 4-16 cm, heights 6-22 cm, random yaw) placed
at random without overlapping, within the arm's tabletop band (0.55-0.85 m in front of the
base, +-0.3 m to the sides), some of them touching. A random one is the target; the other
centroids and the table's edge make the potential field, the angle is sampled around its
direction with sigma 0.4 rad, and ``PushPlanner.plan_potential`` plans the whole push: the
potential field, IK for the pre-push pose, the descent, the push line and the retract
(waypoints every centimetre), collision checks of every configuration against the robot
itself, the table and the boxes, the joint moves out of and back into the tuck pose, and
their time parameterisation. The time is the wall time of that call (the planner itself is
built once, as the simulator and the closed loop do); a refused push counts too (refusals
cost the most: every orientation candidate is tried).

Prints the median and p95 planning time, the share of plans found and the refusal reasons;
``--json`` prints one JSON object (``median_ms``, ``p95_ms``, ``mean_ms``, ``planned``,
``layouts``, ``reasons``, ``median_ms_planned``, ``median_ms_refused``). Layouts depend on
``--seed`` only. Target (issue 7): a median of at most 50 ms on the project's 2-core machine.
Results belong in docs/benchmarks.md with this command.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections import Counter

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

#: The shipped scenes' robot and table, in base_link: the table top's centre 0.8 m ahead.
TABLE_CENTRE_BASE = (0.8, 0.0, 0.72)
TABLE_SIZE = (0.6, 1.0)
TABLE_HEIGHT = 0.72
TORSO_LIFT = 0.35
HEAD_TILT = 0.75
#: Where the boxes go (base frame x and y ranges, m): what the arm reaches on that table.
BAND_X = (0.55, 0.85)
BAND_Y = (-0.3, 0.3)


def random_layout(rng: np.random.Generator, n_objects: int):
    """Boxes (T_base_box, size) that do not overlap (their footprints' circumscribed circles
    may touch: half of the boxes are placed against an earlier one)."""
    boxes = []
    tries = 0
    while len(boxes) < n_objects and tries < 1000:
        tries += 1
        size = np.array([rng.uniform(0.04, 0.16), rng.uniform(0.04, 0.16), rng.uniform(0.06, 0.22)])
        radius = 0.5 * math.hypot(size[0], size[1])
        yaw = rng.uniform(-math.pi, math.pi)
        if boxes and rng.random() < 0.5:  # against an earlier box
            other_xy, other_r = boxes[rng.integers(len(boxes))][2:]
            a = rng.uniform(-math.pi, math.pi)
            xy = other_xy + (other_r + radius + 0.002) * np.array([math.cos(a), math.sin(a)])
        else:
            xy = np.array([rng.uniform(*BAND_X), rng.uniform(*BAND_Y)])
        if not (BAND_X[0] - 0.05 <= xy[0] <= BAND_X[1] + 0.05 and abs(xy[1]) <= 0.4):
            continue
        if any(np.linalg.norm(xy - b[2]) < radius + b[3] for b in boxes):
            continue
        T = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = [xy[0], xy[1], TABLE_CENTRE_BASE[2] + size[2] / 2]
        boxes.append((T, size, xy, radius))
    return [(T, size) for T, size, _, _ in boxes]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--layouts", type=int, default=300, help="random layouts (%(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the layouts (%(default)s)")
    ap.add_argument("--objects", default="2-5", help="boxes per layout, N or MIN-MAX (%(default)s)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    lo, _, hi = args.objects.partition("-")
    n_min, n_max = int(lo), int(hi or lo)
    if args.layouts < 1 or not 1 <= n_min <= n_max:
        ap.error("--layouts must be positive and --objects a range of at least 1")

    from gtsam_ip.robot.model import fetch_tuck, load_fetch
    from gtsam_ip.robot.push import Obstacle, PushPlanner, SupportRect

    robot = load_fetch()
    q_rest = fetch_tuck(
        robot, robot.configuration({"torso_lift_joint": TORSO_LIFT, "head_tilt_joint": HEAD_TILT})
    )
    planner = PushPlanner(q_rest, robot)
    T_top = np.eye(4)
    T_top[:3, 3] = TABLE_CENTRE_BASE
    support = SupportRect(T_top, TABLE_SIZE, TABLE_HEIGHT)
    layout_rng = np.random.default_rng(args.seed)
    angle_rng = np.random.default_rng([args.seed, 1])
    times, reasons, planned = [], Counter(), []
    for _ in range(args.layouts):
        boxes = random_layout(layout_rng, int(layout_rng.integers(n_min, n_max + 1)))
        obstacles = [Obstacle.box(f"box{i}", T, size) for i, (T, size) in enumerate(boxes)]
        k = int(layout_rng.integers(len(obstacles)))
        target = obstacles[k]
        others = np.array([o.centroid for o in obstacles if o.name != target.name])
        t0 = time.perf_counter()
        plan = planner.plan_potential(
            target.centroid,
            others.reshape(-1, 3),
            support,
            angle_rng,
            obstacles,
            target_name=target.name,
        )
        times.append(time.perf_counter() - t0)
        planned.append(plan.ok)
        reasons[plan.reason or ("planned, shortened" if plan.shortened else "planned")] += 1
    ms = np.array(times) * 1e3
    ok = np.array(planned)
    result = {
        "layouts": args.layouts,
        "planned": int(ok.sum()),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "mean_ms": float(ms.mean()),
        "median_ms_planned": float(np.median(ms[ok])) if ok.any() else None,
        "median_ms_refused": float(np.median(ms[~ok])) if (~ok).any() else None,
        "reasons": dict(sorted(reasons.items())),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"push planning on {args.layouts} random layouts ({args.objects} boxes, seed {args.seed})"
    )
    print(
        f"  median {result['median_ms']:.1f} ms, p95 {result['p95_ms']:.1f} ms, "
        f"mean {result['mean_ms']:.1f} ms"
    )
    print(f"  planned {result['planned']} of {args.layouts} ({ok.mean():.1%})")
    if result["median_ms_planned"] is not None:
        print(f"  median when planned {result['median_ms_planned']:.1f} ms")
    if result["median_ms_refused"] is not None:
        print(f"  median when refused {result['median_ms_refused']:.1f} ms")
    for reason, count in result["reasons"].items():
        print(f"  {reason}: {count}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
