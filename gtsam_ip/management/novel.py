"""Segments no map knows (method.md, section III-F, eq. 6).

A segment that is unmatched for every map (a newly revealed object or face) is added to the
map whose registered segments in the current frame lie closest to its centroid: the
distance is from the segment's centroid to the nearest point of each candidate's registered
segments (their clouds, or their centroids where a segment has no cloud). Later pushes
correct a wrong assignment by splitting.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.management.classify import SegmentClasses


@dataclass(frozen=True)
class NovelAssignment:
    segment: int
    target: Hashable | None  # None: no candidate had registered segments
    distance_m: float


def novel_segments(meas: FrameMeasurements, classes: Iterable[SegmentClasses]) -> list[int]:
    """Active segments that are unmatched for every map (all of them when there is none)."""
    classes = list(classes)
    return [
        s.id for s in meas.segments if not s.ignored and all(s.id in c.unmatched for c in classes)
    ]


def assign_novel(
    meas: FrameMeasurements,
    novel: Iterable[int],
    candidates: Mapping[Hashable, Iterable[int]],
) -> list[NovelAssignment]:
    """Assign each novel segment to the candidate (e.g. a map id) whose registered segments
    lie closest to its centroid; ``candidates`` maps a candidate to its registered segment ids.

    Ties go to the candidate listed first (candidates are tried in the mapping's order).
    """
    trees = {}
    for key, segs in candidates.items():
        pts = _segment_points(meas, segs)
        if len(pts):
            trees[key] = cKDTree(pts)
    out = []
    for s in novel:
        centroid = np.asarray(meas.segment_by_id(s).centroid_cam, dtype=float)
        best, best_d = None, np.inf
        if np.all(np.isfinite(centroid)):
            for key, tree in trees.items():
                d = float(tree.query(centroid)[0])
                if d < best_d:
                    best, best_d = key, d
        out.append(NovelAssignment(int(s), best, best_d))
    return out


def _segment_points(meas: FrameMeasurements, segment_ids: Iterable[int]) -> np.ndarray:
    parts = []
    for s in segment_ids:
        cloud = meas.segment_clouds.get(int(s))
        if cloud is not None and len(cloud[0]):
            parts.append(np.asarray(cloud[0], dtype=float).reshape(-1, 3))
        else:
            c = np.asarray(meas.segment_by_id(int(s)).centroid_cam, dtype=float)
            if np.all(np.isfinite(c)):
                parts.append(c[None])
    return np.concatenate(parts) if parts else np.zeros((0, 3))
