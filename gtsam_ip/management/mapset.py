"""The set of map hypotheses and each map's tracking state.

One :class:`MapSet` per run holds every map it made (active ones and those ended by a
split), the landmark id allocator they share (ids unique across maps), the map id counter
(ids never reused: ``m0``, ``m1``, ...) and, per map, the tracking state the frame loop needs:
the last registered pose, when the map was made and ended, its children, and the inliers
of its non-keyframe frames for the final refinement.

Matching runs once per frame against every active map's landmarks in one descriptor index
(:meth:`MapSet.match`): Lowe's ratio test over the landmarks of all maps, a match counting
for the map that owns the best landmark. A per-map ratio test would let a small map (a
single object) accept many false matches that a larger landmark set rejects; one index also
keeps the cost of matching flat in the number of maps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.errors import InputError
from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.management.refine import FrameInliers
from gtsam_ip.mapping.ids import LandmarkIds
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.dense import DenseImage
from gtsam_ip.registration.matching import PointMatches, match_descriptors
from gtsam_ip.registration.register import register_frame
from gtsam_ip.registration.types import LandmarkView, MotionGate, PosePrior, RegistrationResult


@dataclass
class DenseReference:
    """A map's latest frame for the next dense alignment."""

    frame_index: int
    image: DenseImage  # masked to the map's part of the frame
    T_map_cam: np.ndarray  # noqa: N815
    #: The camera's motion into this frame from the one before (T_prev_ref), the next
    #: alignment's constant-velocity guess; None for the map's first frame.
    step: np.ndarray | None = None
    #: The fusion weight the frame's sparse pose had (1: the sparse pose alone).
    sparse_weight: float = 1.0


@dataclass
class MapTrack:
    """One map and its tracking state."""

    map: ObjectMap
    created_frame: int
    #: T_map_cam of the latest frame registered to the map (the next registration's guess).
    T_map_cam_last: np.ndarray | None = None  # noqa: N815
    ended_frame: int | None = None  # the frame that split (or retired) it, None while active
    children: list[str] = field(default_factory=list)
    #: Why it ended: "split", or the reason given to :meth:`MapSet.end` (e.g. "grasped").
    ended_reason: str | None = None
    #: frame index -> (timestamp_ns, inliers) of the non-keyframe frames registered to it.
    inliers: dict[int, tuple[int, FrameInliers]] = field(default_factory=dict)
    #: The latest frame registered to the map, for the next dense refinement: its image
    #: masked to the map's segments, its frame index and (fused) T_map_cam.
    dense_ref: DenseReference | None = None
    #: frame -> (reference frame, T_ref_cur by dense alignment, the sparse pose's sigma):
    #: what the final fusion replays over the final sparse poses. A frame whose pose is
    #: replaced after its dense step (the kinematic gate, a rejected pose, the support
    #: plane's side of a split) loses its link.
    dense_links: dict[int, tuple[int, np.ndarray, float]] = field(default_factory=dict)
    #: The fusion weight of the latest frame's sparse pose (1 before any).
    sparse_weight: float = 1.0
    #: The robot's base in the map frame (static maps of frames with ``T_base_cam``): the
    #: kinematic prior of a frame is ``T_map_base @ frame.T_base_cam`` (the base stands still).
    T_map_base: np.ndarray | None = None  # noqa: N815
    #: The map leans on depth (segments registered by depth alone, or tracked on the dense
    #: step): its evidence is measured every frame (other object maps' only when a segment
    #: is contested).
    depth_tracked: bool = False

    @property
    def id(self) -> str:
        return self.map.id

    @property
    def active(self) -> bool:
        return self.ended_frame is None


def kinematic_prior(track: MapTrack, frame, config) -> PosePrior | None:
    """The robot's kinematics' prior on the frame's pose in ``track``'s map
    (``T_map_base @ frame.T_base_cam``, ``ManagementConfig.kinematic_*``), or None: no
    robot state on the frame, the map not static or not yet placed against the base, or
    the prior turned off."""
    if (
        frame is None
        or not config.kinematic_prior
        or frame.T_base_cam is None
        or track.T_map_base is None
        or not track.map.static
    ):
        return None
    return PosePrior(
        track.T_map_base @ frame.T_base_cam,
        config.kinematic_sigma_m,
        config.kinematic_sigma_rad,
        config.kinematic_gate_sigmas,
    )


@dataclass
class FrameRegistration:
    """One map's registration of the current frame and the matches it used."""

    result: RegistrationResult
    matches: PointMatches  # rows into the map's LandmarkView


class MapSet:
    """Every map of a run (module docstring)."""

    def __init__(self) -> None:
        self.ids = LandmarkIds()
        self._tracks: dict[str, MapTrack] = {}
        self._next_map = 0
        self._combined: _CombinedIndex | None = None

    # ------------------------------------------------------------------ maps
    def new_map_id(self) -> str:
        """A map id never handed out before in this run."""
        map_id = f"m{self._next_map}"
        self._next_map += 1
        return map_id

    def add(self, m: ObjectMap, frame_index: int, T_map_cam: np.ndarray | None) -> MapTrack:  # noqa: N803
        """Register a new map (its id must come from :meth:`new_map_id`)."""
        if m.id in self._tracks:
            raise ValueError(f"map id {m.id} is already taken")
        if m.ids is not self.ids:
            raise ValueError(f"map {m.id} does not share the map set's landmark ids")
        track = MapTrack(m, frame_index, None if T_map_cam is None else np.array(T_map_cam))
        self._tracks[m.id] = track
        return track

    def end(
        self, map_id: str, frame_index: int, children: list[str], reason: str = "split"
    ) -> None:
        """Mark a map ended at ``frame_index``: split into ``children``, or retired for
        ``reason`` without children."""
        track = self._tracks[map_id]
        track.ended_frame = int(frame_index)
        track.children = list(children)
        track.ended_reason = reason

    def __getitem__(self, map_id: str) -> MapTrack:
        return self._tracks[map_id]

    def __len__(self) -> int:
        return len(self._tracks)

    def tracks(self) -> list[MapTrack]:
        """Every map's track, in the order the maps were made."""
        return list(self._tracks.values())

    def active(self) -> list[MapTrack]:
        return [t for t in self._tracks.values() if t.active]

    def static(self) -> MapTrack | None:
        """The active static map, if any."""
        return next((t for t in self.active() if t.map.static), None)

    # ------------------------------------------------------------------ matching
    def match(self, meas: FrameMeasurements, config: RegistrationConfig) -> dict[str, PointMatches]:
        """Ratio-test matches of the frame's points to every active map (one index).

        Returns map id -> matches with landmark rows into that map's ``landmarks()`` view;
        a measurement is matched to at most one map.
        """
        tracks = self.active()
        views = [t.map.landmarks() for t in tracks]
        index = self._combined
        if index is None or not index.built_from(views):
            index = self._combined = _CombinedIndex(views)
        desc = meas.points.descriptors
        if len(desc) and index.descriptors.size and desc.shape[1] != index.descriptors.shape[1]:
            raise InputError(
                None,
                f"frame {meas.frame_index}: descriptors of length {desc.shape[1]} cannot match "
                f"the maps' {index.descriptors.shape[1]}",
            )
        allm = match_descriptors(desc, index.descriptors, index.owner, config, index.cache)
        out = {}
        for t, lo, hi in zip(tracks, index.offsets[:-1], index.offsets[1:], strict=True):
            keep = (allm.landmark_row >= lo) & (allm.landmark_row < hi)
            sub = allm.subset(keep)
            out[t.id] = PointMatches(sub.meas_idx, sub.landmark_row - lo, sub.distance)
        return out

    def register(
        self,
        meas: FrameMeasurements,
        config: RegistrationConfig,
        seed: int,
        priors: dict[str, PosePrior | MotionGate] | None = None,
    ) -> dict[str, FrameRegistration]:
        """Frame-based registration of ``meas`` to every active map (one matching pass);
        ``priors`` holds what the robot's kinematics say of a map's pose of the frame."""
        matches = self.match(meas, config)
        priors = priors or {}
        out = {}
        for t in self.active():
            prior = priors.get(t.id)
            result = register_frame(
                meas,
                t.map.landmarks(),
                config,
                seed=seed,
                T_map_cam_guess=t.T_map_cam_last if prior is None else prior.T_map_cam,
                matches=matches[t.id],
                prior=prior,
            )
            out[t.id] = FrameRegistration(result, matches[t.id])
        return out


class _CombinedIndex:
    """Every active map's descriptors stacked, owners as rows of the stacked landmarks."""

    def __init__(self, views: list[LandmarkView]):
        self.views = list(views)
        counts = [len(v.point_ids) for v in views]
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if views and any(len(v.descriptors) for v in views):
            self.descriptors = np.vstack([v.descriptors for v in views]).astype(np.float32)
            self.owner = np.concatenate(
                [v.descriptor_owner + off for v, off in zip(views, self.offsets[:-1], strict=True)]
            ).astype(np.int64)
        else:
            self.descriptors = np.zeros((0, 128), np.float32)
            self.owner = np.zeros(0, np.int64)
        # The matcher's kd-tree index over ``descriptors``, built at the first query.
        self.cache: dict = {}

    def built_from(self, views: list[LandmarkView]) -> bool:
        return len(views) == len(self.views) and all(
            a is b for a, b in zip(views, self.views, strict=True)
        )
