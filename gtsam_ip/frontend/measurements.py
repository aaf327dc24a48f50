"""What the front end extracts from one RGB-D frame (method.md, "Terms").

All geometry is in the camera's optical frame of that frame (``*_cam``).
Planes follow GTSAM's OrientedPlane3 convention ``n . x + d = 0`` with a unit
normal and ``d > 0`` (the normal faces the camera, api_notes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gtsam_ip.types import Intrinsics, RGBDFrame


@dataclass
class PointMeasurements:
    """SIFT keypoints with valid depth, back-projected; arrays share their first axis N."""

    p_cam: np.ndarray  # (N, 3) float64, metres
    uv: np.ndarray  # (N, 2) float64, pixel coordinates (x right, y down)
    descriptors: np.ndarray  # (N, 128) float32
    segment: np.ndarray  # (N,) int32, the segment id of the pixel, -1 when none
    colors: np.ndarray | None = None  # (N, 3) uint8

    def __len__(self) -> int:
        return int(self.p_cam.shape[0])

    @classmethod
    def empty(cls) -> PointMeasurements:
        return cls(
            p_cam=np.zeros((0, 3)),
            uv=np.zeros((0, 2)),
            descriptors=np.zeros((0, 128), np.float32),
            segment=np.zeros(0, np.int32),
            colors=np.zeros((0, 3), np.uint8),
        )

    def subset(self, idx: np.ndarray) -> PointMeasurements:
        return PointMeasurements(
            p_cam=self.p_cam[idx],
            uv=self.uv[idx],
            descriptors=self.descriptors[idx],
            segment=self.segment[idx],
            colors=None if self.colors is None else self.colors[idx],
        )


@dataclass
class PlaneMeasurement:
    """A dominant plane fitted to the depth, with (a subsample of) its inlier points."""

    plane_cam: np.ndarray  # (4,) [nx, ny, nz, d], |n| = 1, d > 0
    points_cam: np.ndarray  # (M, 3) inlier points (subsampled), metres
    num_inlier_pixels: int
    segment: int  # the segment id this plane forms


@dataclass
class Segment:
    """A group of a frame's measurements from depth-based segmentation."""

    id: int
    kind: str  # "plane" or "cluster"
    num_pixels: int
    num_points: int  # point measurements (keypoints) in the segment
    centroid_cam: np.ndarray  # (3,) centroid of the segment's 3D points
    plane: int | None = None  # index into FrameMeasurements.planes for plane segments
    ignored: bool = False  # fewer measurements than the configured minimum

    @property
    def num_measurements(self) -> int:
        """|S^j|: point measurements plus one for a plane segment's plane."""
        return self.num_points + (1 if self.plane is not None else 0)


@dataclass
class FrameMeasurements:
    """Everything the front end extracts from one frame."""

    frame_index: int
    timestamp_ns: int
    intrinsics: Intrinsics
    points: PointMeasurements
    planes: list[PlaneMeasurement]
    segments: list[Segment]
    #: (H, W) int32 segment id per pixel, -1 for pixels in no segment.
    segment_labels: np.ndarray
    #: Per-segment coloured points for models: segment id -> ((K, 3) float64 p_cam,
    #: (K, 3) uint8 rgb), subsampled by the front end.
    segment_clouds: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    timing_ms: dict[str, float] = field(default_factory=dict)
    #: The frame the measurements came from (for TSDF models and debugging), or None.
    frame: RGBDFrame | None = None
    #: What the caller's ``beside_sift`` work returned (``FrontEnd.process``), or None.
    beside_sift: Any = None

    def segment_by_id(self, segment_id: int) -> Segment:
        for s in self.segments:
            if s.id == segment_id:
                return s
        raise KeyError(segment_id)

    def active_segment_ids(self) -> list[int]:
        """Ids of the segments that are not ignored."""
        return [s.id for s in self.segments if not s.ignored]
