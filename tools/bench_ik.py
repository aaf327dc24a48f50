#!/usr/bin/env python3
"""Benchmark: inverse kinematics, the pinocchio backend against TRAC-IK, on random reachable
tabletop targets.

    python tools/bench_ik.py [--robot fetch|panda|ur5|tiago] [--samples 1000] [--seed 0] [--json]

Targets: random joint configurations drawn uniformly within the chain's limits (continuous
joints on [-pi, pi]) whose tip lies in the robot's tabletop box (in front of the robot, above
the table; the box per robot is in ROBOTS below), and their forward kinematics. Each target is
solved from its own random seed configuration by both backends in one run, alternately first,
with the library defaults (IKConfig: tolerance 1e-5 m / 1e-5 rad, 5 ms budget; TRAC-IK with
its usual settings: 5 ms timeout, epsilon 1e-5, Speed). A solve counts when the backend
reports it solved: within the limits and the tolerances on Pinocchio's forward kinematics,
every coordinate of the errors within 1e-5 for pinocchio, their norms within sqrt(3) x 1e-5
for TRAC-IK (what its own per-coordinate test in its frame guarantees; gtsam_ip.robot.tracik).
Timing is the wall time of ``solve()`` as a caller sees it.

Prints success rate, median and p95 time per backend; ``--json`` prints one JSON object keyed
by backend (``pinocchio``, ``tracik``) with ``success_rate``, ``median_ms``, ``p95_ms`` (and
``solved``, ``samples``). Targets and seeds depend on ``--seed`` only; the pinocchio solver
draws its restarts from its own seeded pool, so its answers repeat too unless the machine is so
loaded that a hard target hits the time budget at a different attempt. Results belong in
docs/benchmarks.md with this command.

The other arms are example-robot-data's (site-packages/cmeel.prefix/share/example-robot-data).
"""

from __future__ import annotations

import argparse
import json
import os
import site
import sys
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


@dataclass(frozen=True)
class ArmSpec:
    urdf: str  # "fetch" for the project's model, else a path under example-robot-data/robots
    base: str
    tip: str
    # Tabletop box of the tip's position in the base frame: (x, y, z) ranges, metres.
    workspace: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    note: str


ROBOTS = {
    "fetch": ArmSpec(
        "fetch",
        "base_link",
        "gripper_link",
        ((0.4, 1.1), (-0.5, 0.5), (0.72, 1.3)),
        "torso + 7 arm joints; the scenes' table (0.72 m high, 0.5-1.1 m in front)",
    ),
    "panda": ArmSpec(
        "panda_description/urdf/panda.urdf",
        "panda_link0",
        "panda_hand",
        ((0.25, 0.8), (-0.5, 0.5), (0.0, 0.6)),
        "7 joints, mounted on the table (its base plane is the table top)",
    ),
    "ur5": ArmSpec(
        "ur_description/urdf/ur5_robot.urdf",
        "base_link",
        "tool0",
        ((0.25, 0.8), (-0.5, 0.5), (0.0, 0.6)),
        "6 joints (+-2 pi), mounted on the table",
    ),
    "tiago": ArmSpec(
        "tiago_description/robots/tiago.urdf",
        "base_footprint",
        "arm_tool_link",
        ((0.4, 1.1), (-0.5, 0.5), (0.72, 1.3)),
        "torso + 7 arm joints; a 0.72 m table in front",
    ),
}


def example_robot_data_dir() -> Path:
    """example-robot-data's robots folder (the wheel installs it under cmeel.prefix)."""
    for entry in [*site.getsitepackages(), *sys.path]:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    raise SystemExit("example-robot-data not found: pip install example-robot-data")


def sample_targets(chain, workspace, samples: int, seed: int):
    """``samples`` (T_base_tip, q_seed) pairs: tips of random configurations inside the box."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lo = np.array([r[0] for r in workspace])
    hi = np.array([r[1] for r in workspace])
    targets = []
    drawn = 0
    while len(targets) < samples:
        drawn += 1
        if drawn > 10000 * samples:
            raise SystemExit("the workspace box is (nearly) out of reach: no targets found")
        T = chain.T_base_tip(chain.random_configuration(rng))
        if np.all(T[:3, 3] >= lo) and np.all(T[:3, 3] <= hi):
            targets.append(T)
    return [(T, chain.random_configuration(rng)) for T in targets]


def run(robot_name: str, samples: int, seed: int) -> dict:
    import numpy as np

    from gtsam_ip.robot.config import IKConfig
    from gtsam_ip.robot.ik import make_ik
    from gtsam_ip.robot.model import FETCH_URDF, load_robot, make_chain

    spec = ROBOTS[robot_name]
    urdf = FETCH_URDF if spec.urdf == "fetch" else example_robot_data_dir() / spec.urdf
    chain = make_chain(load_robot(urdf), spec.base, spec.tip)
    cases = sample_targets(chain, spec.workspace, samples, seed)
    solvers = {name: make_ik(chain, IKConfig(backend=name)) for name in ("pinocchio", "tracik")}
    times: dict[str, list[float]] = {name: [] for name in solvers}
    solved: dict[str, int] = dict.fromkeys(solvers, 0)
    order = list(solvers)
    for i, (T, q_seed) in enumerate(cases):
        for name in order if i % 2 == 0 else order[::-1]:
            t0 = time.perf_counter()
            result = solvers[name].solve(T, q_seed)
            times[name].append(time.perf_counter() - t0)
            solved[name] += result.solved
    out = {}
    for name in solvers:
        ms = np.array(times[name]) * 1e3
        out[name] = {
            "success_rate": solved[name] / samples,
            "median_ms": float(np.median(ms)),
            "p95_ms": float(np.percentile(ms, 95)),
            "solved": solved[name],
            "samples": samples,
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--robot", default="fetch", choices=sorted(ROBOTS))
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print one JSON object keyed by backend")
    args = ap.parse_args()
    if args.samples < 1:
        ap.error("--samples must be at least 1")

    results = run(args.robot, args.samples, args.seed)
    if args.json:
        print(json.dumps(results))
        return
    spec = ROBOTS[args.robot]
    print(f"{args.robot}: {spec.base} -> {spec.tip}, {spec.note}")
    print(f"{args.samples} targets, seed {args.seed}")
    print(f"{'backend':<10} {'success':>8} {'median ms':>10} {'p95 ms':>8}")
    for name, r in results.items():
        rate, median, p95 = r["success_rate"] * 100, r["median_ms"], r["p95_ms"]
        print(f"{name:<10} {rate:7.1f}% {median:10.3f} {p95:8.3f}")


if __name__ == "__main__":
    main()
