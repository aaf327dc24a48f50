"""Keyframes of a map: the policy that decides them and the record each one keeps.

method.md: a frame registered to a map becomes a keyframe when its registered pose differs
from the map's latest keyframe by more than 5 cm or 0.087 rad. ``MapConfig.keyframe_reference``
chooses the keyframes compared: the latest (the paper) or all of them (a frame near ANY
keyframe adds nothing: a bounded scene seen again and again keeps a bounded number of
keyframes, so memory and cost per keyframe stay flat on long runs).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import gtsam
import numpy as np

from gtsam_ip.geometry import pose_delta
from gtsam_ip.types import Intrinsics


@dataclass(frozen=True)
class KeyframePolicy:
    """Translation / rotation thresholds (strictly greater means a new keyframe)."""

    translation_m: float
    rotation_rad: float

    def is_new_keyframe(self, T_map_latest: np.ndarray | None, T_map_cam: np.ndarray) -> bool:  # noqa: N803
        """True when ``T_map_cam`` moved beyond a threshold from ``T_map_latest`` (None: True)."""
        if T_map_latest is None:
            return True
        dt, dr = pose_delta(T_map_latest, T_map_cam)
        return dt > self.translation_m or dr > self.rotation_rad

    def is_new_among(self, T_map_kfs: list[np.ndarray], T_map_cam: np.ndarray) -> bool:  # noqa: N803
        """True when ``T_map_cam`` is beyond a threshold from EVERY pose of ``T_map_kfs`` (no
        keyframe already sees the scene from there; an empty list: True)."""
        return all(self.is_new_keyframe(T, T_map_cam) for T in T_map_kfs)


@dataclass
class Keyframe:
    """What a map keeps of one keyframe besides its pose variable ``X(number)``.

    Landmark ids are those this keyframe observed (old landmarks re-observed and new ones it
    created), grouped by the segment of the measurement: the splitter partitions with them.
    Segment clouds and images are in this keyframe's camera frame.
    """

    number: int  # k of the pose key X(k)
    frame_index: int
    timestamp_ns: int
    intrinsics: Intrinsics
    segment_ids: tuple[int, ...]
    #: segment id -> (n,) int64 point landmark ids observed through that segment.
    point_landmarks: dict[int, np.ndarray] = field(default_factory=dict)
    #: segment id -> (m,) int64 plane landmark ids observed through that segment.
    plane_landmarks: dict[int, np.ndarray] = field(default_factory=dict)
    #: segment id -> ((K, 3) float64 p_cam, (K, 3) uint8 rgb), for the model.
    segment_clouds: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    #: (H, W, 3) uint8 and (H, W) float32 depth (NaN outside the map's segments), or None.
    rgb: np.ndarray | None = None
    depth_masked: np.ndarray | None = None

    def copy(self) -> Keyframe:
        """An independent copy: its containers and arrays are not shared with this one."""
        return dataclasses.replace(
            self,
            point_landmarks={s: v.copy() for s, v in self.point_landmarks.items()},
            plane_landmarks={s: v.copy() for s, v in self.plane_landmarks.items()},
            segment_clouds={s: (p.copy(), c.copy()) for s, (p, c) in self.segment_clouds.items()},
            rgb=None if self.rgb is None else self.rgb.copy(),
            depth_masked=None if self.depth_masked is None else self.depth_masked.copy(),
        )

    @property
    def key(self) -> int:
        """The GTSAM key X(number) of this keyframe's pose."""
        return gtsam.symbol("x", self.number)

    def all_point_landmarks(self) -> np.ndarray:
        """Every point landmark id this keyframe observed, sorted."""
        if not self.point_landmarks:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate(list(self.point_landmarks.values())).astype(np.int64))

    def all_plane_landmarks(self) -> np.ndarray:
        """Every plane landmark id this keyframe observed, sorted."""
        if not self.plane_landmarks:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate(list(self.plane_landmarks.values())).astype(np.int64))
