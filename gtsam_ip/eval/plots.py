"""Pictures of an evaluation (matplotlib, headless); written by the output layer."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gtsam_ip.eval.report import MapEvaluation
from gtsam_ip.geometry import transform_points

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure


def trajectory_evaluation_figure(
    evaluation: MapEvaluation,
    estimate: dict[int, np.ndarray],
    ground_truth: dict[int, np.ndarray],
    title: str = "",
) -> Figure:
    """Left: top view of the true and the estimated (aligned) camera paths, a circle at the
    first evaluated frame; right: the frame-to-frame error per frame pair (translation on
    the left axis, rotation on the right), with a legend for both curves."""
    # An explicit Agg canvas: no pyplot state, no change to the process's backend.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    frames = evaluation.frames
    p_gt = np.array([ground_truth[i][:3, 3] for i in frames])
    p_est = transform_points(evaluation.T_world_map, np.array([estimate[i][:3, 3] for i in frames]))
    fig = Figure(figsize=(11, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax0, ax1 = fig.subplots(1, 2)
    ax0.plot(p_gt[:, 0], p_gt[:, 1], "-", color="0.3", lw=2.5, label="ground truth")
    ax0.plot(p_est[:, 0], p_est[:, 1], "-", color="tab:red", lw=1.2, label="gtsam-ip (aligned)")
    ax0.plot(
        p_gt[0, 0],
        p_gt[0, 1],
        "o",
        color="0.3",
        markerfacecolor="white",
        label=f"start (frame {frames[0]})",
    )
    ax0.set_aspect("equal", adjustable="datalim")
    ax0.xaxis.set_major_locator(MaxNLocator(5))
    ax0.set_xlabel("world x (m)")
    ax0.set_ylabel("world y (m)")
    ate = evaluation.ate.summary()
    ax0.set_title(f"camera path, top view (ATE rmse {ate.get('trans_rmse_mm', np.nan):.2f} mm)")
    ax0.legend(loc="best")
    rpe = evaluation.rpe
    pair_frames = [i for i in frames[:-1] if i + 1 in set(frames)]
    (trans,) = ax1.plot(
        pair_frames, rpe.translation_m * 1e3, color="tab:blue", label="translation (mm)"
    )
    ax1.set_xlabel("frame (error from it to the next)")
    ax1.set_ylabel("RPE translation (mm)", color="tab:blue")
    ax2 = ax1.twinx()
    (rot,) = ax2.plot(
        pair_frames, np.degrees(rpe.rotation_rad), color="tab:orange", label="rotation (deg)"
    )
    ax2.set_ylabel("RPE rotation (deg)", color="tab:orange")
    # One legend for the curves of both axes.
    ax1.legend(handles=[trans, rot], loc="upper left")
    s = rpe.summary()
    ax1.set_title(
        f"frame-to-frame error (median {s.get('trans_median_mm', np.nan):.2f} mm, "
        f"{s.get('rot_median_deg', np.nan):.3f} deg)"
    )
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_trajectory_evaluation(
    evaluation: MapEvaluation,
    estimate: dict[int, np.ndarray],
    ground_truth: dict[int, np.ndarray],
    path: str | Path,
    title: str = "",
) -> None:
    """Write :func:`trajectory_evaluation_figure` to ``path`` (PNG)."""
    trajectory_evaluation_figure(evaluation, estimate, ground_truth, title).savefig(path)
