#!/usr/bin/env python3
"""Benchmark: the dense alignment alone, every method on the same frame pairs.

    python tools/bench_dense.py SEQUENCE [--methods photo_plane hybrid ...] [--perturb-mm 3.6]
                                [--perturb-deg 0.1] [--max-frames N] [--config FILE]
                                [other read options of gtsam-ip run, e.g. --camera tum-fr1]

Each consecutive pair of frames is aligned by ``gtsam_ip.registration.dense.align`` (the
dense stage of ``gtsam-ip run``, on its 320 x 240 block averages, unmasked) from the
ground-truth relative motion perturbed by seeded Gaussian noise (per axis, ``--perturb-mm``
and ``--perturb-deg``: a sparse pose's typical error on real frames), and the alignments
are chained. Printed per method: the median frame-to-frame error (relative pose error
against the ground truth), the failures (no result, or refused by the correction gate), and
the median time per alignment. Isolates the dense term from the sparse registration, the
fusion and the keyframes; the pipeline's numbers come from ``bench_odometry.py``. Nothing is
asserted; results belong in docs/design.md with this command.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

METHODS = ("photo_plane", "hybrid", "point_to_plane", "intensity")


def main() -> None:
    import numpy as np
    from scipy.spatial.transform import Rotation

    from gtsam_ip.cli.common import add_read_options, open_input
    from gtsam_ip.eval.trajectory import relative_pose_error
    from gtsam_ip.geometry import inv_T
    from gtsam_ip.pipeline import load_config
    from gtsam_ip.registration import dense

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    ap.add_argument("--perturb-mm", type=float, default=3.6, help="per axis (default 3.6)")
    ap.add_argument("--perturb-deg", type=float, default=0.1, help="per axis (default 0.1)")
    ap.add_argument("--max-frames", type=int)
    ap.add_argument("--config", type=Path, help="registration settings of the dense stage")
    ap.add_argument("--seed", type=int, default=0)
    add_read_options(ap)
    args = ap.parse_args()

    config = load_config(args.config)
    reg = config.registration
    with open_input(args, args.sequence) as seq:
        n = len(seq) if args.max_frames is None else min(len(seq), args.max_frames)
        frames = [seq[i] for i in range(n)]
    frames = [
        f for f in frames if f.ground_truth is not None and f.ground_truth.T_world_cam is not None
    ]
    if len(frames) < 2:
        raise SystemExit(f"{args.sequence}: needs ground-truth camera poses")
    gt = {f.index: f.ground_truth.T_world_cam for f in frames}
    rng = np.random.default_rng(args.seed)
    guesses = []
    for a, b in zip(frames, frames[1:], strict=False):
        noise = np.eye(4)
        noise[:3, :3] = Rotation.from_rotvec(
            rng.normal(0.0, np.radians(args.perturb_deg), 3)
        ).as_matrix()
        noise[:3, 3] = rng.normal(0.0, args.perturb_mm * 1e-3, 3)
        guesses.append(noise @ inv_T(gt[b.index]) @ gt[a.index])  # T_b_a, perturbed

    sigma = config.frontend.depth_sigma_m
    print(
        f"sequence {args.sequence}: {len(frames)} frames; guesses off by "
        f"{args.perturb_mm} mm / {args.perturb_deg} deg per axis"
    )
    start = relative_pose_error(_chain(frames, guesses), gt).summary()
    print(f"{'method':<16} {'RPE t med mm':>12} {'RPE r med deg':>13} {'failed':>7} {'ms':>6}")
    print(
        f"{'(the guesses)':<16} {start['trans_median_mm']:12.3f} "
        f"{start['rot_median_deg']:13.4f} {'':>7} {'':>6}"
    )
    for method in args.methods:
        cfg = dataclasses.replace(reg, dense_method=method)
        imgs = [
            dense.dense_image(
                f, cfg.dense_stride, cfg.dense_depth_edge_m, sigma, cfg.dense_depth_edge_sigmas
            )
            for f in frames
        ]
        steps, times, failed = [], [], 0
        for a, b, guess in zip(imgs, imgs[1:], guesses, strict=False):
            t0 = time.perf_counter()
            T = dense.align(a, b, guess, cfg, sigma)  # noqa: N806
            times.append((time.perf_counter() - t0) * 1e3)
            if T is None:
                failed += 1
                T = guess  # noqa: N806
            steps.append(T)
        s = relative_pose_error(_chain(frames, steps), gt).summary()
        print(
            f"{method:<16} {s['trans_median_mm']:12.3f} {s['rot_median_deg']:13.4f} "
            f"{failed:7d} {np.median(times):6.1f}"
        )


def _chain(frames, steps):
    """Poses ``T_cam0_cam`` chained from the relative motions ``T_b_a`` of consecutive pairs."""
    import numpy as np

    T = np.eye(4)  # noqa: N806
    poses = {frames[0].index: T.copy()}
    for f, step in zip(frames[1:], steps, strict=True):
        T = T @ np.linalg.inv(step)  # noqa: N806
        poses[f.index] = T.copy()
    return poses


if __name__ == "__main__":
    main()
