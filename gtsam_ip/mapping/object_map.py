"""One rigid-body hypothesis: a GTSAM factor graph of keyframe poses, points and planes.

Frames and keys
---------------
- The map frame is the camera frame of the map's first keyframe: ``X(0)`` is the identity,
  held by a tight prior (the gauge).
- ``X(k)``: pose ``T_map_cam`` of keyframe k (Pose3); ``L(j)``: point landmark j in the map
  frame (Point3); ``P(j)``: plane landmark j in the map frame (OrientedPlane3,
  ``n . x + d = 0``).
- Point observations are virtual-stereo ``GenericStereoFactor3D`` factors with the
  depth-dependent covariance of :mod:`gtsam_ip.mapping.noise_models`, Huber-wrapped; plane
  observations are ``OrientedPlane3Factor`` factors, gated (GTSAM takes no robust kernel on
  them).

Which measurements a keyframe adds
----------------------------------
``initialize`` and ``add_keyframe`` take ``segment_ids``: only measurements of those
segments are used (None: every non-ignored segment of the frame). Of those, registration
inliers become observations of their landmarks and every other measurement becomes a new
landmark. Segment classification therefore passes the segments it found registered plus
the novel segments it assigns to this map, and nothing else changes.

Descriptors
-----------
A point landmark keeps at most ``max_descriptors_per_landmark`` descriptors. With the
default ``"diverse"`` policy a full set takes the new descriptor and then drops the older
member of the closest pair, so near-duplicates give way to the newest view while distinct
appearances (other sides of a pushed object) survive; ``"recent"`` keeps the newest.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, P, X

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T, normalize_plane, transform_points
from gtsam_ip.mapping import model as model_lib
from gtsam_ip.mapping import noise_models
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.factors import PLANE, POINT, POSE_PRIOR, FactorRecord, pose3
from gtsam_ip.mapping.ids import LandmarkIds
from gtsam_ip.mapping.keyframe import Keyframe, KeyframePolicy
from gtsam_ip.registration.types import LandmarkView, RegistrationResult
from gtsam_ip.types import Intrinsics

log = logging.getLogger(__name__)


@dataclass
class TrajectoryRecord:
    """A registered frame, stored relative to a keyframe so it follows that keyframe's pose."""

    frame_index: int
    timestamp_ns: int
    keyframe: int
    T_kf_cam: np.ndarray  # noqa: N815 - frame notation


@dataclass
class MapState:
    """Everything a map holds; persistence writes it and a splitter may build one.

    ``factors`` are the map's factor records, in graph order (the GTSAM graph is built from
    them); ``values`` is complete (plane values included); ``descriptors`` maps point landmark
    id to its ``(n, 128)`` float32 descriptors, oldest first; ``plane_points`` maps plane
    landmark id to ``(keyframe, (M, 3) points_cam)``. ``next_point_id`` / ``next_plane_id``
    are the landmark id allocator's counters when the state was taken.
    """

    map_id: str
    parent: str | None
    static: bool
    config: MapConfig
    factors: list[FactorRecord]
    values: gtsam.Values
    keyframes: list[Keyframe]
    descriptors: dict[int, np.ndarray]
    point_colors: dict[int, np.ndarray]
    point_num_observations: dict[int, int]
    plane_ids: list[int]
    plane_points: dict[int, list[tuple[int, np.ndarray]]]
    trajectory: list[TrajectoryRecord]
    next_point_id: int
    next_plane_id: int
    next_keyframe: int
    stats: dict[str, int] = field(default_factory=dict)


def stack_descriptors(
    descriptors: dict[int, np.ndarray], ids: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The landmarks' descriptor sets stacked in the order of ``ids``: ``(K, 128)`` float32
    and the ``(K,)`` row in ``ids`` that owns each descriptor."""
    if len(ids) == 0:
        return np.zeros((0, 128), np.float32), np.zeros(0, np.int64)
    descs = [descriptors[int(j)] for j in ids]
    counts = np.array([len(d) for d in descs], dtype=np.int64)
    owner = np.repeat(np.arange(len(ids), dtype=np.int64), counts)
    return np.vstack(descs).astype(np.float32), owner


def plane_angle_and_offset(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Angle (rad) between the oriented normals of two normalised planes and |d_a - d_b|."""
    cos = float(np.clip(np.dot(a[:3], b[:3]), -1.0, 1.0))
    return float(np.arccos(cos)), abs(float(a[3] - b[3]))


class ObjectMap:
    """A sparse point-plane SLAM map of one rigid body (or the static scene)."""

    def __init__(
        self,
        map_id: str,
        config: MapConfig = MapConfig(),  # noqa: B008 - frozen, immutable default
        parent: str | None = None,
        static: bool = False,
        ids: LandmarkIds | None = None,
    ):
        self.id = map_id
        self.parent = parent
        self.static = static
        self.config = config
        self.keyframes: list[Keyframe] = []
        self._policy = KeyframePolicy(config.keyframe_translation_m, config.keyframe_rotation_rad)
        #: Landmark id allocator; the maps of one run share one, so ids are unique across maps.
        self.ids = ids if ids is not None else LandmarkIds()
        self._factors: list[FactorRecord] = []
        self._graph = gtsam.NonlinearFactorGraph()  # built from _factors, in the same order
        self._values = gtsam.Values()
        self._descriptors: dict[int, np.ndarray] = {}
        self._point_colors: dict[int, np.ndarray] = {}
        self._point_num_obs: dict[int, int] = {}
        self._plane_ids: list[int] = []
        self._plane_points: dict[int, list[tuple[int, np.ndarray]]] = {}
        self._trajectory: dict[int, TrajectoryRecord] = {}
        self._next_keyframe = 0
        self._stats: Counter[str] = Counter()
        self._view: LandmarkView | None = None
        self._calibrations: dict[Intrinsics, gtsam.Cal3_S2Stereo] = {}
        # ISAM2 state: the solver and what it has not seen yet.
        self._isam: gtsam.ISAM2 | None = None
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._marginals: gtsam.Marginals | None = None  # batch marginals, built on demand

    # ------------------------------------------------------------------ building
    def initialize(
        self,
        meas: FrameMeasurements,
        segment_ids: Iterable[int] | None = None,
        exclude_points: Iterable[int] | None = None,
        clouds: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> None:
        """Make ``meas`` the first keyframe: X(0) = identity (prior), all its landmarks new.

        Only the measurements of ``segment_ids`` are used (None: every non-ignored segment),
        minus the point measurements listed in ``exclude_points`` (indices into
        ``meas.points``, e.g. points of a segment that belong to another map). ``clouds``
        replaces the segments' model clouds (``meas.segment_clouds``), e.g. with the part of
        a segment that belongs to this map.
        """
        if self.keyframes:
            raise RuntimeError(f"map {self.id}: already initialised")
        allowed = self._allowed_segments(meas, segment_ids)
        planes = self._plane_measurements(meas, allowed)
        k = self._new_keyframe_variable(np.eye(4))
        self._add_pose_prior(k, np.eye(4), self.config.first_pose_prior_sigma, "gauge")
        self._add_measurements(
            meas, k, np.eye(4), allowed, planes, {}, {}, _as_set(exclude_points), clouds
        )
        log.debug("map %s: initialised from frame %d", self.id, meas.frame_index)

    def is_new_keyframe(self, T_map_cam: np.ndarray) -> bool:  # noqa: N803
        """True when ``T_map_cam`` is beyond the keyframe thresholds from the latest keyframe
        (``keyframe_reference: latest``) or from every keyframe (``nearest``)."""
        T = np.asarray(T_map_cam)  # noqa: N806
        if self.config.keyframe_reference == "latest" or not self.keyframes:
            return self._policy.is_new_keyframe(self.latest_keyframe_pose(), T)
        return self._policy.is_new_among(list(self.keyframe_poses().values()), T)

    def add_keyframe(
        self,
        meas: FrameMeasurements,
        registration: RegistrationResult,
        segment_ids: Iterable[int] | None = None,
        exclude_points: Iterable[int] | None = None,
        clouds: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
        clouds_only: Iterable[int] | None = None,
    ) -> int:
        """Add ``meas`` as a keyframe posed at ``registration.T_map_cam``; returns its number.

        Inliers (of ``segment_ids``, minus the point measurements in ``exclude_points``)
        observe their landmarks, the other measurements of those segments become new
        landmarks; plane inliers pass the plane gate first. Inliers naming landmarks this
        map does not hold are an error. ``clouds`` as in :meth:`initialize`. Segments in
        ``clouds_only`` (of ``segment_ids``: registered by depth alone) add their model
        clouds to the keyframe, not their points or planes.
        """
        if not self.keyframes:
            raise RuntimeError(f"map {self.id}: add_keyframe before initialize")
        if not registration.success:
            raise ValueError(f"map {self.id}: cannot add a keyframe from a failed registration")
        T_map_cam = pose3(registration.T_map_cam).matrix()  # noqa: N806
        allowed = self._allowed_segments(meas, segment_ids)
        point_inliers = self._inlier_dict(
            registration.inlier_points,
            registration.inlier_point_landmarks,
            self._descriptors,
            "point",
        )
        plane_inliers = self._inlier_dict(
            registration.inlier_planes,
            registration.inlier_plane_landmarks,
            dict.fromkeys(self._plane_ids),
            "plane",
        )
        cloud_only = _as_set(clouds_only) & allowed
        planes = self._plane_measurements(meas, allowed - cloud_only)
        exclude = _as_set(exclude_points)
        if cloud_only:
            in_cloud_only = np.isin(np.asarray(meas.points.segment), list(cloud_only))
            exclude |= set(np.flatnonzero(in_cloud_only).tolist())
        k = self._new_keyframe_variable(T_map_cam)
        reobserved = self._add_measurements(
            meas,
            k,
            T_map_cam,
            allowed,
            planes,
            point_inliers,
            plane_inliers,
            exclude,
            clouds,
        )
        if reobserved < self.config.min_reobservations:
            # Too few links to the map: keep the pose and its new landmarks determined.
            self._add_pose_prior(k, T_map_cam, self.config.weak_pose_prior_sigma, "weak")
            self._stats["weak_pose_priors"] += 1
            log.warning(
                "map %s: keyframe %d re-observes only %d primitives; weak prior added",
                self.id,
                k,
                reobserved,
            )
        return k

    def record_frame(self, frame_index: int, timestamp_ns: int, T_map_cam: np.ndarray) -> None:  # noqa: N803
        """Record a registered frame for the trajectory (replaces a record of the same index).

        Stored as ``T_kf_cam`` relative to the keyframe made from this frame, if any, else the
        latest keyframe at the first recording (a frame recorded again, e.g. refined after the
        final optimisation, keeps the keyframe it hangs on), so that :meth:`trajectory`
        follows optimised keyframe poses.
        """
        if not self.keyframes:
            raise RuntimeError(f"map {self.id}: record_frame before initialize")
        previous = self._trajectory.get(int(frame_index))
        if previous is not None:
            kf_number = previous.keyframe
        else:
            kf = next(
                (k for k in self.keyframes if k.frame_index == frame_index), self.keyframes[-1]
            )
            kf_number = kf.number
        T_kf_cam = inv_T(self._pose(kf_number)) @ pose3(T_map_cam).matrix()  # noqa: N806
        self._trajectory[int(frame_index)] = TrajectoryRecord(
            int(frame_index), int(timestamp_ns), kf_number, T_kf_cam
        )

    def forget_frames(self, frame_indices: Iterable[int]) -> None:
        """Drop the trajectory records of these frames (keyframes' own frames are kept)."""
        keep = {kf.frame_index for kf in self.keyframes}
        for i in frame_indices:
            if int(i) not in keep:
                self._trajectory.pop(int(i), None)

    # ------------------------------------------------------------------ optimisation
    def optimize(self) -> dict:
        """Optimise the graph (batch LM or ISAM2 per config); returns diagnostics.

        Keys: optimizer, error_before, error_after, iterations, ms, factors, variables.
        """
        t0 = time.perf_counter()
        error_before = self._graph.error(self._values)
        try:
            iterations = self._solve()
        except RuntimeError as exc:
            if "ndeterminate" not in str(exc):
                raise
            # Should not happen (keyframes with too few observations get priors); if a
            # degenerate configuration slips through, hold every keyframe where it is
            # rather than fail the run.
            log.warning("map %s: indeterminate system; every keyframe gets a weak prior", self.id)
            self._stats["indeterminate_recoveries"] += 1
            for kf in self.keyframes:
                self._add_pose_prior(
                    kf.number, self._pose(kf.number), self.config.weak_pose_prior_sigma, "weak"
                )
            self._isam = None
            self._pending_graph = gtsam.NonlinearFactorGraph(self._graph)
            self._pending_values = gtsam.Values(self._values)
            iterations = self._solve()
        self._invalidate()
        error_after = self._graph.error(self._values)
        return {
            "optimizer": self.config.optimizer,
            "error_before": float(error_before),
            "error_after": float(error_after),
            "iterations": iterations,
            "ms": (time.perf_counter() - t0) * 1e3,
            "factors": int(self._graph.size()),
            "variables": int(self._values.size()),
        }

    def _solve(self) -> int:
        if self.config.optimizer == "lm":
            params = gtsam.LevenbergMarquardtParams()
            params.setMaxIterations(self.config.lm_max_iterations)
            params.setRelativeErrorTol(self.config.lm_relative_error_tol)
            params.setAbsoluteErrorTol(self.config.lm_absolute_error_tol)
            optimizer = gtsam.LevenbergMarquardtOptimizer(self._graph, self._values, params)
            self._values = optimizer.optimize()
            return int(optimizer.iterations())
        return self._isam2_update()

    def _isam2_update(self) -> int:
        if self._isam is None:
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(self.config.isam2_relinearize_threshold)
            params.relinearizeSkip = self.config.isam2_relinearize_skip
            self._isam = gtsam.ISAM2(params)
        # api_notes: the keyframe poses in one constrained group (eliminated last) was 8x
        # faster than the default ordering.
        groups = gtsam.KeyGroupMap()
        for kf in self.keyframes:
            groups.insert2(X(kf.number), 1)
        self._isam.update(self._pending_graph, self._pending_values, [], groups)
        updates = 1
        # One update is one Gauss-Newton step; repeat (no new factors) while some variable's
        # delta still exceeds the threshold, i.e. while another update would relinearise.
        threshold = self.config.isam2_relinearize_threshold
        while updates <= self.config.isam2_max_extra_updates:
            delta = self._isam.getDelta().vector()
            if delta.size == 0 or np.abs(delta).max() < threshold:
                break
            self._isam.update()
            updates += 1
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._values = self._isam.calculateEstimate()
        return updates

    # ------------------------------------------------------------------ queries
    def landmarks(self) -> LandmarkView:
        """The map's landmarks at the current estimate, in the map frame (cached)."""
        if self._view is None:
            self._view = self._build_view()
        return self._view

    def landmark_covariance(self, landmark_id: int) -> np.ndarray:
        """The 3x3 marginal covariance (m^2) of a point landmark at the current estimate:
        ISAM2's when the solver is up to date, else from batch marginals of the graph."""
        key = L(int(landmark_id))
        if self._isam is not None and self._pending_graph.size() == 0:
            try:
                return np.asarray(self._isam.marginalCovariance(key))
            except RuntimeError:
                pass
        if self._marginals is None:
            self._marginals = gtsam.Marginals(self._graph, self._values)
        return np.asarray(self._marginals.marginalCovariance(key))

    def latest_keyframe_pose(self) -> np.ndarray | None:
        """``T_map_cam`` of the latest keyframe at the current estimate, None before init."""
        return self._pose(self.keyframes[-1].number) if self.keyframes else None

    def keyframe_poses(self) -> dict[int, np.ndarray]:
        """Keyframe number -> ``T_map_cam`` at the current estimate."""
        return {kf.number: self._pose(kf.number) for kf in self.keyframes}

    def trajectory(self) -> list[tuple[int, int, np.ndarray]]:
        """``(frame_index, timestamp_ns, T_map_cam)`` of every recorded frame, by frame index."""
        out = []
        for idx in sorted(self._trajectory):
            r = self._trajectory[idx]
            out.append((r.frame_index, r.timestamp_ns, self._pose(r.keyframe) @ r.T_kf_cam))
        return out

    def frame_pose(self, frame_index: int) -> np.ndarray | None:
        """``T_map_cam`` of one recorded frame at the current estimate, or None."""
        r = self._trajectory.get(int(frame_index))
        return None if r is None else self._pose(r.keyframe) @ r.T_kf_cam

    @property
    def frames_registered(self) -> int:
        return len(self._trajectory)

    @property
    def num_point_landmarks(self) -> int:
        return len(self._descriptors)

    @property
    def num_plane_landmarks(self) -> int:
        return len(self._plane_ids)

    @property
    def graph(self) -> gtsam.NonlinearFactorGraph:
        """The full factor graph (plane factors included), built from :attr:`factors` in the
        same order; treat as read-only."""
        return self._graph

    @property
    def factors(self) -> list[FactorRecord]:
        """The map's factor records in graph order (factor i of :attr:`graph` is built from
        record i); treat as read-only."""
        return self._factors

    @property
    def values(self) -> gtsam.Values:
        """The current estimate (optimised; new variables at their initial guess until the
        next :meth:`optimize`); treat as read-only."""
        return self._values

    @property
    def stats(self) -> dict[str, int]:
        """Counters: rejected_plane_observations, duplicate_inliers, skipped_depth_points,
        weak_pose_priors, indeterminate_recoveries."""
        return dict(self._stats)

    def factor_counts(self) -> dict[str, int]:
        """Number of factors per GTSAM type name, e.g. ``{"GenericStereoFactor3D": 812}``."""
        return dict(Counter(_GTSAM_NAME[r.kind] for r in self._factors))

    def problems(self) -> list[str]:
        """Violated invariants of the map, in words (empty when it is consistent).

        Every factor's keys have values; the graph holds exactly the records' factors; every
        keyframe has a pose and at least one observation or a pose prior (a map of an object
        without keypoints, registered by depth, holds only its clouds); every landmark has a
        value, an observation and (points) descriptors; every value belongs to a keyframe or a
        landmark; every trajectory record hangs on an existing keyframe.
        """
        out = []
        if int(self._graph.size()) != len(self._factors):
            out.append(f"graph has {self._graph.size()} factors for {len(self._factors)} records")
        kf_numbers = {kf.number for kf in self.keyframes}
        if len(kf_numbers) != len(self.keyframes):
            out.append("duplicate keyframe numbers")
        observed_kf: set[int] = set()
        observed_points: set[int] = set()
        observed_planes: set[int] = set()
        missing_keys: set[int] = set()
        for r in self._factors:
            for key in r.keys():
                if not self._values.exists(key):
                    missing_keys.add(key)
            if r.keyframe not in kf_numbers:
                out.append(f"a {r.kind} factor names keyframe {r.keyframe}, which the map lacks")
            if r.kind == POINT:
                observed_kf.add(r.keyframe)
                observed_points.add(r.landmark)
            elif r.kind == PLANE:
                observed_kf.add(r.keyframe)
                observed_planes.add(r.landmark)
            elif r.kind == POSE_PRIOR:
                observed_kf.add(r.keyframe)
        if missing_keys:
            names = sorted(gtsam.Symbol(k).string() for k in missing_keys)
            out.append(f"factor keys without values: {names[:8]}")
        unobserved_kf = sorted(kf_numbers - observed_kf)
        if unobserved_kf:
            out.append(f"keyframes without observations or a prior: {unobserved_kf[:8]}")
        points = set(self._descriptors)
        planes = set(self._plane_ids)
        for what, ids in (
            ("point landmarks without observations", points - observed_points),
            ("observed points without descriptors", observed_points - points),
            ("plane landmarks without observations", planes - observed_planes),
            ("observed planes not in the map", observed_planes - planes),
        ):
            if ids:
                out.append(f"{what}: {sorted(ids)[:8]}")
        expected = {X(k) for k in kf_numbers} | {L(j) for j in points} | {P(j) for j in planes}
        have = set(self._values.keys())
        if have - expected:
            names = sorted(gtsam.Symbol(k).string() for k in have - expected)
            out.append(f"values of no keyframe or landmark: {names[:8]}")
        if expected - have:
            names = sorted(gtsam.Symbol(k).string() for k in expected - have)
            out.append(f"keyframes or landmarks without values: {names[:8]}")
        if set(self._plane_points) != planes:
            out.append("plane inlier points do not match the plane landmarks")
        for r in self._trajectory.values():
            if r.keyframe not in kf_numbers:
                out.append(f"frame {r.frame_index} hangs on missing keyframe {r.keyframe}")
                break
        if self._next_keyframe <= max(kf_numbers, default=-1):
            out.append("the next keyframe number is already taken")
        if self.ids.next_point <= max(points, default=-1) or self.ids.next_plane <= max(
            planes, default=-1
        ):
            out.append("the landmark id allocator is behind the map's landmark ids")
        return out

    def validate(self) -> None:
        """Raise :class:`MapInvariantError` listing :meth:`problems`, if any."""
        problems = self.problems()
        if problems:
            raise MapInvariantError(f"map {self.id}: " + "; ".join(problems))

    def point_landmark_ids(self) -> np.ndarray:
        return np.fromiter(self._descriptors, dtype=np.int64, count=len(self._descriptors))

    def plane_landmark_ids(self) -> np.ndarray:
        return np.asarray(self._plane_ids, dtype=np.int64)

    def descriptors_of(self, landmark_id: int) -> np.ndarray:
        """The ``(n, 128)`` descriptors of a point landmark, oldest first."""
        return self._descriptors[int(landmark_id)].copy()

    def plane_points(self, plane_id: int) -> np.ndarray:
        """The accumulated inlier points of a plane landmark, in the map frame."""
        parts = [
            transform_points(self._pose(k), p_cam) for k, p_cam in self._plane_points[int(plane_id)]
        ]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def model_points(self, voxel_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The map's model: its keyframes' segment clouds in the map frame, voxel-downsampled.

        Returns ``(points_map (K, 3), colors (K, 3) uint8)``; ``voxel_m`` None uses
        ``config.model_voxel_m``, 0 keeps every point.
        """
        voxel = self.config.model_voxel_m if voxel_m is None else float(voxel_m)
        return model_lib.fuse_segment_clouds(self.keyframes, self.keyframe_poses(), voxel)

    def carve_model(self, T_map_cam: np.ndarray, seen_through) -> tuple[int, int]:  # noqa: N803
        """Drop the model points a frame at ``T_map_cam`` sees through (``seen_through``:
        :func:`~gtsam_ip.mapping.model.free_space_test` of the frame), unless more than
        ``config.carve_max_fraction`` of them would go; ``(dropped, points before)``."""
        return model_lib.carve_keyframes(
            self.keyframes,
            self.keyframe_poses(),
            inv_T(np.asarray(T_map_cam, dtype=float)),
            seen_through,
            self.config.carve_max_fraction,
        )

    def tsdf_mesh(
        self, voxel_m: float | None = None, trunc_m: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A TSDF mesh of the map (open3d); needs ``config.keep_keyframe_images``.

        Returns ``(vertices (V, 3) map frame, triangles (F, 3), vertex colours (V, 3) uint8)``.
        """
        return model_lib.tsdf_mesh(
            self.keyframes,
            self.keyframe_poses(),
            self.config.tsdf_voxel_m if voxel_m is None else voxel_m,
            self.config.tsdf_trunc_m if trunc_m is None else trunc_m,
            self.config.tsdf_depth_max_m,
            self.config.tsdf_max_resolution,
        )

    # ------------------------------------------------------------------ state
    def export_state(self) -> MapState:
        """An independent snapshot of the map: editing it (as a splitter does) leaves the map
        unchanged; the factor records, values, keyframes and other records are copies."""
        return MapState(
            map_id=self.id,
            parent=self.parent,
            static=self.static,
            config=self.config,
            factors=[r.copy() for r in self._factors],
            values=gtsam.Values(self._values),
            keyframes=[kf.copy() for kf in self.keyframes],
            descriptors={j: d.copy() for j, d in self._descriptors.items()},
            point_colors={j: c.copy() for j, c in self._point_colors.items()},
            point_num_observations=dict(self._point_num_obs),
            plane_ids=list(self._plane_ids),
            plane_points={j: [(k, p.copy()) for k, p in v] for j, v in self._plane_points.items()},
            trajectory=[dataclasses.replace(self._trajectory[i]) for i in sorted(self._trajectory)],
            next_point_id=self.ids.next_point,
            next_plane_id=self.ids.next_plane,
            next_keyframe=self._next_keyframe,
            stats=dict(self._stats),
        )

    @classmethod
    def from_state(cls, state: MapState, ids: LandmarkIds | None = None) -> ObjectMap:
        """A map from a :class:`MapState`, its graph built from the state's factor records.

        ``ids`` is the landmark id allocator to share (None: a new one at the state's
        counters); it is moved past the state's counters. An ISAM2 map re-feeds everything
        on its next update.
        """
        if ids is None:
            ids = LandmarkIds()
        ids.reserve(state.next_point_id, state.next_plane_id)
        m = cls(state.map_id, state.config, state.parent, state.static, ids=ids)
        m.keyframes = list(state.keyframes)
        m._values = gtsam.Values(state.values)
        m._factors = list(state.factors)
        m._graph = gtsam.NonlinearFactorGraph()
        for r in m._factors:
            m._graph.add(m._build_factor(r))
        m._descriptors = {int(j): np.asarray(d, np.float32) for j, d in state.descriptors.items()}
        m._point_colors = {int(j): np.asarray(c, np.uint8) for j, c in state.point_colors.items()}
        m._point_num_obs = {int(j): int(n) for j, n in state.point_num_observations.items()}
        m._plane_ids = [int(j) for j in state.plane_ids]
        m._plane_points = {int(j): list(v) for j, v in state.plane_points.items()}
        m._trajectory = {r.frame_index: r for r in state.trajectory}
        m._next_keyframe = int(state.next_keyframe)
        m._stats = Counter(state.stats)
        if m.config.optimizer == "isam2":
            m._pending_graph = gtsam.NonlinearFactorGraph(m._graph)
            m._pending_values = gtsam.Values(m._values)
        return m

    # ------------------------------------------------------------------ internals
    def _pose(self, k: int) -> np.ndarray:
        return self._values.atPose3(X(k)).matrix()

    def _invalidate(self) -> None:
        self._view = None
        self._marginals = None

    def _build_factor(self, record: FactorRecord) -> gtsam.NonlinearFactor:
        cal = None
        if record.kind == POINT:
            kf = self._keyframe_by_number(record.keyframe)
            cal = self._calibration(kf.intrinsics)
        return record.factor(cal)

    def _keyframe_by_number(self, k: int) -> Keyframe:
        for kf in reversed(self.keyframes):
            if kf.number == k:
                return kf
        raise KeyError(f"map {self.id}: no keyframe {k}")

    def _add_record(
        self, record: FactorRecord, calibration: gtsam.Cal3_S2Stereo | None = None
    ) -> int:
        """Append a factor record and its GTSAM factor; returns the graph index."""
        factor = (
            record.factor(calibration) if calibration is not None else self._build_factor(record)
        )
        index = len(self._factors)
        self._factors.append(record)
        self._graph.add(factor)
        if self.config.optimizer == "isam2":
            self._pending_graph.add(factor)
        return index

    def _add_pose_prior(self, k: int, T_map_cam: np.ndarray, sigma: float, role: str) -> None:  # noqa: N803
        T = pose3(T_map_cam).matrix()  # noqa: N806
        self._add_record(
            FactorRecord(POSE_PRIOR, k, measured=T, noise=np.full(6, sigma), role=role)
        )

    def _insert_value(self, key: int, value) -> None:
        self._values.insert(key, value)
        if self.config.optimizer == "isam2":
            self._pending_values.insert(key, value)

    def _new_keyframe_variable(self, T_map_cam: np.ndarray) -> int:  # noqa: N803
        k = self._next_keyframe
        self._next_keyframe += 1
        self._insert_value(X(k), pose3(T_map_cam))
        self._invalidate()
        return k

    def _calibration(self, intrinsics: Intrinsics) -> gtsam.Cal3_S2Stereo:
        cal = self._calibrations.get(intrinsics)
        if cal is None:
            cal = noise_models.stereo_calibration(intrinsics, self.config)
            self._calibrations[intrinsics] = cal
        return cal

    @staticmethod
    def _allowed_segments(meas: FrameMeasurements, segment_ids: Iterable[int] | None) -> set[int]:
        if segment_ids is None:
            return set(meas.active_segment_ids())
        wanted = {int(s) for s in segment_ids}
        missing = wanted - {s.id for s in meas.segments}
        if missing:
            raise ValueError(f"frame {meas.frame_index}: no segment(s) {sorted(missing)}")
        return wanted

    @staticmethod
    def _plane_measurements(meas: FrameMeasurements, allowed: set[int]) -> dict[int, np.ndarray]:
        """Normalised plane measurements of the allowed segments (checked before any change)."""
        out = {}
        for i, pm in enumerate(meas.planes):
            if pm.segment in allowed:
                try:
                    out[i] = normalize_plane(pm.plane_cam)
                except ValueError as exc:
                    raise ValueError(f"frame {meas.frame_index}: plane {i}: {exc}") from None
        return out

    def _inlier_dict(self, meas_idx, landmark_ids, known, what: str) -> dict[int, int]:
        meas_idx = np.asarray(meas_idx, dtype=np.int64).reshape(-1)
        landmark_ids = np.asarray(landmark_ids, dtype=np.int64).reshape(-1)
        if len(meas_idx) != len(landmark_ids):
            raise ValueError(f"map {self.id}: {what} inlier arrays differ in length")
        unknown = sorted({int(j) for j in landmark_ids} - set(known))
        if unknown:
            raise ValueError(
                f"map {self.id}: registration names unknown {what} landmarks {unknown[:5]}"
            )
        out: dict[int, int] = {}
        for i, j in zip(meas_idx.tolist(), landmark_ids.tolist(), strict=True):
            out.setdefault(i, j)
        return out

    def _add_measurements(
        self,
        meas: FrameMeasurements,
        k: int,
        T_map_cam: np.ndarray,  # noqa: N803
        allowed: set[int],
        planes: dict[int, np.ndarray],
        point_inliers: dict[int, int],
        plane_inliers: dict[int, int],
        exclude_points: set[int],
        clouds: dict[int, tuple[np.ndarray, np.ndarray]] | None,
    ) -> int:
        """Add keyframe k's factors and new landmarks; returns the landmarks re-observed."""
        cfg = self.config
        seg_points: dict[int, list[int]] = {s: [] for s in allowed}
        seg_planes: dict[int, list[int]] = {s: [] for s in allowed}
        reobserved = 0

        # Points: one virtual stereo factor each, new landmarks at T_map_cam @ p_cam.
        pts = meas.points
        segment = np.asarray(pts.segment).reshape(-1)
        use = np.flatnonzero(np.isin(segment, list(allowed))) if len(pts) else np.zeros(0, int)
        if exclude_points:
            use = use[~np.isin(use, list(exclude_points))]
        z = pts.p_cam[use, 2] if len(use) else np.zeros(0)
        in_range = (z >= cfg.min_point_depth_m) & (z <= cfg.max_point_depth_m)
        self._stats["skipped_depth_points"] += int((~in_range).sum())
        use = use[in_range]
        if len(use):
            cal = self._calibration(meas.intrinsics)
            stereo = noise_models.stereo_measurement(
                pts.p_cam[use], meas.intrinsics, cfg.virtual_baseline_m
            )
            p_map = transform_points(T_map_cam, pts.p_cam[use])
            seen: set[int] = set()
            for row, i in enumerate(use.tolist()):
                j = point_inliers.get(i)
                if j is not None and j in seen:
                    self._stats["duplicate_inliers"] += 1
                    continue
                if j is None:
                    j = self.ids.point()
                    self._insert_value(L(j), p_map[row])
                    self._descriptors[j] = np.asarray(pts.descriptors[i], np.float32)[None].copy()
                    color = pts.colors[i] if pts.colors is not None else np.zeros(3)
                    self._point_colors[j] = np.asarray(color, np.uint8).copy()
                    self._point_num_obs[j] = 1
                else:
                    reobserved += 1
                    self._append_descriptor(j, pts.descriptors[i])
                    self._point_num_obs[j] += 1
                seen.add(j)
                record = FactorRecord(
                    POINT,
                    k,
                    j,
                    measured=stereo[row],
                    noise=noise_models.stereo_covariance(
                        float(pts.p_cam[i, 2]), meas.intrinsics.fx, cfg
                    ),
                    huber_k=max(cfg.huber_k, 0.0),
                    segment=int(segment[i]),
                )
                self._add_record(record, cal)
                seg_points[int(segment[i])].append(j)

        # Planes: gated observations of their landmarks, or new landmarks in the map frame.
        T = pose3(T_map_cam)  # noqa: N806
        sigmas = noise_models.plane_sigmas(cfg)
        seen_planes: set[int] = set()
        for i, z4 in planes.items():
            pm = meas.planes[i]
            j = plane_inliers.get(i)
            if j is not None:
                if j in seen_planes:
                    self._stats["duplicate_inliers"] += 1
                    continue
                predicted = self._values.atOrientedPlane3(P(j)).transform(T).planeCoefficients()
                angle, offset = plane_angle_and_offset(z4, normalize_plane(predicted))
                if angle > cfg.plane_gate_angle_rad or offset > cfg.plane_gate_distance_m:
                    self._stats["rejected_plane_observations"] += 1
                    log.debug(
                        "map %s: keyframe %d plane %d -> P(%d) rejected (%.3f rad, %.3f m)",
                        self.id,
                        k,
                        i,
                        j,
                        angle,
                        offset,
                    )
                    continue
                reobserved += 1
            else:
                j = self.ids.plane()
                plane_map = gtsam.OrientedPlane3(z4).transform(T.inverse())
                self._insert_value(P(j), plane_map)
                self._plane_ids.append(j)
                self._plane_points[j] = []
            seen_planes.add(j)
            self._add_record(
                FactorRecord(PLANE, k, j, measured=z4, noise=sigmas.copy(), segment=int(pm.segment))
            )
            self._plane_points[j].append((k, self._subsample_plane_points(pm.points_cam)))
            seg_planes[int(pm.segment)].append(j)

        self.keyframes.append(
            self._keyframe_record(meas, k, allowed, seg_points, seg_planes, clouds)
        )
        self._trajectory[int(meas.frame_index)] = TrajectoryRecord(
            int(meas.frame_index), int(meas.timestamp_ns), k, np.eye(4)
        )
        self._invalidate()
        return reobserved

    def _keyframe_record(self, meas, k, allowed, seg_points, seg_planes, given) -> Keyframe:
        source = meas.segment_clouds if given is None else given
        clouds = {}
        for s in sorted(allowed):
            if s in source:
                p_cam, rgb = source[s]
                clouds[s] = (np.array(p_cam, dtype=float), np.array(rgb, dtype=np.uint8))
        rgb = depth = None
        if self.config.keep_keyframe_images and meas.frame is not None:
            rgb = np.array(meas.frame.rgb, dtype=np.uint8)
            mask = np.isin(meas.segment_labels, list(allowed))
            depth = np.where(mask, meas.frame.depth, np.nan).astype(np.float32)
        return Keyframe(
            number=k,
            frame_index=int(meas.frame_index),
            timestamp_ns=int(meas.timestamp_ns),
            intrinsics=meas.intrinsics,
            segment_ids=tuple(sorted(allowed)),
            point_landmarks={s: np.asarray(v, np.int64) for s, v in sorted(seg_points.items())},
            plane_landmarks={s: np.asarray(v, np.int64) for s, v in sorted(seg_planes.items())},
            segment_clouds=clouds,
            rgb=rgb,
            depth_masked=depth,
        )

    def _subsample_plane_points(self, points_cam: np.ndarray) -> np.ndarray:
        points_cam = np.asarray(points_cam, dtype=float).reshape(-1, 3)
        cap = self.config.plane_points_per_observation
        if len(points_cam) <= cap:
            return points_cam.copy()
        return points_cam[np.linspace(0, len(points_cam) - 1, cap).round().astype(int)]

    def _append_descriptor(self, j: int, descriptor: np.ndarray) -> None:
        d = np.vstack([self._descriptors[j], np.asarray(descriptor, np.float32)[None]])
        cap = self.config.max_descriptors_per_landmark
        if len(d) > cap:
            if self.config.descriptor_policy == "recent":
                d = d[len(d) - cap :]
            else:
                while len(d) > cap:
                    diff = d[:, None, :].astype(float) - d[None, :, :]
                    dist = np.einsum("ijk,ijk->ij", diff, diff)
                    dist[np.tril_indices(len(d))] = np.inf
                    older, _ = np.unravel_index(int(np.argmin(dist)), dist.shape)
                    d = np.delete(d, older, axis=0)
        self._descriptors[j] = d

    def _build_view(self) -> LandmarkView:
        ids = self.point_landmark_ids()
        if len(ids):
            p_map = np.array([self._values.atPoint3(L(int(j))) for j in ids], dtype=float)
        else:
            p_map = np.zeros((0, 3))
        descriptors, owner = stack_descriptors(self._descriptors, ids)
        plane_ids = self.plane_landmark_ids()
        planes = np.array(
            [self._values.atOrientedPlane3(P(int(j))).planeCoefficients() for j in plane_ids],
            dtype=float,
        ).reshape(-1, 4)
        return LandmarkView(
            point_ids=ids,
            p_map=p_map.reshape(-1, 3),
            descriptors=descriptors,
            descriptor_owner=owner,
            plane_ids=plane_ids,
            planes_map=planes,
        )


class MapInvariantError(RuntimeError):
    """A map violates an invariant (:meth:`ObjectMap.problems`): a bug, not bad input."""


#: GTSAM class name of each factor kind (for factor_counts).
_GTSAM_NAME = {
    POINT: "GenericStereoFactor3D",
    PLANE: "OrientedPlane3Factor",
    POSE_PRIOR: "PriorFactorPose3",
}


def _as_set(indices: Iterable[int] | None) -> set[int]:
    return set() if indices is None else {int(i) for i in indices}
