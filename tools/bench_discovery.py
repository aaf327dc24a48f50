#!/usr/bin/env python3
"""Benchmark: object discovery on every shipped multi-object push scene.

    python tools/bench_discovery.py [--scenes a b ...] [--config my.yaml] [--keep DIR]
                                    [--json]

For each scene (default: every shipped push scene with two or more objects): record it
(`gtsam-ip record`), run the maps (`gtsam-ip run`), score them (`gtsam-ip evaluate`) and
print one row: objects discovered, of those the pushes moved apart how many were discovered,
the mean purity, tracking errors (over keyframe pairs, and the median over consecutive
frames), and model errors of the discovered objects, false splits,
contaminated maps, and the no-interaction baseline. The last line totals the scenes and
gives the share of moved-apart objects discovered. Nothing is asserted; results belong in
docs/benchmarks.md with this command. ``--keep`` keeps the recordings and outputs (and
reuses recordings found there).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def push_scenes() -> list[str]:
    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.sim.scene import load_scene

    out = []
    for path in sorted(SCENES_DIR.glob("*.yaml")):
        scene = load_scene(path)
        if scene.camera_trajectory is None and scene.pushes and len(scene.objects) >= 2:
            out.append(path.stem)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scenes", nargs="+", help="scene names (default: every push scene)")
    ap.add_argument("--config", type=Path, help="configuration for gtsam-ip run")
    ap.add_argument("--keep", type=Path, help="keep recordings and outputs in this folder")
    ap.add_argument("--json", action="store_true", help="print one JSON document instead")
    args = ap.parse_args()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cli = [sys.executable, "-m", "gtsam_ip.cli"]
    scenes = args.scenes or push_scenes()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        for name in scenes:
            seq, out, ev = work / f"{name}.mcap", work / f"run_{name}", work / f"eval_{name}"
            if not seq.exists():
                _call([*cli, "record", name, "--out", str(seq), "-q"], env)
            run = [*cli, "run", str(seq), "--out", str(out), "--overwrite", "-q"]
            if args.config:
                run += ["--config", str(args.config)]
            _call(run, env)
            _call([*cli, "evaluate", str(out), str(seq), "--out", str(ev), "--overwrite"], env)
            metrics = json.loads((ev / "metrics.json").read_text())
            summary = json.loads((out / "summary.json").read_text())
            rows[name] = _row(metrics, summary)
            if not args.json:
                print(_format(name, rows[name]), flush=True)
    total = _total(rows)
    if args.json:
        print(json.dumps({"scenes": rows, "total": total}, indent=2))
    else:
        print(_format("all scenes", total))
        print(
            f"moved-apart objects discovered: {total['apart_discovered']}/{total['apart']} "
            f"= {100 * total['apart_discovered'] / max(total['apart'], 1):.0f}%"
        )
    return 0


HEADER = (
    f"{'scene':<22} {'found':>7} {'apart':>7} {'purity':>6} {'track mm':>8} {'deg':>5} "
    f"{'frame mm':>8} {'deg':>6} {'acc mm':>6} {'compl':>5} {'false':>5} {'contam':>6} "
    f"{'base':>6} {'ms/fr':>6}"
)


def _call(cmd: list[str], env: dict) -> None:
    done = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    if done.returncode:
        raise SystemExit(f"{' '.join(cmd[3:])} failed: {done.stderr.decode().strip()}")


def _row(m: dict, summary: dict) -> dict:
    found = [o for o in m["objects"] if o["discovered"]]

    def mean(key):
        vals = [o.get(key) for o in found if o.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "objects": m["objects_total"],
        "discovered": m["objects_discovered"],
        "apart": m["objects_moved_apart"],
        "apart_discovered": m["objects_moved_apart_discovered"],
        "purity": mean("purity"),
        "tracking_mm": mean("tracking_error_mm"),
        "tracking_deg": mean("tracking_error_deg"),
        "frame_mm": mean("frame_tracking_median_mm"),
        "frame_deg": mean("frame_tracking_median_deg"),
        "accuracy_mm": mean("model_accuracy_mm"),
        "completeness": mean("completeness"),
        "false_splits": m["false_splits"],
        "contaminated": m["maps_contaminated"],
        "baseline": m["baseline_objects_discovered"],
        "ms_per_frame": summary["timing_ms"].get("total"),
        "worst_tracking_mm": max((o["tracking_error_mm"] or 0 for o in found), default=None),
        "worst_tracking_deg": max((o["tracking_error_deg"] or 0 for o in found), default=None),
        "worst_purity": min((o["purity"] for o in found), default=None),
        "worst_accuracy_mm": max((o["model_accuracy_mm"] or 0 for o in found), default=None),
    }


def _total(rows: dict) -> dict:
    out = {
        k: sum(r[k] for r in rows.values())
        for k in (
            "objects",
            "discovered",
            "apart",
            "apart_discovered",
            "false_splits",
            "contaminated",
            "baseline",
        )
    }
    for k in (
        "purity",
        "tracking_mm",
        "tracking_deg",
        "frame_mm",
        "frame_deg",
        "accuracy_mm",
        "completeness",
    ):
        vals = [r[k] for r in rows.values() if r[k] is not None]
        out[k] = float(np.mean(vals)) if vals else None
    out["ms_per_frame"] = float(np.median([r["ms_per_frame"] for r in rows.values()]))
    for k, f in (
        ("worst_tracking_mm", max),
        ("worst_tracking_deg", max),
        ("worst_purity", min),
        ("worst_accuracy_mm", max),
    ):
        vals = [r[k] for r in rows.values() if r[k] is not None]
        out[k] = f(vals) if vals else None
    return out


def _f(v, spec):
    return "-" if v is None else format(v, spec)


def _format(name: str, r: dict) -> str:
    if name != "all scenes" and not getattr(_format, "_header", False):
        print(HEADER)
        _format._header = True
    return (
        f"{name:<22} {r['discovered']:>3}/{r['objects']:<3} {r['apart_discovered']:>3}/"
        f"{r['apart']:<3} {_f(r['purity'], '6.3f')} {_f(r['tracking_mm'], '8.2f')} "
        f"{_f(r['tracking_deg'], '5.2f')} {_f(r['frame_mm'], '8.3f')} "
        f"{_f(r['frame_deg'], '6.3f')} {_f(r['accuracy_mm'], '6.2f')} "
        f"{_f(r['completeness'], '5.2f')} {r['false_splits']:>5} {r['contaminated']:>6} "
        f"{r['baseline']:>6} {_f(r['ms_per_frame'], '6.0f')}"
    )


if __name__ == "__main__":
    sys.exit(main())
