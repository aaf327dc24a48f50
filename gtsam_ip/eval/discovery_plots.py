"""The picture of a discovery evaluation: what the maps found in the last frame beside what
the first frame's segmentation alone would give (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FOUND, MISSED = (0.1, 0.75, 0.25), (0.9, 0.15, 0.15)


def _panel(ax, rgb, mask, entries, title, key):
    img = np.asarray(rgb, float) / 255.0 * 0.5 + 0.25
    for e in entries:
        pix = mask == e["index"]
        if not pix.any():
            continue
        color = np.array(FOUND if e["discovered"] else MISSED)
        img[pix] = 0.4 * img[pix] + 0.6 * color
        ys, xs = np.nonzero(pix)
        label = f"{e['name']}\n{key(e)}"
        ax.text(
            np.median(xs),
            np.median(ys),
            label,
            color="white",
            fontsize=7,
            ha="center",
            va="center",
            weight="bold",
        )
    ax.imshow(img)
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()


def plot_discovery(
    metrics: dict[str, Any],
    last_rgb: np.ndarray,
    last_mask: np.ndarray,
    first_rgb: np.ndarray | None,
    first_mask: np.ndarray | None,
    path: str | Path,
) -> None:
    """Two panels: the objects in the last frame coloured by discovered (green) or not (red)
    with their map and IoU; the first frame coloured by the baseline's result."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = last_mask.shape
    fig = Figure(figsize=(2 * w / 100, h / 100 + 0.7), dpi=100)
    FigureCanvasAgg(fig)
    ax0, ax1 = fig.subplots(1, 2)
    objs = metrics["objects"]
    _panel(
        ax0,
        last_rgb,
        last_mask,
        objs,
        f"maps after interaction: {metrics['objects_discovered']} of "
        f"{metrics['objects_total']} objects discovered",
        lambda e: f"{e['map_id'] or '-'} IoU {e['iou']:.2f} purity {e['purity'] or 0:.2f}",
    )
    base = {b["name"]: b for b in metrics["baseline"]}
    entries = [{**o, "discovered": base.get(o["name"], {}).get("discovered", False)} for o in objs]
    if first_rgb is not None and first_mask is not None:
        _panel(
            ax1,
            first_rgb,
            first_mask,
            entries,
            f"baseline, first frame's segmentation only: "
            f"{metrics['baseline_objects_discovered']} discovered",
            lambda e: f"IoU {base.get(e['name'], {}).get('iou', 0):.2f}",
        )
    else:
        ax1.set_axis_off()
    fig.tight_layout()
    fig.savefig(path)
