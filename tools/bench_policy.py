#!/usr/bin/env python3
"""Benchmark: the ``singulate`` policy's decision time on the scenes of closed-loop episodes.

    python tools/bench_policy.py [--scenes a b ...] [--seed S] [--repeats R]
                                 [--against REV] [--json]

Each scene's episode is played once with the ``singulate`` policy (seeded; as ``gtsam-ip
simulate`` plays it), and every decision's inputs are kept: the scene estimate, the
episode's memory and the random generator's state. Then each decision is timed again, the
best of ``--repeats`` calls, by the policy of this checkout and, with ``--against REV``, by
the policy module (``gtsam_ip/interaction/policies.py``) of git revision REV, loaded beside
it and called on the same inputs in turn (so both see the machine alike; its memory is
rebuilt as REV's class from the same fields). Prints per decision the hypotheses, the push
candidates out and both times, then the median and mean and the ratio of the totals, and
whether the two decide the same (the grasp, every candidate's fields, floats to 1e-12).
Nothing is asserted; results belong in docs/benchmarks.md with this command.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from _against import REPO, best_of, module_at, print_summary, print_table, summarise  # noqa: E402

DEFAULT_SCENES = ("cluster_four", "cans_and_box", "three_objects", "plain_mug")


def _record(scene_name: str, seed: int) -> list[dict]:
    """Every decision's inputs in one seeded singulate episode of ``scene_name``."""
    from gtsam_ip.interaction.config import InteractionConfig
    from gtsam_ip.interaction.env import TabletopEnv
    from gtsam_ip.interaction.episode import EpisodeRunner
    from gtsam_ip.interaction.policies import SingulatePolicy
    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.sim.scene import load_scene

    calls: list[dict] = []

    class Recording(SingulatePolicy):
        def decide(self, scene, memory, rng):
            calls.append(
                dict(
                    scene=copy.deepcopy(scene),
                    memory=copy.deepcopy(memory),
                    rng=copy.deepcopy(rng),
                    name=scene_name,
                )
            )
            return super().decide(scene, memory, rng)

    cfg = InteractionConfig()
    with TabletopEnv(load_scene(SCENES_DIR / f"{scene_name}.yaml"), seed=seed) as env:
        EpisodeRunner(env, Recording(cfg), config=cfg, seed=seed).run(scene_name)
    return calls


def _as_module_memory(memory, module):
    """``memory`` rebuilt as ``module``'s Memory (the fields both know)."""
    if module is None:
        return memory
    names = {f.name for f in dataclasses.fields(module.Memory) if f.init}
    fields = {k: v for k, v in vars(memory).items() if k in names}
    return module.Memory(**fields)


def _time(policy, c: dict, repeats: int, module=None):
    # A decision changes its memory and generator: each call gets fresh copies.
    return best_of(
        repeats,
        policy.decide,
        lambda: (
            c["scene"],
            _as_module_memory(copy.deepcopy(c["memory"]), module),
            copy.deepcopy(c["rng"]),
        ),
    )


def _same_value(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and np.allclose(a, b, rtol=0, atol=1e-12)
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-12
    return a == b


def _same(a, b) -> bool:
    if (a.grasp, a.grasp_reason, len(a.pushes)) != (b.grasp, b.grasp_reason, len(b.pushes)):
        return False
    names = [f.name for f in dataclasses.fields(a.pushes[0])] if a.pushes else []
    return all(
        _same_value(getattr(x, n), getattr(y, n))
        for x, y in zip(a.pushes, b.pushes, strict=True)
        for n in names
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=list(DEFAULT_SCENES))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3, help="calls per decision; the best counts")
    ap.add_argument("--against", metavar="REV", help="also time the policy of this revision")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    sys.path.insert(0, str(REPO))
    from gtsam_ip.interaction import policies
    from gtsam_ip.interaction.config import InteractionConfig

    other = (
        module_at(args.against, "gtsam_ip/interaction/policies.py", "bench_policy")
        if args.against
        else None
    )
    calls = [c for s in args.scenes for c in _record(s, args.seed)]
    if not calls:
        print("bench_policy: the episodes made no decision", file=sys.stderr)
        return 1
    cfg = InteractionConfig()
    here = policies.SingulatePolicy(cfg)
    there = other.SingulatePolicy(cfg) if other else None
    rows = []
    for c in calls:
        row = {"scene": c["name"], "hypotheses": len(c["scene"].hypotheses)}
        # In turn, decision by decision: both codes see the machine alike.
        if there is not None:
            row["ms_against"], out_against = _time(there, c, args.repeats, other)
        row["ms"], out = _time(here, c, args.repeats)
        row["candidates"] = len(out.pushes)
        if there is not None:
            row["same"] = _same(out, out_against)
        rows.append(row)

    summary = summarise(rows, "decisions", args.against if there is not None else None)
    if args.json:
        print(json.dumps({"summary": summary, "rows": rows}))
        return 0
    columns = [("scene", "scene", 16), ("hypotheses", "hyps", 5), ("candidates", "cands", 6)]
    print_table(rows, columns, args.against if there is not None else None)
    print_summary(summary, "decisions", "decisions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
