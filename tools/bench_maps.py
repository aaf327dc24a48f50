#!/usr/bin/env python3
"""Benchmark: time per frame with many maps against one map, on the same images.

    python tools/bench_maps.py [--scene row_of_four] [--repeats 20]

Records a push scene, runs the pipeline over it until its pushes have split the scene into
several maps, then processes the last frame again ``--repeats`` times (nothing moves: every
map registers it, no split, no keyframe). For comparison a fresh pipeline starts one map on
the first frame and processes that frame again as often. Prints the median time per frame
and per stage for both and their ratio (the issue's target: at most 2 with five maps). The
same images are timed in one run; nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main() -> int:
    import dataclasses

    import numpy as np

    from gtsam_ip.pipeline import Pipeline
    from gtsam_ip.sim.recorder import Recorder

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--scene", default="row_of_four")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    from gtsam_ip.paths import SCENES_DIR

    with Recorder(SCENES_DIR / f"{args.scene}.yaml") as rec:
        frames = list(rec.frames())

    def timed(pipe, frame, n):
        rows = []
        for k in range(1, n + 1):
            again = dataclasses.replace(
                frame, index=frame.index + k, timestamp_ns=frame.timestamp_ns + k * 10**8
            )
            rows.append(pipe.process(again).timing_ms)
        return rows

    many = Pipeline()
    for f in frames:
        many.process(f)
    n_maps = len(many.maps.active())
    t_many = timed(many, frames[-1], args.repeats)
    one = Pipeline()
    one.process(frames[0])
    t_one = timed(one, frames[0], args.repeats)
    assert len(one.maps.active()) == 1

    def med(rows, key):
        return float(np.median([r.get(key, 0.0) for r in rows]))

    print(f"scene {args.scene}: {len(frames)} frames, then {args.repeats} repeats of one frame")
    print(f"{'stage (median ms)':<22} {'1 map':>8} {f'{n_maps} maps':>8} {'ratio':>6}")
    for key in ("frontend", "registration", "mapping", "total"):
        a, b = med(t_one, key), med(t_many, key)
        print(f"{key:<22} {a:8.1f} {b:8.1f} {b / a if a else float('nan'):6.2f}")
    many.close()
    one.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
