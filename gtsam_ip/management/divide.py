"""Dividing a segment that several maps register (method.md, decision 16).

Depth segmentation cannot part objects that touch: two objects that split off into maps of
their own and still touch show as one segment, and both maps register it (each by its own
keypoints, or by its depth). The contamination guard (eq. 5, condition a) then holds both
maps back on every later frame: no keyframe and no split, however far their parts move from
each other later (a cluster pushed apart in pieces stalls).

Each map's model at its pose of the frame says which part of such a segment is its own: a
pixel, a keypoint and a model-cloud point of the segment go to the map whose model surface is
nearest in 3D. The map that gets most of the segment keeps its id; every other part becomes a
new segment of the frame. Points no model explains (farther than ``divide_max_distance_m``
from all of them) whose keypoints some map's descriptors match are a part of its own: a
piece of one of the maps that stayed behind against a neighbour, which its map then splits
off. The registrations' per-segment counts are then tallied again, so that each map
registers its own part only. A segment is divided only when every part is big
enough (``divide_min_part_fraction`` of the segment's pixels); otherwise the guard decides as
before.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.frontend.features import backproject
from gtsam_ip.frontend.measurements import FrameMeasurements, Segment


@dataclass(frozen=True)
class Division:
    """One segment divided between maps: the segment id each map got, and its pixels."""

    segment: int
    parts: dict[str, int]  # map id -> segment id of its part
    pixels: dict[str, int]  # map id -> full-resolution pixels of its part

    def to_dict(self) -> dict:
        return {
            "segment": int(self.segment),
            "parts": {k: int(v) for k, v in self.parts.items()},
            "pixels": {k: int(v) for k, v in self.pixels.items()},
        }


def _back_project(meas: FrameMeasurements, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 3D points (camera frame) of the masked pixels with valid depth, and their (v, u);
    undistorted as the front end's keypoints and clouds are (:func:`backproject`)."""
    depth = meas.frame.depth
    v, u = np.nonzero(mask)
    z = depth[v, u].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    v, u, z = v[ok], u[ok], z[ok]
    p = backproject(np.column_stack((u, v)).astype(np.float64), z, meas.intrinsics)
    return p, np.column_stack((v, u))


def _nearest_owner(points: np.ndarray, trees: list[cKDTree]) -> tuple[np.ndarray, np.ndarray]:
    """Per point, the index of the tree (model) whose nearest point is closest, and that
    distance."""
    if len(points) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    dist = np.column_stack([t.query(points, k=1)[0] for t in trees])
    owner = np.argmin(dist, axis=1)
    return owner, dist[np.arange(len(points)), owner]


def divide_segment(
    meas: FrameMeasurements,
    segment_id: int,
    models_cam: Mapping[str, np.ndarray],
    min_part_fraction: float,
    min_measurements: int,
    matched: np.ndarray | None = None,
    max_distance_m: float = np.inf,
    min_matched: int = 0,
) -> Division | None:
    """Divide ``segment_id`` of ``meas`` between the maps whose models (``(K, 3)`` points in
    this frame's camera frame, at each map's pose of the frame) are given; ``meas`` is changed
    in place (labels, keypoints' segments, segment clouds, the segment list). None, and
    ``meas`` untouched, when a part would hold less than ``min_part_fraction`` of the
    segment's pixels with depth, or the frame has no depth. A new part is ignored, as the
    front end has it, when it holds fewer than ``min_measurements`` keypoints.

    Points farther than ``max_distance_m`` from every model make a part of their own (the
    map id ``""`` in the result) when it is big enough and more than ``min_matched`` of its
    keypoints are ``matched`` (a boolean per keypoint: some map's descriptors were seen
    there): a part of one of the maps that did not follow its motion (an object left
    behind against a neighbour), which that map then splits off. Otherwise they go to the
    nearest model."""
    ids = [k for k, m in models_cam.items() if len(m)]
    if len(ids) < 2 or meas.frame is None:
        return None
    seg = meas.segment_by_id(segment_id)
    if seg.kind != "cluster":
        return None
    trees = [cKDTree(np.asarray(models_cam[k], dtype=np.float64)) for k in ids]
    mask = meas.segment_labels == segment_id
    p_px, vu = _back_project(meas, mask)
    if len(p_px) == 0:
        return None
    kp = np.flatnonzero(meas.points.segment == segment_id)
    owner_px, dist_px = _nearest_owner(p_px, trees)
    owner_kp, dist_kp = _nearest_owner(meas.points.p_cam[kp], trees)
    cloud = meas.segment_clouds.get(segment_id)
    owner_cl, dist_cl = _nearest_owner(cloud[0], trees) if cloud is not None else (None, None)

    # The part no model explains, when it is a map's part that stayed behind.
    far_px, far_kp = dist_px > max_distance_m, dist_kp > max_distance_m
    is_matched = np.zeros(len(kp), bool) if matched is None else np.asarray(matched)[kp]
    if (
        np.count_nonzero(far_px) >= min_part_fraction * len(p_px)
        and np.count_nonzero(far_kp & is_matched) > min_matched
    ):
        ids.append("")
        left = len(ids) - 1
        owner_px[far_px], owner_kp[far_kp] = left, left
        if owner_cl is not None:
            owner_cl[dist_cl > max_distance_m] = left

    counts = np.bincount(owner_px, minlength=len(ids))
    if counts.min() < min_part_fraction * len(p_px):
        return None
    keeper = int(np.argmax(counts))
    next_id = max(s.id for s in meas.segments) + 1
    part_id = np.zeros(len(ids), np.int32)
    for i in range(len(ids)):
        if i == keeper:
            part_id[i] = segment_id
        else:
            part_id[i], next_id = next_id, next_id + 1

    # Pixels with depth by their nearest model; those without stay with the keeper.
    labels = meas.segment_labels.copy()
    labels[vu[:, 0], vu[:, 1]] = part_id[owner_px]
    meas.segment_labels = labels
    seg_of_kp = meas.points.segment.copy()
    seg_of_kp[kp] = part_id[owner_kp]
    meas.points.segment = seg_of_kp
    if cloud is not None:
        p_cam, rgb = cloud
        for i in range(len(ids)):
            sel = owner_cl == i
            meas.segment_clouds[int(part_id[i])] = (p_cam[sel], rgb[sel])

    # The segment list.
    for i in range(len(ids)):
        sel = owner_px == i
        n_points = int(np.count_nonzero(seg_of_kp == part_id[i]))
        n_pixels = int(np.count_nonzero(labels == part_id[i]))
        centroid = p_px[sel].mean(axis=0) if sel.any() else seg.centroid_cam
        if i == keeper:
            seg.num_pixels, seg.num_points, seg.centroid_cam = n_pixels, n_points, centroid
            seg.ignored = n_points < min_measurements
        else:
            meas.segments.append(
                Segment(
                    id=int(part_id[i]),
                    kind="cluster",
                    num_pixels=n_pixels,
                    num_points=n_points,
                    centroid_cam=centroid,
                    ignored=n_points < min_measurements,
                )
            )
    return Division(
        segment_id,
        {ids[i]: int(part_id[i]) for i in range(len(ids))},
        {ids[i]: int(np.count_nonzero(labels == part_id[i])) for i in range(len(ids))},
    )
