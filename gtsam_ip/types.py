"""The data model shared by every stage: RGB-D frames, intrinsics and ground truth.

Conventions
-----------
- ``rgb``: ``(H, W, 3)`` uint8 in RGB order.
- ``depth``: ``(H, W)`` float32 in metres, NaN where invalid (never 0).
- Poses are 4x4 float64 homogeneous matrices named by frame notation:
  ``T_world_cam`` maps a point from camera coordinates into world coordinates
  (``p_world = T_world_cam @ p_cam``). The camera frame is the optical frame
  (z forward, x right, y down).
- ``instance_mask``: ``(H, W)`` int32, the object index per pixel, -1 where no
  object (table, robot, pusher, background).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

DEFAULT_FRAME_ID = "head_camera_rgb_optical_frame"


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of an image of ``width`` x ``height`` pixels (OpenCV pixel centres)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the conventional name
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, float | int]:
        return {
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "width": self.width,
            "height": self.height,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Intrinsics:
        return cls(
            fx=float(d["fx"]),
            fy=float(d["fy"]),
            cx=float(d["cx"]),
            cy=float(d["cy"]),
            width=int(d["width"]),
            height=int(d["height"]),
        )

    @classmethod
    def from_K(cls, K: np.ndarray, width: int, height: int) -> Intrinsics:  # noqa: N803
        K = np.asarray(K, dtype=float).reshape(3, 3)
        return cls(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), width, height)


#: The simulated Fetch head camera (api_notes: fetch_gazebo, 640x480, HFOV 1.047 rad).
FETCH_HEAD_CAMERA = Intrinsics(fx=554.257, fy=554.257, cx=320.5, cy=240.5, width=640, height=480)


@dataclass
class FrameGroundTruth:
    """Ground truth of one frame; every field may be missing."""

    T_world_cam: np.ndarray | None = None
    T_world_obj: dict[str, np.ndarray] = field(default_factory=dict)
    instance_mask: np.ndarray | None = None


@dataclass
class RGBDFrame:
    """One registered RGB-D frame."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    timestamp_ns: int
    index: int
    frame_id: str = DEFAULT_FRAME_ID
    ground_truth: FrameGroundTruth | None = None

    @property
    def timestamp_s(self) -> float:
        return self.timestamp_ns * 1e-9

    def valid_depth_fraction(self) -> float:
        return float(np.isfinite(self.depth).mean()) if self.depth.size else 0.0


@dataclass
class ObjectInfo:
    """An object of a sequence's ground truth, with its mesh in the object frame."""

    name: str
    index: int
    shape: dict[str, Any]
    mesh_vertices: np.ndarray | None = None  # (N, 3) float64, metres, object frame
    mesh_triangles: np.ndarray | None = None  # (M, 3) int64

    def to_dict(self, with_mesh: bool = True) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "index": self.index, "shape": self.shape}
        if with_mesh and self.mesh_vertices is not None and self.mesh_triangles is not None:
            d["mesh"] = {
                "vertices": np.round(self.mesh_vertices, 7).tolist(),
                "triangles": np.asarray(self.mesh_triangles).astype(int).tolist(),
            }
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ObjectInfo:
        mesh = d.get("mesh") or {}
        vertices = mesh.get("vertices")
        triangles = mesh.get("triangles")
        return cls(
            name=str(d["name"]),
            index=int(d["index"]),
            shape=dict(d.get("shape", {})),
            mesh_vertices=None if vertices is None else np.asarray(vertices, dtype=float),
            mesh_triangles=None if triangles is None else np.asarray(triangles, dtype=np.int64),
        )


@dataclass
class SequenceGroundTruth:
    """Per-sequence ground truth: the objects and the scene document that made the sequence.

    ``scene`` is the JSON-serialisable scene document (scene file, seed, renderer,
    noise model, ...) without the objects, which live in ``objects``.
    """

    objects: list[ObjectInfo] = field(default_factory=list)
    scene: dict[str, Any] = field(default_factory=dict)

    def object_by_index(self, index: int) -> ObjectInfo:
        for obj in self.objects:
            if obj.index == index:
                return obj
        raise KeyError(index)

    def to_document(self) -> dict[str, Any]:
        """The scene document as written to ``/ground_truth/scene`` and ``scene.json``."""
        return {**self.scene, "objects": [o.to_dict() for o in self.objects]}

    @classmethod
    def from_document(cls, doc: dict[str, Any]) -> SequenceGroundTruth:
        doc = dict(doc)
        objects = [ObjectInfo.from_dict(o) for o in doc.pop("objects", [])]
        return cls(objects=objects, scene=doc)
