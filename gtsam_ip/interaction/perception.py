"""What the robot knows of the table, from its maps alone, in its base frame.

The closed loop never reads the simulator's ground truth to decide: every input of the
policies and the planners comes from here. :func:`estimate_scene` turns the pipeline's
state after a frame (its maps, their current poses and the frame's segments) and the head
camera's pose in the robot's base frame (``T_base_cam``, forward kinematics of the
measured joints) into a :class:`SceneEstimate`:

- the support: the static map's plane landmark that faces up in the base frame (the
  table), bounded by the extent of its accumulated inlier points (a rectangle of minimum
  area around their central ``support_extent_percentile`` range);
- the object hypotheses: every active non-static map that registered the frame and holds
  one of its segments (one that did not is where its object was, not where it is: left out
  unless ``lost_maps_act``; one holding no segment, unless ``unsegmented_maps_act``), its
  model cloud (the union of its keyframes' segment clouds) moved to the base frame at the
  map's latest pose, ``T_base_map = T_base_cam @ inv(T_map_cam)``, less the points the frame
  sees through (``carve_free_space``: where a model's objects moved apart between its
  keyframes, or its pose is off, part of it stands where the camera sees the table); and
  every cluster the static map registered in this frame that stands on the support (before
  any push the whole scene is one map, and its clusters above the table are what a push can
  separate), its cloud the frame's segment cloud;
- the frame's segment centroids (every cluster, for the potential field of the push
  direction) and which hypotheses touch (their clouds within ``touch_distance_m``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.geometry import inv_T, transform_points
from gtsam_ip.grasping.completion import solid_cloud
from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.proposals import object_proposals
from gtsam_ip.mapping.model import free_space_test
from gtsam_ip.robot.push import SupportRect

#: Kinds of :class:`Hypothesis`.
MAP = "map"
CLUSTER = "cluster"


@dataclass(frozen=True)
class Hypothesis:
    """One object hypothesis, in the robot's base frame.

    ``id`` is the map id for a map, ``"<static map>:s<segment>"`` for a cluster of the
    static map (valid for one frame: segment ids are per frame). ``segments`` are its
    segments in the frame; ``tracked`` whether the map registered the frame (its pose is
    current; a map that did not is a hypothesis only with ``lost_maps_act``); ``keyframes``
    its keyframe count (0 for a cluster).
    """

    id: str
    map_id: str
    kind: str
    points_base: np.ndarray
    segments: tuple[int, ...]
    keyframes: int = 0
    created_frame: int = 0
    tracked: bool = True
    T_base_map: np.ndarray | None = None  # noqa: N815 - maps only
    #: Its object proposals (:mod:`gtsam_ip.interaction.proposals`), each the volume the
    #: planners keep clear of (:func:`gtsam_ip.grasping.completion.solid_cloud` of the
    #: proposal's points), base frame; empty without a support.
    parts: tuple[np.ndarray, ...] = ()

    @property
    def solid_base(self) -> np.ndarray:
        """The whole volume (its parts'), or its points when it has no parts."""
        return np.vstack(self.parts) if self.parts else self.points_base

    @property
    def centroid_base(self) -> np.ndarray:
        return self.points_base.mean(axis=0)

    @property
    def estimated_objects(self) -> int:
        """How many objects the hypothesis may hold (its proposals, at least 1): the push
        budget counts them."""
        return max(1, len(self.parts))


@dataclass(frozen=True)
class SceneEstimate:
    """The table as the maps see it after one frame (module docstring)."""

    frame_index: int
    T_base_cam: np.ndarray  # noqa: N815
    support: SupportRect | None
    hypotheses: list[Hypothesis]
    #: Every cluster segment of the frame: segment id -> centroid (base frame).
    segment_centroids_base: dict[int, np.ndarray] = field(default_factory=dict)
    #: Pairs of hypothesis ids whose clouds touch.
    touching: frozenset[frozenset[str]] = frozenset()
    static_map: str | None = None
    #: The centre of the arm's reach (its first joint) in the base frame, when known.
    reach_centre_base: np.ndarray | None = None
    #: Object maps still active that did not register the frame or hold none of its
    #: segments (not hypotheses: their pose is stale), and the maps made on this frame:
    #: what the memory needs to tell a pushed keypoint-poor object's new map from a split.
    lost_maps: frozenset[str] = frozenset()
    new_maps: frozenset[str] = frozenset()

    def by_id(self, hypothesis_id: str) -> Hypothesis:
        for h in self.hypotheses:
            if h.id == hypothesis_id:
                return h
        raise KeyError(hypothesis_id)

    def neighbours(self, hypothesis_id: str) -> list[str]:
        """Ids of the hypotheses touching this one."""
        out = []
        for pair in self.touching:
            if hypothesis_id in pair:
                out += [h for h in pair if h != hypothesis_id]
        return sorted(out)

    def other_centroids(self, h: Hypothesis) -> np.ndarray:
        """(K, 3) centroids of the frame's cluster segments that are not ``h``'s, and of the
        other hypotheses not seen as a segment this frame."""
        out = [c for s, c in self.segment_centroids_base.items() if s not in h.segments]
        seen = set(self.segment_centroids_base)
        for other in self.hypotheses:
            if other.id != h.id and not (set(other.segments) & seen):
                out.append(other.centroid_base)
        return np.array(out, dtype=np.float64).reshape(-1, 3)


def estimate_scene(
    pipeline,
    T_base_cam: np.ndarray,  # noqa: N803
    config: InteractionConfig | None = None,
    exclude_maps: set[str] | frozenset[str] = frozenset(),
    reach_centre_base: np.ndarray | None = None,
) -> SceneEstimate:
    """The :class:`SceneEstimate` of the pipeline's latest frame (module docstring).

    ``pipeline`` is a :class:`gtsam_ip.pipeline.Pipeline` that has processed at least one
    frame; ``exclude_maps`` leaves maps out (e.g. the ones already grasped).
    """
    cfg = config or InteractionConfig()
    T_base_cam = np.asarray(T_base_cam, dtype=np.float64)  # noqa: N806
    meas = pipeline.last_measurements
    snap = pipeline.last_segments
    frame = -1 if meas is None else int(meas.frame_index)
    static = pipeline.maps.static()
    support = None
    if static is not None and static.T_map_cam_last is not None:
        T_base_map = T_base_cam @ inv_T(static.T_map_cam_last)  # noqa: N806
        support = support_from_map(static.map, T_base_map, cfg)

    owners: dict[int, list[str]] = {} if snap is None else dict(snap.registered_to)
    seen_through = None
    if cfg.carve_free_space and meas is not None and meas.frame is not None:
        seen_through = free_space_test(
            meas.frame.depth, meas.intrinsics, cfg.carve_margin_m, cfg.carve_window_px
        )
    hypotheses: list[Hypothesis] = []
    lost: set[str] = set()
    made: set[str] = set()
    for track in pipeline.maps.active():
        m = track.map
        if not m.static and track.created_frame == frame:
            made.add(m.id)
        if not m.static and m.id not in exclude_maps and m.frame_pose(frame) is None:
            lost.add(m.id)
        if m.static or m.id in exclude_maps or track.T_map_cam_last is None:
            continue
        points_map, _ = m.model_points()
        if len(points_map) < cfg.min_hypothesis_points:
            continue
        tracked = m.frame_pose(frame) is not None
        if not tracked and not cfg.lost_maps_act:
            continue
        segs = tuple(sorted(s for s, ks in owners.items() if m.id in ks))
        if tracked and not segs and snap is not None and not cfg.unsegmented_maps_act:
            lost.add(m.id)  # a pose no segment of the frame bears out
            continue
        T_cam_map = inv_T(track.T_map_cam_last)  # noqa: N806
        T_base_map = T_base_cam @ T_cam_map  # noqa: N806
        if tracked and seen_through is not None:
            points_map = points_map[~seen_through(transform_points(T_cam_map, points_map))]
            if len(points_map) < cfg.min_hypothesis_points:
                lost.add(m.id)  # the frame sees the table where its model stands
                continue
        hypotheses.append(
            Hypothesis(
                id=m.id,
                map_id=m.id,
                kind=MAP,
                points_base=transform_points(T_base_map, points_map),
                segments=segs,
                keyframes=len(m.keyframes),
                created_frame=track.created_frame,
                tracked=tracked,
                T_base_map=T_base_map,
            )
        )

    centroids: dict[int, np.ndarray] = {}
    if meas is not None:
        for s in meas.segments:
            if s.kind != "cluster":
                continue
            c = transform_points(T_base_cam, s.centroid_cam[None])[0]
            if support is not None and not _on_support(c, support, cfg):
                continue
            centroids[s.id] = c
            # Every cluster on the support, less what the object maps' models cover (below):
            # the static map's clusters, clusters no map holds (too few keypoints for the
            # maps, or not registered this frame), and what an object map's segment holds
            # beyond its model (an object that stayed, touching the one that moved).
            if static is None or s.id not in meas.segment_clouds:
                continue
            p_cam, _ = meas.segment_clouds[s.id]
            if len(p_cam) < cfg.min_hypothesis_points or support is None:
                continue
            hypotheses.append(
                Hypothesis(
                    id=f"{static.id}:s{s.id}",
                    map_id=static.id,
                    kind=CLUSTER,
                    points_base=transform_points(T_base_cam, p_cam),
                    segments=(s.id,),
                    created_frame=frame,
                )
            )
    hypotheses = _without_map_overlap(hypotheses, cfg)
    if support is not None:
        hypotheses = [
            dataclasses.replace(h, parts=_parts(h.points_base, support, T_base_cam[:3, 3], cfg))
            for h in hypotheses
        ]
    return SceneEstimate(
        frame_index=frame,
        T_base_cam=T_base_cam.copy(),
        support=support,
        hypotheses=hypotheses,
        segment_centroids_base=centroids,
        touching=_touching(hypotheses, cfg.touch_distance_m),
        static_map=None if static is None else static.id,
        reach_centre_base=reach_centre_base,
        lost_maps=frozenset(lost),
        new_maps=frozenset(made),
    )


def support_from_map(static_map, T_base_map: np.ndarray, cfg: InteractionConfig):  # noqa: N803
    """The support rectangle from the static map's most upward-facing plane landmark (its
    normal within ``support_max_tilt_rad`` of the base's z axis; the one with the most inlier
    points), None when it has none."""
    view = static_map.landmarks()
    best = None
    up = np.array([0.0, 0.0, 1.0])
    R, t = T_base_map[:3, :3], T_base_map[:3, 3]  # noqa: N806
    for pid, plane in zip(view.plane_ids, view.planes_map, strict=True):
        n_base = R @ plane[:3]
        if abs(n_base @ up) < math.cos(cfg.support_max_tilt_rad):
            continue
        points = transform_points(T_base_map, static_map.plane_points(int(pid)))
        if len(points) < 3 or (best is not None and len(points) <= len(best[1])):
            continue
        n = n_base if n_base @ up > 0 else -n_base
        d = plane[3] - plane[:3] @ (R.T @ t)  # the plane's offset in the base frame
        d = d if n_base @ up > 0 else -d
        best = (n, points, d)
    if best is None:
        return None
    n, points, d = best
    return _rectangle(n, points, d, cfg)


def _rectangle(n: np.ndarray, points: np.ndarray, d: float, cfg: InteractionConfig):
    """The minimum-area rectangle around the central part of ``points`` on the plane
    ``n . x + d = 0`` (n up)."""
    import cv2

    x_axis = np.cross([0.0, 1.0, 0.0], n)
    if np.linalg.norm(x_axis) < 1e-6:
        x_axis = np.cross([1.0, 0.0, 0.0], n)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(n, x_axis)
    origin = -d * n  # the plane's point closest to the base origin
    uv = (points - origin) @ np.column_stack([x_axis, y_axis])
    q = cfg.support_extent_percentile
    lo, hi = np.percentile(uv, [100 - q, q], axis=0)
    keep = np.all((uv >= lo) & (uv <= hi), axis=1)
    (cu, cv), (w, h), angle = cv2.minAreaRect(uv[keep].astype(np.float32))
    a = math.radians(angle)
    ax = x_axis * math.cos(a) + y_axis * math.sin(a)
    ay = np.cross(n, ax)
    T = np.eye(4)  # noqa: N806
    T[:3, 0], T[:3, 1], T[:3, 2] = ax, ay, n
    T[:3, 3] = origin + x_axis * cu + y_axis * cv
    size = (max(float(w), 1e-3), max(float(h), 1e-3))
    return SupportRect(T, size, thickness=cfg.support_thickness_m)


def _on_support(p_base: np.ndarray, support: SupportRect, cfg: InteractionConfig) -> bool:
    """A point above the support (within the heights of a tabletop object) and over it."""
    h = float(support.heights(p_base)[0])
    xy = support.to_plane(p_base)[0]
    half = np.array(support.size) / 2 + cfg.support_overhang_m
    return cfg.min_object_height_m <= h <= cfg.max_object_height_m and bool(
        np.all(np.abs(xy) <= half)
    )


def _parts(points: np.ndarray, support: SupportRect, camera: np.ndarray, cfg) -> tuple:
    """A hypothesis' object proposals, each completed to a volume: the proposals come from
    what the camera sees (the points with columns under them, not mirrored: a cluster's
    mirror image would fill the space between its objects); each proposal's own points are
    then completed by their mirror image."""
    visible = solid_cloud(points, support, camera, cfg.obstacle_spacing_m, mirror=False)
    masks = object_proposals(visible, support, cfg)
    if len(masks) == 1:
        return (solid_cloud(points, support, camera, cfg.obstacle_spacing_m),)
    _, nearest = cKDTree(visible).query(points)
    out = []
    for m in masks:
        own = points[m[nearest]]
        if len(own) >= 3:
            out.append(solid_cloud(own, support, camera, cfg.obstacle_spacing_m))
    return tuple(out)


def _without_map_overlap(hypotheses: list[Hypothesis], cfg: InteractionConfig) -> list[Hypothesis]:
    """Clusters less what an object map's model covers: the cluster of a map's own segment
    keeps what the map does not hold (objects still touching the one that moved), a
    static cluster holding a map's object (split off by its keypoints while its segment
    stayed with the static map) keeps the rest; a cluster left with too few points goes."""
    maps = [h for h in hypotheses if h.kind == MAP]
    if not maps:
        return hypotheses
    tree = cKDTree(np.vstack([h.points_base for h in maps]))
    out = []
    for h in hypotheses:
        if h.kind != CLUSTER:
            out.append(h)
            continue
        d, _ = tree.query(h.points_base, k=1, distance_upper_bound=cfg.touch_distance_m)
        keep = ~np.isfinite(d)
        if keep.sum() >= cfg.min_hypothesis_points:
            out.append(dataclasses.replace(h, points_base=h.points_base[keep]))
    return out


def _touching(hypotheses: list[Hypothesis], distance: float) -> frozenset[frozenset[str]]:
    trees = [cKDTree(h.points_base) for h in hypotheses]
    out = set()
    for i in range(len(hypotheses)):
        for j in range(i + 1, len(hypotheses)):
            d, _ = trees[j].query(hypotheses[i].points_base, k=1, distance_upper_bound=distance)
            if np.isfinite(d).any():
                out.add(frozenset((hypotheses[i].id, hypotheses[j].id)))
    return frozenset(out)
