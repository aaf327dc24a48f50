#!/usr/bin/env python3
"""Benchmark: a long run, and whether its memory and cost per frame stay flat.

    python tools/bench_long.py N [--scene moving_camera] [--json]

Renders N frames of a moving-camera scene (its trajectory run back and forth, so the
bounded scene is seen again and again) straight into the pipeline, without writing a
sequence, and prints frames/s, the peak resident memory, and per quarter of the run the
median time per frame, the median time of the frames that made a keyframe, the keyframes and
point landmarks at the quarter's end and the resident memory there; then the accuracy
against the ground truth. Rendering is not counted in the pipeline's times. Nothing is
asserted; results belong in docs/benchmarks.md with this command.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _Stream:
    """A recorder's frames as the indexable source run_sequence reads in order."""

    def __init__(self, recorder):
        self._it = iter(recorder.frames())
        self._n = recorder.num_frames
        self._next = 0
        self.render_s = 0.0

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int):
        if i != self._next:
            raise IndexError("frames are read in order")
        t = time.perf_counter()
        frame = next(self._it)
        self.render_s += time.perf_counter() - t
        self._next += 1
        return frame


def main() -> int:
    import numpy as np

    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.pipeline import run_sequence
    from gtsam_ip.sim.recorder import Recorder

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("frames", type=int)
    ap.add_argument("--scene", default="moving_camera")
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    args = ap.parse_args()

    rows = []
    t_start = time.perf_counter()
    with Recorder(SCENES_DIR / f"{args.scene}.yaml", max_frames=args.frames) as rec:
        stream = _Stream(rec)
        state = {"maps": None}

        def on_frame(report):
            rows.append(
                {
                    "ms": report.timing_ms.get("total", np.nan),
                    "keyframe": report.keyframe,
                    "rss_mb": rss_mb(),
                }
            )

        result = run_sequence(stream, on_frame=on_frame)
        state["maps"] = result.final_maps
    wall = time.perf_counter() - t_start - stream.render_s
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    pipe_s = sum(r["ms"] for r in rows) / 1e3
    q = max(len(rows) // 4, 1)
    quarters = []
    for k in range(4):
        part = rows[k * q : (k + 1) * q] if k < 3 else rows[3 * q :]
        if not part:
            continue
        kf = [r["ms"] for r in part if r["keyframe"]]
        quarters.append(
            {
                "quarter": k + 1,
                "frames": len(part),
                "median_ms": float(np.median([r["ms"] for r in part])),
                "frames_per_s": len(part) / (sum(r["ms"] for r in part) / 1e3),
                "keyframe_median_ms": float(np.median(kf)) if kf else None,
                "keyframes_added": len(kf),
                "rss_mb_end": part[-1]["rss_mb"],
            }
        )
    ev = result.evaluation()
    rpe = ev[0].summary()["rpe_consecutive"] if ev else {}
    static = [m for m in result.final_maps if m.static]
    doc = {
        "frames": len(rows),
        "pipeline_s": pipe_s,
        "wall_s_without_rendering": wall,
        "frames_per_s": len(rows) / pipe_s,
        "peak_rss_mb": peak,
        "keyframes": len(static[0].keyframes) if static else 0,
        "point_landmarks": static[0].num_point_landmarks if static else 0,
        "maps": len(result.final_maps),
        "quarters": quarters,
        "rpe_trans_median_mm": rpe.get("trans_median_mm"),
        "rpe_rot_median_deg": rpe.get("rot_median_deg"),
    }
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(
        f"{args.scene}, {doc['frames']} frames: {doc['frames_per_s']:.2f} frames/s in the "
        f"pipeline ({pipe_s:.0f} s), peak RSS {peak:.0f} MB; {doc['maps']} map(s), "
        f"{doc['keyframes']} keyframes, {doc['point_landmarks']} point landmarks"
    )
    print(
        f"{'quarter':>7} {'frames/s':>8} {'ms/frame':>8} {'ms/keyframe':>11} {'keyframes':>9} "
        f"{'RSS MB':>7}"
    )
    for r in quarters:
        kfm = "-" if r["keyframe_median_ms"] is None else f"{r['keyframe_median_ms']:.0f}"
        print(
            f"{r['quarter']:>7} {r['frames_per_s']:8.2f} {r['median_ms']:8.1f} {kfm:>11} "
            f"{r['keyframes_added']:>9} {r['rss_mb_end']:7.0f}"
        )
    if quarters:
        print(
            f"last quarter / first quarter frames/s: "
            f"{quarters[-1]['frames_per_s'] / quarters[0]['frames_per_s']:.2f}"
        )
    if rpe:
        print(
            f"frame-to-frame error median {rpe['trans_median_mm']:.3f} mm / "
            f"{rpe['rot_median_deg']:.4f} deg"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
