"""Pictures of an episode (matplotlib, headless): the first and last frames beside each other
with what happened in between, and each grasp's model with its top candidates and the
chosen pose. Written by :mod:`gtsam_ip.interaction.outputs`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gtsam_ip.eval.map_pictures import _figure

#: Score colours of grasp candidates: low (red) to high (green).
_CHOSEN = (0.1, 0.25, 0.85)  # blue: apart from the score colours (red to green)


def plot_first_last(
    first_rgb: np.ndarray,
    last_rgb: np.ndarray,
    lines: list[str],
    path: str | Path,
    last_frame: int,
) -> None:
    """The first and the last frame side by side, the episode's summary lines below."""
    h, w = first_rgb.shape[:2]
    text_in = 0.22 * (len(lines) + 1)
    fig = _figure(2 * w / 160, h / 160 + text_in)
    top = 1 - text_in / (h / 160 + text_in)
    for k, (rgb, title) in enumerate(((first_rgb, "frame 0"), (last_rgb, f"frame {last_frame}"))):
        ax = fig.add_axes((k / 2, text_in / (h / 160 + text_in), 0.5, top))
        ax.imshow(rgb)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    for i, line in enumerate(lines):
        fig.text(0.01, (text_in - 0.22 * (i + 1)) / (h / 160 + text_in), line, fontsize=8)
    fig.savefig(path)


def _hand_outline(T: np.ndarray, gripper) -> np.ndarray:  # noqa: N803
    """(6, 3) base-frame points of the open jaw's outline: a U from one fingertip through the
    finger bases to the other fingertip, and the palm's back."""
    w = gripper.max_opening / 2 + gripper.finger_width / 2
    tip, base = gripper.fingertip_x, gripper.finger_base_x
    local = np.array(
        [
            [tip, w, 0.0],
            [base, w, 0.0],
            [base, -w, 0.0],
            [tip, -w, 0.0],
            [base, 0.0, 0.0],
            [gripper.palm_x_min, 0.0, 0.0],
        ]
    )
    return local @ T[:3, :3].T + T[:3, 3]


def plot_grasp(record, gripper, path: str | Path, title: str) -> None:
    """The map's model (base frame) from above and from the side, its top candidates as thin
    jaw outlines coloured by score (lowest red, highest green), the executed one thick
    (blue)."""
    pts = record.points_base
    fig = _figure(9.0, 4.2)
    views = (("top view (base x, y)", 0, 1), ("side view (base x, z)", 0, 2))
    cands = record.candidates
    scores = np.array([c.score for c in cands]) if cands else np.zeros(0)
    lo, hi = (scores.min(), scores.max()) if len(scores) else (0.0, 1.0)
    from matplotlib import colormaps

    cmap = colormaps["RdYlGn"]
    for k, (name, a, b) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1)
        if len(pts):
            step = max(1, len(pts) // 3000)
            ax.scatter(pts[::step, a], pts[::step, b], s=1, c="0.55", linewidths=0)
        for i, c in enumerate(cands):
            o = _hand_outline(c.T_base_hand, gripper)
            chosen = record.chosen == i
            color = _CHOSEN if chosen else cmap((c.score - lo) / max(hi - lo, 1e-9))
            ax.plot(o[:4, a], o[:4, b], color=color, lw=2.5 if chosen else 0.8)
            ax.plot(o[4:, a], o[4:, b], color=color, lw=2.5 if chosen else 0.8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("m", fontsize=7)
    outcome = {True: "held and lifted", False: "failed", None: "not executed"}[record.success]
    n = len(cands)
    chosen = "none reachable" if record.chosen is None else f"rank {record.chosen}"
    fig.suptitle(
        f"{title}: {n} top candidates (colour: score, lowest red to highest green), "
        f"executed {chosen} (thick blue): {outcome}",
        fontsize=9,
    )
    fig.savefig(path)


def plot_discovery_curves(
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | Path,
    first_frame: float | None = None,
) -> None:
    """The share of the objects discovered against the pushes made per object, one line per
    policy (``curves``: policy -> ``(x, share)``, :func:`~gtsam_ip.interaction.bench.
    discovery_curve`), and the first frame's segmentation alone (``first_frame``, a share)
    dashed."""
    fig = _figure(6.0, 4.0)
    ax = fig.add_axes((0.11, 0.13, 0.85, 0.8))
    for policy, (x, share) in curves.items():
        ax.step(x, 100.0 * share, where="post", label=policy)
    if first_frame is not None:
        ax.axhline(
            100.0 * first_frame,
            color="0.4",
            linestyle="--",
            linewidth=1,
            label="first frame's segmentation alone",
        )
    ax.set_xlabel("pushes per object")
    ax.set_ylabel("objects discovered (%)")
    ax.set_ylim(0, 100)
    ax.set_xlim(0, float(max((x[-1] for x, _ in curves.values()), default=1.0)))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(path)
