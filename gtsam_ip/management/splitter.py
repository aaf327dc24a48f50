"""Splitting a map whose segments were matched but did not follow its motion (Algorithm 2).

A split ends the parent map and makes children with new ids: one that keeps the dominant
motion (the frame-based registration; its registered segments S_r) and one per group of
matched segments S_m that moved together. Matched segments are registered alone
(segment-based registration); segments whose motions agree within
``split_motion_agree_m`` / ``_rad`` form one group.

Two modes (``ManagementConfig.split_mode``):

- ``history`` (method.md decision 1): the parent's factor records are partitioned. A group
  takes the landmarks that are inliers of its segment-based registration (and not of the
  dominant motion), every landmark the frame did not see whose nearest landmark within
  ``split_landmark_radius_m`` went with it, the plane landmarks its segments registered to,
  copies of the past keyframes that observed them (their poses held by a ``split`` prior at
  the parent's estimate: until this frame the parts moved together), the parent's past
  trajectory, and the current frame as a new keyframe posed by its registration. The
  dominant child continues the parent's graph minus what the groups took (keyframes left
  without observations are dropped and their frames re-hung on the nearest kept keyframe).
  Past keyframe clouds are partitioned point by point with the same nearest-landmark rule
  (a plane segment's cloud goes with its plane). A matched segment that cannot be
  registered alone is left in the parent's child for now: the split of that segment waits
  for a frame where its motion can be found.
- ``plain`` (the paper's ``newMap``): the dominant child and one child of all matched
  segments start from the current frame only (map frames = this camera frame).

The static map's child that holds the parent's support plane (its plane landmark with the
most inlier points) is static; without one, the dominant child is.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, P, X
from scipy.spatial import cKDTree

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T, pose_delta, transform_points
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.mapping.factors import PLANE, POINT, POSE_PRIOR, FactorRecord
from gtsam_ip.mapping.ids import LandmarkIds
from gtsam_ip.mapping.object_map import MapState, ObjectMap, TrajectoryRecord
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.matching import PointMatches
from gtsam_ip.registration.register import register_at_pose, register_segments
from gtsam_ip.registration.types import RegistrationResult

log = logging.getLogger(__name__)

#: Label of the dominant side in landmark and point partitions (groups are 0, 1, ...).
DOMINANT = -1


@dataclass
class MovedGroup:
    """Matched segments that moved together, and what moved with them."""

    segments: list[int]
    #: Segment-based registration of the group (None in plain mode).
    registration: RegistrationResult | None
    point_landmarks: set[int] = field(default_factory=set)  # observed moved (inliers)
    plane_landmarks: set[int] = field(default_factory=set)
    #: What the split's tests measured for the group (``plan_split``'s ``judge``).
    tests: dict = field(default_factory=dict)


@dataclass
class SplitPlan:
    """What a split of one map on one frame will do (before anything changes)."""

    parent_id: str
    dominant: RegistrationResult  # the frame-based registration (its dominant motion)
    registered: list[int]  # S_r
    groups: list[MovedGroup]
    deferred: list[int]  # matched segments that could not be registered alone
    mode: str
    #: Matched segments that do not split (their own motion equals the dominant one within
    #: the split's minimum motion, or the split's tests rejected it): one record each, with
    #: ``segments``, ``displacement_m``, ``rotation_rad`` and what the tests measured.
    stationary: list[dict] = field(default_factory=list)

    @property
    def splits(self) -> bool:
        return bool(self.groups)


@dataclass
class SplitChild:
    """One map a split made."""

    map: ObjectMap
    role: str  # "dominant" or "moved"
    segments: list[int]
    T_map_cam: np.ndarray  # noqa: N815 - the current frame's pose in the child
    keyframe: bool  # whether the current frame is a keyframe of the child
    registration: RegistrationResult | None  # the current frame's registration to the child


def plan_split(
    meas: FrameMeasurements,
    parent: ObjectMap,
    registration: RegistrationResult,
    matches: PointMatches,
    registered: set[int],
    matched: set[int],
    config: ManagementConfig,
    reg_config: RegistrationConfig,
    seed: int,
    judge: Callable[[list[int], RegistrationResult], dict] | None = None,
    camera_moving: bool = False,
    T_map_still: np.ndarray | None = None,  # noqa: N803
    alone: Mapping[int, RegistrationResult] | None = None,
) -> SplitPlan:
    """Register the matched segments alone and group them by motion (module docstring).

    ``judge(segments, own_registration)``, when given, tests a group that moved beyond the
    minimum motion (the split's significance and confirmation tests) and returns what it
    measured, with ``split`` true when the group splits off.

    ``camera_moving``: the camera moved between the map's latest frame and this one, so no
    group splits off unless it held still where that frame saw it (``T_map_still``, the
    latest frame's pose; None: none may). A matched segment whose keypoints are not where
    that pose puts them is rejected (``camera moving``) without being registered alone.

    ``alone``: segments already registered alone exactly as here (the same landmarks,
    unexplained matches and seed: the division by motion's), taken instead of again."""
    if config.split_mode == "plain":
        return SplitPlan(
            parent.id,
            registration,
            sorted(registered),
            [MovedGroup(sorted(matched), None)],
            [],
            "plain",
        )
    view = parent.landmarks()
    # A matched segment is registered on its correspondences that the dominant motion does
    # not explain: a segment holding a moved object and a still one (touching) then gives
    # the moved object's motion, not the still one's.
    unexplained = matches.subset(~np.isin(matches.meas_idx, registration.inlier_points))
    posed: list[tuple[int, RegistrationResult]] = []
    deferred = []
    stationary: list[dict] = []
    for s in sorted(matched):
        if camera_moving and (
            T_map_still is None
            or not register_at_pose(
                meas, view, T_map_still, reg_config, matches=unexplained, segment_ids=[s]
            ).success
        ):
            stationary.append({"segments": [s], "test": "camera moving"})
            continue
        r = None if alone is None else alone.get(s)
        if r is None:
            r = register_segments(meas, view, [s], reg_config, seed=seed, matches=unexplained)
        if r.success:
            posed.append((s, r))
        else:
            deferred.append(s)
            log.info(
                "frame %d, map %s: matched segment %d not registered alone (%s); split deferred",
                meas.frame_index,
                parent.id,
                s,
                r.reason,
            )
    # Greedy grouping, strongest registration first.
    posed.sort(key=lambda sr: (-len(sr[1].inlier_points), sr[0]))
    clusters: list[list[tuple[int, RegistrationResult]]] = []
    for s, r in posed:
        for cluster in clusters:
            dt, dr = pose_delta(cluster[0][1].T_map_cam, r.T_map_cam)
            if dt <= config.split_motion_agree_m and dr <= config.split_motion_agree_rad:
                cluster.append((s, r))
                break
        else:
            clusters.append([(s, r)])
    dominant_points = set(np.asarray(registration.inlier_point_landmarks).tolist())
    dominant_planes = set(np.asarray(registration.inlier_plane_landmarks).tolist())

    def motion(cluster):
        segs = sorted(s for s, _ in cluster)
        r = cluster[0][1]
        if len(segs) > 1:
            joint = register_segments(meas, view, segs, reg_config, seed=seed, matches=unexplained)
            r = joint if joint.success else r
        shift, turn, big = moved_apart(meas, registration, r, config)
        moved = {
            "segments": segs,
            "displacement_m": round(shift, 4),
            "rotation_rad": round(turn, 4),
        }
        return segs, r, moved, big

    groups = []
    for cluster in clusters:
        segs, r, moved, big = motion(cluster)
        if not big:
            # The segments' own motion is the dominant one up to noise (a poorly registered
            # frame, not a push): nothing moved apart.
            stationary.append({**moved, "test": "minimum motion"})
            continue
        verdict = judge(segs, r) if judge is not None else {"split": True}
        if not verdict["split"] and len(cluster) > 1:
            # Segments that moved alike as the keypoints see it need not all have moved: a
            # plain table registered on the few points of a box pushed across it. The ones
            # the split's tests confirm alone move on together.
            alone = [sr for sr in cluster if judge([sr[0]], sr[1])["split"]]
            if alone and len(alone) < len(cluster):
                kept = {s for s, _ in alone}
                rest = sorted(set(segs) - kept)
                stationary.append({**moved, "segments": rest, **_tests(verdict)})
                segs, r, moved, big = motion(alone)
                verdict = judge(segs, r) if big else {"split": False, "test": "minimum motion"}
        tests = _tests(verdict)
        if not verdict["split"]:
            stationary.append({**moved, **tests})
            continue
        groups.append(
            MovedGroup(
                segs,
                r,
                set(np.asarray(r.inlier_point_landmarks).tolist()) - dominant_points,
                set(np.asarray(r.inlier_plane_landmarks).tolist()) - dominant_planes,
                {**moved, **tests},
            )
        )
    # A landmark two groups claim stays with the first (the better registered).
    taken: set[int] = set()
    for g in groups:
        g.point_landmarks -= taken
        taken |= g.point_landmarks
    taken_planes: set[int] = set()
    for g in groups:
        g.plane_landmarks -= taken_planes
        taken_planes |= g.plane_landmarks
    groups = [g for g in groups if g.point_landmarks or g.plane_landmarks]
    plan = SplitPlan(
        parent.id, registration, sorted(registered), groups, deferred, "history", stationary
    )
    if parent.static:
        plan = _static_keeps_support_plane(plan, meas, parent, config)
    return plan


def _tests(verdict: dict) -> dict:
    return {k: v for k, v in verdict.items() if k != "split"}


def _static_keeps_support_plane(
    plan: SplitPlan, meas: FrameMeasurements, parent: ObjectMap, config: ManagementConfig
) -> SplitPlan:
    """The static map's dominant side is the one that holds its support plane's segment.

    Inlier counts choose the frame-based registration's motion, so when a pushed object
    carries more keypoints than the table, the "dominant" motion is the object's, and the
    table's segment is matched (an in-plane push even keeps the table plane an inlier). Then
    the group of the table's segment becomes the dominant side, and the registered segments
    a moved group with the frame-based registration.
    """
    plane = support_plane(parent, config.support_plane_min_points)
    if plane is None:
        return plan
    for gi, g in enumerate(plan.groups):
        r = g.registration
        segs = {
            meas.planes[int(i)].segment
            for i, j in zip(r.inlier_planes, r.inlier_plane_landmarks, strict=True)
            if int(j) == plane
        }
        if not segs & set(g.segments):
            continue
        old = plan.dominant
        g_points = set(np.asarray(r.inlier_point_landmarks).tolist())
        g_planes = set(np.asarray(r.inlier_plane_landmarks).tolist())
        was_dominant = MovedGroup(
            list(plan.registered),
            old,
            set(np.asarray(old.inlier_point_landmarks).tolist()) - g_points,
            set(np.asarray(old.inlier_plane_landmarks).tolist()) - g_planes,
            {**g.tests, "support_plane_swap": True},
        )
        others = [h for k, h in enumerate(plan.groups) if k != gi]
        for h in others:
            h.point_landmarks -= g_points
            h.plane_landmarks -= g_planes
        log.info(
            "frame %d, map %s: the support plane's segment moved with segments %s: they stay "
            "static, segments %s move",
            meas.frame_index,
            parent.id,
            g.segments,
            plan.registered,
        )
        groups = [was_dominant, *others]
        groups = [h for h in groups if h.point_landmarks or h.plane_landmarks]
        return SplitPlan(
            plan.parent_id, r, list(g.segments), groups, plan.deferred, plan.mode, plan.stationary
        )
    return plan


def motion_difference(
    meas: FrameMeasurements, dominant: RegistrationResult, own: RegistrationResult
) -> tuple[float, float, float]:
    """How far apart two registrations of one frame put a segment: the displacement (m) of
    the centroid of ``own``'s inlier points between the two poses, the rotation (rad) of
    ``inv(T_dominant) @ T_own``, and the centroid's depth (m)."""
    p = meas.points.p_cam[np.asarray(own.inlier_points, dtype=np.int64)]
    c = p.mean(axis=0) if len(p) else np.zeros(3)
    a = transform_points(dominant.T_map_cam, c[None])[0]
    b = transform_points(own.T_map_cam, c[None])[0]
    _, turn = pose_delta(dominant.T_map_cam, own.T_map_cam)
    return float(np.linalg.norm(a - b)), float(turn), float(abs(c[2]))


def moved_apart(
    meas: FrameMeasurements,
    dominant: RegistrationResult,
    own: RegistrationResult,
    config: ManagementConfig,
) -> tuple[float, float, bool]:
    """:func:`motion_difference`'s displacement and rotation, and whether they exceed the
    split's minimum motion (``split_min_displacement_m``, growing with depth squared like
    the registration's inlier threshold, or ``split_min_rotation_rad``)."""
    shift, turn, depth = motion_difference(meas, dominant, own)
    min_shift = config.split_min_displacement_m * max(1.0, depth**2)
    return shift, turn, shift >= min_shift or turn >= config.split_min_rotation_rad


def execute_split(
    plan: SplitPlan,
    meas: FrameMeasurements,
    parent: ObjectMap,
    new_id: Callable[[], str],
    ids: LandmarkIds,
    novel: dict[int, list[int]],
    foreign_points: set[int],
    config: ManagementConfig,
) -> list[SplitChild]:
    """Make the children of ``plan`` (the dominant one first).

    ``novel`` maps a group index (or :data:`DOMINANT`) to the novel segments assigned to that
    half; ``foreign_points`` are point measurements matched to other maps (never added).
    The dominant side takes the frame as a keyframe when the parent's keyframe policy says
    so for its pose (or novel segments join it); a moved side always does.
    """
    if not plan.splits:
        raise ValueError(f"map {parent.id}: the split plan moves nothing")
    if plan.mode == "plain":
        children = _plain_children(plan, meas, parent, new_id, ids, novel, foreign_points)
    else:
        dominant_keyframe = parent.is_new_keyframe(plan.dominant.T_map_cam)
        children = _history_children(
            plan, meas, parent, new_id, ids, novel, foreign_points, dominant_keyframe, config
        )
    if parent.static:
        _assign_static(meas, parent, plan, children, config)
    for c in children:
        c.map.validate()
    return children


# ---------------------------------------------------------------------- plain
def _plain_children(plan, meas, parent, new_id, ids, novel, foreign):
    moved_segments = plan.groups[0].segments
    matched_here = _points_in_segments(meas, moved_segments)
    out = []
    for role, segs, exclude in (
        (
            "dominant",
            plan.registered + novel.get(DOMINANT, []),
            foreign | matched_here,
        ),
        (
            "moved",
            moved_segments + novel.get(0, []),
            foreign | set(np.asarray(plan.dominant.inlier_points).tolist()),
        ),
    ):
        m = ObjectMap(new_id(), parent.config, parent=parent.id, static=False, ids=ids)
        m.initialize(meas, segment_ids=sorted(set(segs)), exclude_points=exclude)
        out.append(SplitChild(m, role, sorted(set(segs)), np.eye(4), True, None))
    return out


# ---------------------------------------------------------------------- history
def _history_children(
    plan, meas, parent, new_id, ids, novel, foreign, dominant_keyframe, config
) -> list[SplitChild]:
    state = parent.export_state()
    view = parent.landmarks()
    labels = _label_landmarks(state, view, plan, config)  # landmark id -> DOMINANT or group
    plane_labels = {j: DOMINANT for j in state.plane_ids}
    for gi, g in enumerate(plan.groups):
        for j in g.plane_landmarks:
            plane_labels[j] = gi
    point_tree = _LabelledPoints.of_landmarks(view, labels)
    # The current frame's measurements, labelled by the registrations that explain them.
    meas_labels = _measurement_labels(meas, plan)

    children = []
    for gi in [DOMINANT, *range(len(plan.groups))]:
        keep_points = {j for j, lab in labels.items() if lab == gi}
        keep_planes = {j for j, lab in plane_labels.items() if lab == gi}
        child_state = _sub_state(
            state,
            new_id(),
            keep_points,
            keep_planes,
            point_tree,
            gi,
            plane_labels,
            split_prior_sigma=None if gi == DOMINANT else config.split_keyframe_prior_sigma,
            gauge_sigma=parent.config.first_pose_prior_sigma,
            radius=config.split_landmark_radius_m,
            prior_sigma=config.split_keyframe_prior_sigma,
            min_keyframe_support=config.split_min_keyframe_support,
        )
        child = ObjectMap.from_state(child_state, ids)
        if gi == DOMINANT:
            reg, segs, want_kf = plan.dominant, plan.registered, dominant_keyframe
        else:
            g = plan.groups[gi]
            reg, segs, want_kf = g.registration, g.segments, True
        extra = novel.get(gi, [])
        want_kf = want_kf or bool(extra)
        segs_all = sorted(set(segs) | set(extra))
        reg_child = _restrict(reg, keep_points, keep_planes)
        exclude = foreign | {i for i, lab in meas_labels.items() if lab != gi}
        if want_kf and segs_all:
            clouds = _current_clouds(meas, segs_all, meas_labels, gi)
            child.add_keyframe(
                meas, reg_child, segment_ids=segs_all, exclude_points=exclude, clouds=clouds
            )
        else:
            child.record_frame(meas.frame_index, meas.timestamp_ns, reg.T_map_cam)
        children.append(
            SplitChild(
                child,
                "dominant" if gi == DOMINANT else "moved",
                segs_all,
                np.array(reg.T_map_cam),
                bool(want_kf and segs_all),
                reg_child,
            )
        )
    return children


def _label_landmarks(state: MapState, view, plan: SplitPlan, config) -> dict[int, int]:
    """Every point landmark of the parent: DOMINANT or the group index it moves with."""
    labels = {int(j): DOMINANT for j in view.point_ids}
    observed = {}
    for gi, g in enumerate(plan.groups):
        for j in g.point_landmarks:
            labels[j] = gi
            observed[j] = gi
    for j in np.asarray(plan.dominant.inlier_point_landmarks).tolist():
        observed.setdefault(int(j), DOMINANT)
    # Landmarks first seen on a plane segment (the table's texture) stay with the plane.
    on_planes = set()
    for kf in state.keyframes:
        for seg, planes in kf.plane_landmarks.items():
            if len(planes) and seg in kf.point_landmarks:
                on_planes.update(kf.point_landmarks[seg].tolist())
    unseen = [j for j in labels if j not in observed and j not in on_planes]
    if not unseen or config.split_landmark_radius_m <= 0:
        return labels
    row = {int(j): i for i, j in enumerate(view.point_ids)}
    anchors = np.array(sorted(observed), dtype=np.int64)
    if len(anchors) == 0:
        return labels
    tree = cKDTree(view.p_map[[row[j] for j in anchors]])
    d, k = tree.query(view.p_map[[row[j] for j in unseen]], distance_upper_bound=np.inf)
    for j, dist, nearest in zip(unseen, np.atleast_1d(d), np.atleast_1d(k), strict=True):
        lab = observed[int(anchors[nearest])]
        if lab != DOMINANT and dist <= config.split_landmark_radius_m:
            labels[j] = lab
    return labels


def _measurement_labels(meas: FrameMeasurements, plan: SplitPlan) -> dict[int, int]:
    """Point measurement index -> the side whose registration has it as an inlier."""
    out = {int(i): DOMINANT for i in np.asarray(plan.dominant.inlier_points).tolist()}
    for gi, g in enumerate(plan.groups):
        if g.registration is not None:
            for i in np.asarray(g.registration.inlier_points).tolist():
                out.setdefault(int(i), gi)
    return out


@dataclass
class _LabelledPoints:
    """Positions with labels, for the nearest-labelled-point rule."""

    tree: cKDTree | None
    labels: np.ndarray

    @classmethod
    def of_landmarks(cls, view, labels: dict[int, int]) -> _LabelledPoints:
        if len(view.point_ids) == 0:
            return cls(None, np.zeros(0, np.int64))
        lab = np.array([labels[int(j)] for j in view.point_ids], dtype=np.int64)
        return cls(cKDTree(view.p_map), lab)

    def label(self, points: np.ndarray, radius: float, default: int) -> np.ndarray:
        """The label of each point's nearest labelled point within ``radius``, else
        ``default``."""
        out = np.full(len(points), default, np.int64)
        if self.tree is None or len(points) == 0:
            return out
        d, k = self.tree.query(points, distance_upper_bound=radius)
        near = np.isfinite(d)
        out[near] = self.labels[k[near]]
        return out


def _sub_state(
    state: MapState,
    map_id: str,
    keep_points: set[int],
    keep_planes: set[int],
    point_tree: _LabelledPoints,
    label: int,
    plane_labels: dict[int, int],
    split_prior_sigma: float | None,
    gauge_sigma: float,
    radius: float,
    prior_sigma: float,
    min_keyframe_support: int,
) -> MapState:
    """The part of ``state`` that holds ``keep_points`` / ``keep_planes`` (module docstring)."""
    observing: set[int] = set()
    support: dict[int, int] = {}  # keyframe -> how firmly its kept observations hold it
    records = []
    for r in state.factors:
        if r.kind == POINT and r.landmark in keep_points:
            observing.add(r.keyframe)
            support[r.keyframe] = support.get(r.keyframe, 0) + 1
        elif r.kind == PLANE and r.landmark in keep_planes:
            observing.add(r.keyframe)
            support[r.keyframe] = support.get(r.keyframe, 0) + 3
    for r in state.factors:
        if r.kind == POINT and r.landmark not in keep_points:
            continue
        if r.kind == PLANE and r.landmark not in keep_planes:
            continue
        if r.keyframe not in observing:
            continue
        if r.kind == POSE_PRIOR and split_prior_sigma is not None and r.role != "gauge":
            continue  # replaced by the split priors below
        records.append(r.copy())
    values = state.values
    kept = [kf for kf in state.keyframes if kf.number in observing]
    if split_prior_sigma is not None:
        for kf in kept:
            records.append(
                FactorRecord(
                    POSE_PRIOR,
                    kf.number,
                    measured=values.atPose3(X(kf.number)).matrix(),
                    noise=np.full(6, split_prior_sigma),
                    role="split",
                )
            )
    else:
        # A keyframe left with few observations (its other landmarks moved away) is held
        # where the parent's graph put it, else the child's graph is underdetermined.
        for kf in kept:
            if support.get(kf.number, 0) < min_keyframe_support:
                records.append(
                    FactorRecord(
                        POSE_PRIOR,
                        kf.number,
                        measured=values.atPose3(X(kf.number)).matrix(),
                        noise=np.full(6, prior_sigma),
                        role="split",
                    )
                )
    if (
        kept
        and not any(r.kind == POSE_PRIOR and r.role == "gauge" for r in records)
        and (split_prior_sigma is None)
    ):
        # The gauge keyframe left: hold the earliest kept one where it is.
        first = kept[0].number
        records.insert(
            0,
            FactorRecord(
                POSE_PRIOR,
                first,
                measured=values.atPose3(X(first)).matrix(),
                noise=np.full(6, gauge_sigma),
                role="gauge",
            ),
        )
    new_values = gtsam.Values()
    for kf in kept:
        new_values.insert(X(kf.number), values.atPose3(X(kf.number)))
    for j in sorted(keep_points):
        new_values.insert(L(j), values.atPoint3(L(j)))
    for j in sorted(keep_planes):
        new_values.insert(P(j), values.atOrientedPlane3(P(j)))

    keyframes = []
    for kf in kept:
        kf = kf.copy()
        T_map_kf = values.atPose3(X(kf.number)).matrix()  # noqa: N806
        kf.point_landmarks = {
            s: v[np.isin(v, list(keep_points))] for s, v in kf.point_landmarks.items()
        }
        clouds = {}
        for s, (p_cam, rgb) in kf.segment_clouds.items():
            planes_here = kf.plane_landmarks.get(s, np.zeros(0, np.int64))
            if len(planes_here):  # a plane segment's cloud goes with its plane
                if any(plane_labels.get(int(j)) == label for j in planes_here):
                    clouds[s] = (p_cam, rgb)
                continue
            lab = point_tree.label(transform_points(T_map_kf, p_cam), radius, DOMINANT)
            sel = lab == label
            if sel.any():
                clouds[s] = (p_cam[sel], rgb[sel])
        kf.plane_landmarks = {
            s: v[np.isin(v, list(keep_planes))] for s, v in kf.plane_landmarks.items()
        }
        kf.segment_clouds = clouds
        keyframes.append(kf)

    kept_numbers = [kf.number for kf in kept]
    kept_frames = np.array([kf.frame_index for kf in kept])
    dropped_frames = {kf.frame_index for kf in state.keyframes if kf.number not in observing}
    trajectory = []
    for r in state.trajectory:
        if r.keyframe in observing:
            trajectory.append(dataclasses.replace(r, T_kf_cam=r.T_kf_cam.copy()))
            continue
        if r.frame_index in dropped_frames:
            continue  # a keyframe that saw none of this part: no evidence of its pose
        # Re-hang the frame on the kept keyframe nearest in frame index, same absolute pose.
        T_map_cam = values.atPose3(X(r.keyframe)).matrix() @ r.T_kf_cam  # noqa: N806
        k = kept_numbers[int(np.argmin(np.abs(kept_frames - r.frame_index)))]
        T_kf_cam = inv_T(values.atPose3(X(k)).matrix()) @ T_map_cam  # noqa: N806
        trajectory.append(TrajectoryRecord(r.frame_index, r.timestamp_ns, k, T_kf_cam))

    return MapState(
        map_id=map_id,
        parent=state.map_id,
        static=False,
        config=state.config,
        factors=records,
        values=new_values,
        keyframes=keyframes,
        descriptors={j: state.descriptors[j].copy() for j in keep_points},
        point_colors={j: state.point_colors[j].copy() for j in keep_points},
        point_num_observations={j: state.point_num_observations[j] for j in keep_points},
        plane_ids=[j for j in state.plane_ids if j in keep_planes],
        plane_points={j: list(state.plane_points[j]) for j in state.plane_ids if j in keep_planes},
        trajectory=trajectory,
        next_point_id=state.next_point_id,
        next_plane_id=state.next_plane_id,
        next_keyframe=state.next_keyframe,
        stats={},
    )


def _current_clouds(
    meas: FrameMeasurements,
    segments: list[int],
    meas_labels: dict[int, int],
    label: int,
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The current frame's clouds of ``segments``, minus the points nearer to measurements
    another side explains than to this side's (a touching neighbour in one segment),
    however far the nearest measurement is: a point with no measurement near it goes with
    the side of its nearest one, not with this side by default (before, a moved object's
    map took the patches of a touching neighbour that no keypoint covered)."""
    idx = np.array(sorted(meas_labels), dtype=np.int64)
    lab = np.array([meas_labels[int(i)] for i in idx], dtype=np.int64)
    tree = _LabelledPoints(cKDTree(meas.points.p_cam[idx]) if len(idx) else None, lab)
    out = {}
    for s in segments:
        cloud = meas.segment_clouds.get(int(s))
        if cloud is None:
            continue
        p_cam, rgb = cloud
        seg = meas.segment_by_id(int(s))
        if seg.kind == "plane":
            out[int(s)] = (p_cam, rgb)
            continue
        sel = tree.label(p_cam, np.inf, label) == label
        out[int(s)] = (p_cam[sel], rgb[sel])
    return out


def _restrict(
    reg: RegistrationResult, keep_points: set[int], keep_planes: set[int]
) -> RegistrationResult:
    """``reg`` with only the inliers whose landmarks are kept."""
    pts = np.isin(reg.inlier_point_landmarks, list(keep_points))
    pls = np.isin(reg.inlier_plane_landmarks, list(keep_planes))
    return dataclasses.replace(
        reg,
        inlier_points=np.asarray(reg.inlier_points)[pts],
        inlier_point_landmarks=np.asarray(reg.inlier_point_landmarks)[pts],
        inlier_planes=np.asarray(reg.inlier_planes)[pls],
        inlier_plane_landmarks=np.asarray(reg.inlier_plane_landmarks)[pls],
    )


def _points_in_segments(meas: FrameMeasurements, segments: list[int]) -> set[int]:
    return set(np.flatnonzero(np.isin(meas.points.segment, segments)).tolist())


# ---------------------------------------------------------------------- static
def support_plane(m: ObjectMap, min_points: int) -> int | None:
    """The map's plane landmark with the most accumulated inlier points (the table)."""
    best, best_n = None, min_points - 1
    for j in m.plane_landmark_ids().tolist():
        n = len(m.plane_points(j))
        if n > best_n:
            best, best_n = int(j), n
    return best


def _assign_static(
    meas: FrameMeasurements,
    parent: ObjectMap,
    plan: SplitPlan,
    children: list[SplitChild],
    config: ManagementConfig,
) -> None:
    plane = support_plane(parent, config.support_plane_min_points)
    chosen = children[0]  # the dominant child
    if plane is not None:
        if plan.mode == "history":
            holder = [c for c in children if plane in set(c.map.plane_landmark_ids().tolist())]
        else:
            # Plain children have new plane ids: find the half whose segments held the plane
            # segment registered to the support plane.
            segs = {
                meas.planes[int(i)].segment
                for i, j in zip(
                    plan.dominant.inlier_planes, plan.dominant.inlier_plane_landmarks, strict=True
                )
                if int(j) == plane
            }
            holder = [c for c in children if segs & set(c.segments)]
        if holder:
            chosen = holder[0]
    chosen.map.static = True
