#!/usr/bin/env python3
"""Compare configuration variants on one sequence with ground truth.

    python tools/sweep_config.py SEQUENCE [--max-frames N] [--camera NAME] VARIANT [VARIANT ...]

Each VARIANT is a JSON object of dotted keys to override, e.g. '{}' (the defaults),
'{"final_refine": false}' or '{"registration.refine_model": "isotropic"}'. The frames
are decoded once; each variant runs the whole pipeline and prints the relative pose
error between consecutive frames (median), the aligned absolute error (rmse), the
number of keyframes and the median time per frame. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main() -> None:
    import numpy as np

    from gtsam_ip.cli.common import add_read_options, open_input
    from gtsam_ip.pipeline import PipelineConfig, run_sequence

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("sequence", type=Path)
    ap.add_argument("variants", nargs="+", type=json.loads, metavar="VARIANT")
    ap.add_argument("--max-frames", type=int)
    add_read_options(ap)  # --camera tum-fr1 etc., as gtsam-ip run takes them
    args = ap.parse_args()
    with open_input(args, args.sequence) as seq:
        n = len(seq) if args.max_frames is None else min(len(seq), args.max_frames)
        frames = [seq[i] for i in range(n)]
    for variant in args.variants:
        d = PipelineConfig().to_dict()
        for key, value in variant.items():
            *sections, leaf = key.split(".")
            node = d
            for s in sections:
                node = node[s]
            node[leaf] = value
        result = run_sequence(frames, PipelineConfig.from_dict(d, where="variant"))
        times = [r.timing_ms["total"] * 1e-3 for r in result.reports if "total" in r.timing_ms]
        evaluation = result.evaluation()
        if not evaluation:
            print(json.dumps(variant), "no ground truth or no map")
            continue
        s = evaluation[0].summary()
        keyframes = len(result.record(s["map"]).map.keyframes)
        r, a = s["rpe_consecutive"], s["ate_aligned"]
        print(
            f"{json.dumps(variant)}: RPE {r['trans_median_mm']:.3f} mm {r['rot_median_deg']:.4f} "
            f"deg, ATE {a['trans_rmse_mm']:.2f} mm, {keyframes} keyframes, "
            f"{result.frames_registered}/{result.frames_processed} registered, "
            f"{len(result.final_maps)} final map(s), "
            f"{np.median(times) * 1e3:.0f} ms/frame",
            flush=True,
        )


if __name__ == "__main__":
    main()
