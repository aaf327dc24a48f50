#!/usr/bin/env python3
"""Benchmark: gtsam-ip's single-map SLAM against open3d's dense RGB-D odometry.

    python tools/bench_odometry.py SEQUENCE [--max-frames N] [--config FILE] [--camera NAME]
                                   [--repeat N] [other read options of gtsam-ip run]

Runs both on the same frames of a sequence with ground-truth camera poses and prints
the relative pose error between consecutive frames (median translation and
rotation) and the time per frame of each, with the ratios. open3d's odometry is
``compute_rgbd_odometry`` with ``RGBDOdometryJacobianFromHybridTerm`` and default
options, chained frame to frame. When gtsam-ip leaves frames without a pose, a third row
gives open3d's error on the pairs gtsam-ip has (the fair comparison: the frames a method
drops are the hard ones), and the ratios are printed on those pairs too. Nothing is
asserted; results belong in docs/benchmarks.md with this command. ``--repeat N`` runs both
N times, alternating, and prints the time ratio of each round (the errors are the same every
time): this machine's speed drifts by 10-30 % between passes of a few seconds.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def open3d_odometry(frames):
    """Chained open3d hybrid odometry: T_cam0_cam per frame index, and ms per pair."""
    import numpy as np
    import open3d as o3d

    def rgbd(f):
        depth = np.nan_to_num(f.depth, nan=0.0).astype(np.float32)
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(f.rgb)),
            o3d.geometry.Image(depth),
            depth_scale=1.0,
            depth_trunc=10.0,
            convert_rgb_to_intensity=True,
        )

    intr = frames[0].intrinsics
    pinhole = o3d.camera.PinholeCameraIntrinsic(
        intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy
    )
    poses = {frames[0].index: np.eye(4)}
    times = []
    prev = rgbd(frames[0])
    T = np.eye(4)
    for f in frames[1:]:
        t0 = time.perf_counter()
        cur = rgbd(f)
        ok, T_cur_prev, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            prev,
            cur,
            pinhole,
            np.eye(4),
            o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm(),
            o3d.pipelines.odometry.OdometryOption(),
        )
        times.append((time.perf_counter() - t0) * 1e3)
        if ok:
            T = T @ np.linalg.inv(T_cur_prev)
            poses[f.index] = T.copy()
        prev = cur
    return poses, times


def main() -> None:
    import numpy as np

    from gtsam_ip.cli.common import add_read_options, open_input
    from gtsam_ip.eval.trajectory import relative_pose_error
    from gtsam_ip.pipeline import load_config, run_sequence

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--max-frames", type=int)
    ap.add_argument("--config", type=Path)
    ap.add_argument("--repeat", type=int, default=1, help="rounds of both, for the times")
    add_read_options(ap)  # --camera tum-fr1 etc., as gtsam-ip run takes them
    args = ap.parse_args()

    with open_input(args, args.sequence) as seq:
        n = len(seq) if args.max_frames is None else min(len(seq), args.max_frames)
        frames = [seq[i] for i in range(n)]
    gt = {
        f.index: f.ground_truth.T_world_cam
        for f in frames
        if f.ground_truth is not None and f.ground_truth.T_world_cam is not None
    }
    if len(gt) < 2:
        raise SystemExit(f"{args.sequence}: needs ground-truth camera poses")

    result = run_sequence(frames, load_config(args.config))
    times = [r.timing_ms["total"] for r in result.reports if "total" in r.timing_ms]
    static = [m for m in result.final_maps if m.static]
    est = {i: T for i, _, T in static[0].trajectory()} if static else {}
    ours = relative_pose_error(est, gt).summary()

    o3d_poses, o3d_times = open3d_odometry(frames)
    rounds = [np.median(times) / np.median(o3d_times)]
    for _ in range(args.repeat - 1):
        again = run_sequence(frames, load_config(args.config))
        t_ours = [r.timing_ms["total"] for r in again.reports if "total" in r.timing_ms]
        rounds.append(np.median(t_ours) / np.median(open3d_odometry(frames)[1]))
    theirs = relative_pose_error(o3d_poses, gt).summary()
    # open3d on the frames gtsam-ip registered: the same pairs, where some were not.
    same = relative_pose_error({i: T for i, T in o3d_poses.items() if i in est}, gt).summary()

    print(
        f"sequence {args.sequence}: {n} frames, {result.frames_registered} registered by "
        f"gtsam-ip, {len(o3d_poses)} tracked by open3d"
    )
    print(
        f"{'method':<24} {'RPE t med mm':>12} {'RPE r med deg':>13} {'t rmse mm':>10} "
        f"{'ms/frame med':>12}"
    )
    rows = [
        ("gtsam-ip", ours, times),
        ("open3d hybrid odometry", theirs, o3d_times),
    ]
    if len(est) < len(o3d_poses):
        rows.append(("open3d, gtsam-ip's pairs", same, o3d_times))
    for name, s, t in rows:
        print(
            f"{name:<24} {s.get('trans_median_mm', float('nan')):12.3f} "
            f"{s.get('rot_median_deg', float('nan')):13.4f} "
            f"{s.get('trans_rmse_mm', float('nan')):10.3f} {np.median(t):12.1f}"
        )
    print(
        f"ratios gtsam-ip / open3d: translation error "
        f"{ours['trans_median_mm'] / theirs['trans_median_mm']:.2f}, rotation error "
        f"{ours['rot_median_deg'] / theirs['rot_median_deg']:.2f}, time per frame "
        f"{np.median(times) / np.median(o3d_times):.2f}"
    )
    if len(est) < len(o3d_poses):
        print(
            f"ratios on gtsam-ip's pairs: translation error "
            f"{ours['trans_median_mm'] / same['trans_median_mm']:.2f}, rotation error "
            f"{ours['rot_median_deg'] / same['rot_median_deg']:.2f}"
        )
    if len(rounds) > 1:
        print(
            f"time per frame ratio over {len(rounds)} rounds: median {np.median(rounds):.2f}, "
            f"{' '.join(f'{r:.2f}' for r in rounds)}"
        )


if __name__ == "__main__":
    main()
