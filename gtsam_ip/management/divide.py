"""Dividing a segment of the frame that holds more than one object: by the maps' models when
several maps register it (method.md, decision 16), by motion when one map matched it and
only part of it moved (decision 17).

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

By motion (:func:`divide_by_motion`): a pushed object that slides along a neighbour and
still touches it is one segment with the neighbour after the push. Its map matched the
segment, and its keypoints that the map's motion does not explain register with the pushed
object's motion, but the segment's pixels as a whole do not confirm that motion (the
neighbour held still). Each pixel goes to the motion under which its depth (where both fit,
its intensity) agrees with the map's latest frame: the part that moved and the part that
held still. The pipeline keeps the division only when the moved part alone passes the
split's tests, and undoes it (:func:`before_division`) otherwise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.frontend.features import backproject
from gtsam_ip.frontend.measurements import FrameMeasurements, Segment
from gtsam_ip.management.evidence import SampleFits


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
    return _apply(meas, seg, ids, p_px, vu, owner_px, kp, owner_kp, owner_cl, min_measurements)


def _apply(
    meas: FrameMeasurements,
    seg: Segment,
    ids: list[str],
    p_px: np.ndarray,
    vu: np.ndarray,
    owner_px: np.ndarray,
    kp: np.ndarray,
    owner_kp: np.ndarray,
    owner_cl: np.ndarray | None,
    min_measurements: int,
) -> Division:
    """Divide ``seg`` of ``meas`` in place into one part per entry of ``ids``: its pixels with
    depth (``vu``, their points ``p_px``), its keypoints (indices ``kp``) and its cloud's
    points go to the part their owner index names. The biggest part keeps the segment's id;
    a part with fewer than ``min_measurements`` keypoints is ignored, as the front end has
    it."""
    segment_id = seg.id
    cloud = meas.segment_clouds.get(segment_id)
    counts = np.bincount(owner_px, minlength=len(ids))
    keeper = int(np.argmax(counts))
    next_id = max(s.id for s in meas.segments) + 1
    part_id = np.zeros(len(ids), np.int32)
    for i in range(len(ids)):
        if i == keeper:
            part_id[i] = segment_id
        else:
            part_id[i], next_id = next_id, next_id + 1

    # Pixels with depth by their owner; those without stay with the keeper.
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


@dataclass(frozen=True)
class Undo:
    """What a division changes in a frame's measurements, as it was before
    (:func:`before_division`); :meth:`restore` puts it back."""

    labels: np.ndarray
    point_segments: np.ndarray
    clouds: dict
    segments: list
    fields: dict  # the divided segment's own fields

    def restore(self, meas: FrameMeasurements, segment_id: int) -> None:
        meas.segment_labels = self.labels
        meas.points.segment = self.point_segments
        meas.segment_clouds.clear()
        meas.segment_clouds.update(self.clouds)
        meas.segments[:] = self.segments
        seg = meas.segment_by_id(segment_id)
        for name, value in self.fields.items():
            setattr(seg, name, value)


def before_division(meas: FrameMeasurements, segment_id: int) -> Undo:
    """The state a division of ``segment_id`` changes (a division assigns new arrays and
    appends segments; it never writes into the old arrays)."""
    seg = meas.segment_by_id(segment_id)
    return Undo(
        meas.segment_labels,
        meas.points.segment,
        dict(meas.segment_clouds),
        list(meas.segments),
        {f.name: getattr(seg, f.name) for f in dataclasses.fields(seg)},
    )


#: The parts of a segment divided by motion (:func:`divide_by_motion`), in owner order.
STILL, MOVED = "still", "moved"


def divide_by_motion(
    meas: FrameMeasurements,
    segment_id: int,
    fits: SampleFits,
    stride: int,
    keypoint_owner: np.ndarray,
    intensity_ratio: float,
    min_part_fraction: float,
    min_samples: int,
    min_measurements: int,
    neighbours: int = 9,
) -> Division | None:
    """Divide ``segment_id`` of ``meas`` (in place) into the part that held still with its
    map and the part that moved with its own motion, by how each motion explains its pixels
    against the map's latest frame (``fits``: :func:`~gtsam_ip.management.evidence.
    motion_fits` at the map's motion, then at the group's; ``stride``: full-resolution pixels
    per dense-image pixel).

    A sample is the map's when only the map's motion fits its depth, the group's when only
    the group's does; where both fit (a surface sliding along itself), the motion whose
    intensity difference is at most ``intensity_ratio`` of the other's takes it. Every sample
    then takes the majority of its ``neighbours`` nearest decided samples (the label noise of
    single samples), and every pixel its nearest sample's. ``keypoint_owner`` (0: still, 1:
    moved, -1: unknown; one per keypoint of the segment, in index order) is what the
    registrations said of its keypoints; unknown ones go by their pixel. None, and ``meas``
    untouched, when either part has fewer than ``min_samples`` decided samples or less than
    ``min_part_fraction`` of the segment's pixels with depth."""
    seg = meas.segment_by_id(segment_id)
    if seg.kind != "cluster" or meas.frame is None or fits.agree.shape[0] != 2:
        return None
    at_map, at_group = fits.agree
    label = np.full(len(fits.u), -1, np.int64)
    label[at_map & ~at_group] = 0
    label[at_group & ~at_map] = 1
    both = at_map & at_group
    g_map, g_group = fits.grey
    label[both & (g_group <= intensity_ratio * g_map)] = 1
    label[both & (g_map <= intensity_ratio * g_group)] = 0
    decided = label >= 0
    if min(np.count_nonzero(label == 0), np.count_nonzero(label == 1)) < max(min_samples, 1):
        return None
    uv = np.column_stack((fits.u, fits.v)).astype(np.float64)
    k = min(neighbours, int(decided.sum()))
    _, nn = cKDTree(uv[decided]).query(uv, k=k)
    votes = label[decided][np.asarray(nn).reshape(len(uv), k)]
    sample_owner = (votes.mean(axis=1) > 0.5).astype(np.int64)

    p_px, vu = _back_project(meas, meas.segment_labels == segment_id)
    if len(p_px) == 0:
        return None
    centres = uv * stride + 0.5 * (stride - 1)  # full-resolution (u, v) of the samples
    samples = cKDTree(centres)
    owner_px = sample_owner[samples.query(vu[:, ::-1].astype(np.float64))[1]]
    counts = np.bincount(owner_px, minlength=2)
    if counts.min() < min_part_fraction * len(p_px):
        return None
    kp = np.flatnonzero(meas.points.segment == segment_id)
    owner_kp = np.asarray(keypoint_owner, dtype=np.int64).copy()
    unknown = owner_kp < 0
    if unknown.any():
        owner_kp[unknown] = sample_owner[samples.query(meas.points.uv[kp[unknown]])[1]]
    cloud = meas.segment_clouds.get(segment_id)
    owner_cl = None
    if cloud is not None:
        owner_cl = np.zeros(0, np.int64)
        if len(cloud[0]):
            owner_cl = owner_px[cKDTree(p_px).query(cloud[0], k=1)[1]]
    return _apply(
        meas, seg, [STILL, MOVED], p_px, vu, owner_px, kp, owner_kp, owner_cl, min_measurements
    )
