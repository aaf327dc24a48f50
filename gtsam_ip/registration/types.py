"""Inputs and outputs of frame-to-map registration (method.md, "Registration").

A map exposes its landmarks to registration as a :class:`LandmarkView` (arrays in
the map frame); registration returns a :class:`RegistrationResult` with
``T_map_cam`` and the inlier set I and matched set J as measurement indices.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtsam_ip.geometry import inv_T


@dataclass
class LandmarkView:
    """A map's landmarks as registration needs them, all in the map frame.

    Point landmarks have several descriptors each: ``descriptors[k]`` belongs to the
    landmark at row ``descriptor_owner[k]`` of ``point_ids`` / ``p_map``.
    """

    point_ids: np.ndarray  # (L,) int64 landmark ids (the j of GTSAM symbol L(j))
    p_map: np.ndarray  # (L, 3) float64 positions
    descriptors: np.ndarray  # (K, 128) float32
    descriptor_owner: np.ndarray  # (K,) int64 row into point_ids
    plane_ids: np.ndarray  # (P,) int64 landmark ids (the j of P(j))
    planes_map: np.ndarray  # (P, 4) float64 [n, d], n . x + d = 0 in the map frame
    #: Scratch space for registration (e.g. a descriptor search index built once per view);
    #: a map hands out one view until its landmarks change, so the cache lives as long.
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def empty(cls) -> LandmarkView:
        return cls(
            point_ids=np.zeros(0, np.int64),
            p_map=np.zeros((0, 3)),
            descriptors=np.zeros((0, 128), np.float32),
            descriptor_owner=np.zeros(0, np.int64),
            plane_ids=np.zeros(0, np.int64),
            planes_map=np.zeros((0, 4)),
        )


@dataclass(frozen=True)
class PosePrior:
    """What is known of a frame's ``T_map_cam`` before registration (the robot's kinematics
    composed with where its base stands in the map): hypotheses farther than
    ``gate_sigmas`` sigmas from it, in translation or in rotation, are not considered."""

    T_map_cam: np.ndarray  # noqa: N815
    sigma_m: float
    sigma_rad: float
    gate_sigmas: float

    fallback = True  # without an admissible consensus, the inliers at its pose decide

    def distances(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: N803
        """Translation (m) and rotation (rad) of poses ``T`` ((4, 4) or (B, 4, 4)) from the
        prior's."""
        T = np.asarray(T, dtype=float).reshape(-1, 4, 4)  # noqa: N806
        P = np.asarray(self.T_map_cam, dtype=float)  # noqa: N806
        dt = np.linalg.norm(T[:, :3, 3] - P[:3, 3], axis=1)
        return dt, _turns(P, T)

    def admits(self, T: np.ndarray) -> np.ndarray:  # noqa: N803
        """Whether each pose is within the gate (an array for (B, 4, 4), else a bool)."""
        dt, dr = self.distances(T)
        ok = (dt <= self.gate_sigmas * self.sigma_m) & (dr <= self.gate_sigmas * self.sigma_rad)
        return ok if np.ndim(T) == 3 else bool(ok[0])


@dataclass(frozen=True)
class MotionGate:
    """What a push says of a pushed object map's ``T_map_cam`` on the next frame: its
    object moved, if at all, along the push. Admitted are the poses that put the object's
    ``pivot_map`` (its model's centroid, map frame) within ``side_m`` of the segment from
    where it was (``T_map_cam_before``) to ``distance_m`` along ``direction_cam`` (the push's
    direction, camera frame), ``margin_m`` beyond either end, the object turned at most
    ``turn_rad``. Unlike a :class:`PosePrior` it is a gate only: with no admissible
    consensus the registration fails (the object may have been knocked anywhere).
    ``T_map_cam`` is the pose halfway along the push (registration's starting guess)."""

    T_map_cam_before: np.ndarray  # noqa: N815
    pivot_map: np.ndarray
    direction_cam: np.ndarray
    distance_m: float
    margin_m: float
    side_m: float
    turn_rad: float

    fallback = False  # no pose of its own to fall back on

    @property
    def T_map_cam(self) -> np.ndarray:  # noqa: N802
        T_cam_map = inv_T(np.asarray(self.T_map_cam_before, dtype=float))  # noqa: N806
        T_cam_map[:3, 3] += 0.5 * self.distance_m * np.asarray(self.direction_cam, float)
        return inv_T(T_cam_map)

    def admits(self, T: np.ndarray) -> np.ndarray:  # noqa: N803
        """Whether each pose is within the gate (an array for (B, 4, 4), else a bool)."""
        Ts = np.asarray(T, dtype=float).reshape(-1, 4, 4)  # noqa: N806
        before = np.asarray(self.T_map_cam_before, dtype=float)
        pivot = np.asarray(self.pivot_map, dtype=float)
        u = np.asarray(self.direction_cam, dtype=float)
        # The pivot in the camera frame: R^T (p - t) for T_map_cam = [R | t].
        c0 = before[:3, :3].T @ (pivot - before[:3, 3])
        c = np.einsum("bji,bj->bi", Ts[:, :3, :3], pivot[None] - Ts[:, :3, 3])
        d = c - c0
        along = d @ u
        side = np.linalg.norm(d - along[:, None] * u[None], axis=1)
        ok = (
            (along >= -self.margin_m)
            & (along <= self.distance_m + self.margin_m)
            & (side <= self.side_m)
            & (_turns(before, Ts) <= self.turn_rad)
        )
        return ok if np.ndim(T) == 3 else bool(ok[0])


def _turns(P: np.ndarray, T: np.ndarray) -> np.ndarray:  # noqa: N803
    """Rotation angles (rad) of poses ``T`` ((B, 4, 4)) from pose ``P`` ((4, 4))."""
    R = np.einsum("ji,bjk->bik", P[:3, :3], T[:, :3, :3])  # noqa: N806 - R_P^T R
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(cos)


@dataclass
class SegmentCounts:
    """Per-segment tallies used by classification (eqs. 2-3)."""

    num_points: int  # |S^j| point measurements
    num_inliers: int  # |S^j ∩ I|
    num_matched: int  # |S^j ∩ J|
    plane_inlier: bool | None = None  # plane segments: is its plane an inlier; else None

    @property
    def inlier_ratio(self) -> float:
        return self.num_inliers / self.num_points if self.num_points else 0.0


@dataclass
class RegistrationResult:
    """The outcome of registering one frame (or one segment) to one map."""

    success: bool
    reason: str | None  # why it failed, None on success
    T_map_cam: np.ndarray  # (4, 4); identity when it failed
    #: Inlier set I: point measurement indices and the landmark id each registered to.
    inlier_points: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    inlier_point_landmarks: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: Plane inliers: plane measurement indices and their plane landmark ids.
    inlier_planes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    inlier_plane_landmarks: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    #: Matched set J (appearance only): point measurement indices and matched landmark ids.
    matched_points: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    matched_point_landmarks: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    per_segment: dict[int, SegmentCounts] = field(default_factory=dict)
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def rejected(self, reason: str) -> RegistrationResult:
        """This result turned into a failure with ``reason`` (a pose found wrong later): no
        pose and no inliers; the matched set J and the per-segment tallies stay (J does not
        depend on the pose)."""
        return dataclasses.replace(
            self,
            success=False,
            reason=reason,
            T_map_cam=np.eye(4),
            inlier_points=np.zeros(0, np.int64),
            inlier_point_landmarks=np.zeros(0, np.int64),
            inlier_planes=np.zeros(0, np.int64),
            inlier_plane_landmarks=np.zeros(0, np.int64),
        )

    @classmethod
    def failure(cls, reason: str, **diagnostics: Any) -> RegistrationResult:
        return cls(success=False, reason=reason, T_map_cam=np.eye(4), diagnostics=diagnostics)
