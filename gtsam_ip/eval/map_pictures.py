"""Pictures of a multi-map run (matplotlib, headless): split frames, the final models in the
first frame's view, and the map tree over frames. Written by the output layer."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gtsam_ip.geometry import transform_points
from gtsam_ip.results import RunResult, SplitSnapshot

#: Class colours of the split pictures (RGB 0..1).
CLASS_COLORS = {
    "registered": (0.10, 0.75, 0.25),
    "matched": (0.90, 0.15, 0.15),
    "unmatched": (0.20, 0.45, 0.95),
    "ignored": (0.55, 0.55, 0.55),
}


def _figure(width_in: float, height_in: float):
    # An explicit Agg canvas: no pyplot state, no change to the process's backend.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_split_frame(snap: SplitSnapshot, path: str | Path) -> None:
    """The split frame with each segment coloured by its class against the split map."""
    from matplotlib.patches import Patch

    rgb = snap.rgb.astype(float) / 255.0
    labels = snap.segments.labels
    overlay = rgb * 0.45
    counts = dict.fromkeys(CLASS_COLORS, 0)
    for s in np.unique(labels[labels >= 0]).tolist():
        if s in snap.segments.ignored:
            cls = "ignored"
        else:
            cls = snap.segments.classes.get(s, {}).get(snap.parent)
            if cls is None:
                continue
        counts[cls] += 1
        mask = labels == s
        overlay[mask] = 0.45 * rgb[mask] + 0.55 * np.array(CLASS_COLORS[cls])
    h, w = labels.shape
    fig = _figure(w / 80, h / 80 + 0.6)
    ax = fig.add_axes((0, 0, 1, 1 - 0.6 / (h / 80 + 0.6)))
    ax.imshow(overlay, interpolation="nearest")
    ax.set_axis_off()
    for s in np.unique(labels[labels >= 0]).tolist():
        ys, xs = np.nonzero(labels[::4, ::4] == s)
        if len(xs):
            ax.text(
                4 * np.median(xs),
                4 * np.median(ys),
                str(s),
                color="white",
                fontsize=9,
                ha="center",
                va="center",
                weight="bold",
            )
    handles = [Patch(color=c, label=f"{name} ({counts[name]})") for name, c in CLASS_COLORS.items()]
    ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.8)
    fig.suptitle(
        f"frame {snap.frame_index}: segments against map {snap.parent}, "
        f"split into {', '.join(snap.children)}",
        fontsize=10,
    )
    fig.savefig(path)


def plot_models_first_view(result: RunResult, path: str | Path) -> None:
    """Every final map's model projected into the first frame's view, one colour per map."""
    from matplotlib import colormaps

    K = result.intrinsics  # noqa: N806
    if K is None:
        return
    base = (
        result.first_rgb.astype(float) / 255.0
        if result.first_rgb is not None
        else np.ones((K.height, K.width, 3))
    )
    fig = _figure(K.width / 80, K.height / 80 + 0.6)
    ax = fig.add_axes((0, 0, 1, 1 - 0.6 / (K.height / 80 + 0.6)))
    ax.imshow(0.35 + 0.4 * base.mean(axis=2, keepdims=True).repeat(3, axis=2))
    cmap = colormaps["tab10"]
    maps = result.final_maps
    colour_index = 0
    for m in maps:
        T = result.T_cam0_map(m)  # noqa: N806
        if T is None:
            continue
        p_map, _ = m.model_points()
        p_cam = transform_points(T, p_map) if len(p_map) else np.zeros((0, 3))
        front = p_cam[:, 2] > 1e-3
        p_cam = p_cam[front]
        u = K.fx * p_cam[:, 0] / p_cam[:, 2] + K.cx
        v = K.fy * p_cam[:, 1] / p_cam[:, 2] + K.cy
        if m.static:
            color, size = (0.35, 0.35, 0.35), 0.4
        else:
            color, size = cmap(colour_index % 10), 4.0
            colour_index += 1
        kind = "static" if m.static else "object"
        ax.scatter(
            u,
            v,
            s=size,
            color=color,
            marker=".",
            linewidths=0,
            label=f"{m.id} ({kind}, {len(p_map)} points)",
        )
    ax.set_xlim(0, K.width)
    ax.set_ylim(K.height, 0)
    ax.set_axis_off()
    leg = ax.legend(loc="lower right", fontsize=8, markerscale=12, framealpha=0.85)
    for handle in leg.legend_handles:
        handle.set_alpha(1.0)
    fig.suptitle("final maps' models in the first frame's view", fontsize=10)
    fig.savefig(path)


def plot_map_tree(result: RunResult, path: str | Path) -> None:
    """Each map as a bar over the frames it lived, lines from a split map to its children."""
    records = result.records
    if not records:
        return
    last = max((r.frame_index for r in result.reports), default=0)
    row = {r.id: i for i, r in enumerate(records)}
    fig = _figure(9, 1.2 + 0.45 * len(records))
    ax = fig.add_subplot(1, 1, 1)
    for r in records:
        # A map still active at the end lives through the last frame.
        end = r.ended_frame if r.ended_frame is not None else last + 0.9
        y = row[r.id]
        color = "0.35" if r.map.static else "tab:blue"
        ax.plot(
            [r.created_frame, max(end, r.created_frame + 0.05)],
            [y, y],
            "-",
            color=color,
            lw=6,
            solid_capstyle="butt",
        )
        label = f"{r.id}{' (static)' if r.map.static else ''}: {len(r.map.keyframes)} kf"
        ax.text(end + 0.1, y, label, va="center", fontsize=8)
        for child in r.children:
            if child in row:
                ax.plot([end, end], [y, row[child]], "-", color="tab:red", lw=1)
    ax.set_yticks(range(len(records)), [r.id for r in records])
    ax.invert_yaxis()
    ax.set_xlim(-0.5, last + 1.5 + 0.05 * max(last, 1))
    ax.set_xlabel("frame")
    ax.set_title(
        "map tree: maps over frames (grey: static); red lines join a split map to its children"
    )
    fig.tight_layout()
    fig.savefig(path)
