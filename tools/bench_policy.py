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
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEFAULT_SCENES = ("cluster_four", "cans_and_box", "three_objects", "plain_mug")


def _module_at(rev: str):
    """The policy module as it was at git revision ``rev``."""
    src = subprocess.run(
        ["git", "-C", str(REPO), "show", f"{rev}:gtsam_ip/interaction/policies.py"],
        capture_output=True,
        text=True,
    )
    if src.returncode != 0:
        raise SystemExit(f"bench_policy: cannot read the policy at {rev}: {src.stderr.strip()}")
    path = Path(tempfile.mkdtemp(prefix="bench_policy_")) / "policies_at_rev.py"
    path.write_text(src.stdout)
    spec = importlib.util.spec_from_file_location("policies_at_rev", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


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
    best, out = float("inf"), None
    for _ in range(repeats):
        scene, rng = c["scene"], copy.deepcopy(c["rng"])
        memory = _as_module_memory(copy.deepcopy(c["memory"]), module)
        t = time.perf_counter()
        out = policy.decide(scene, memory, rng)
        best = min(best, time.perf_counter() - t)
    return best * 1e3, out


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

    other = _module_at(args.against) if args.against else None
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

    ms = np.array([r["ms"] for r in rows])
    summary = {
        "decisions": len(rows),
        "median_ms": round(float(np.median(ms)), 1),
        "mean_ms": round(float(ms.mean()), 1),
    }
    if there is not None:
        ms_a = np.array([r["ms_against"] for r in rows])
        summary.update(
            against=args.against,
            median_ms_against=round(float(np.median(ms_a)), 1),
            mean_ms_against=round(float(ms_a.mean()), 1),
            ratio=round(float(ms.sum() / ms_a.sum()), 3),
            same_decisions=sum(r["same"] for r in rows),
        )
    if args.json:
        print(json.dumps({"summary": summary, "rows": rows}))
        return 0
    head = f"{'scene':<16} {'hyps':>5} {'cands':>6} {'ms':>8}"
    if there is not None:
        head += f" {'ms ' + args.against[:10]:>14} {'same':>5}"
    print(head)
    for r in rows:
        line = f"{r['scene']:<16} {r['hypotheses']:>5} {r['candidates']:>6} {r['ms']:>8.1f}"
        if there is not None:
            line += f" {r['ms_against']:>14.1f} {str(r['same']):>5}"
        print(line)
    print(
        f"{summary['decisions']} decisions: median {summary['median_ms']} ms, "
        f"mean {summary['mean_ms']} ms"
    )
    if there is not None:
        print(
            f"at {args.against}: median {summary['median_ms_against']} ms, mean "
            f"{summary['mean_ms_against']} ms; ratio of the totals (this / {args.against}) "
            f"{summary['ratio']}; the same decisions in {summary['same_decisions']} of "
            f"{summary['decisions']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
