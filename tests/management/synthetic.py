"""A constructed tabletop for map-management tests: a fixed camera, a textured table plane and
rigid objects with known poses, measured as the front end would give them.

The camera frame is the world frame (the camera never moves). The table is the plane
y = 0.3 (camera y points down) carrying textured points; each object is a box of points
with unique descriptors. Every object has a pose per frame (``T_cam_obj``), so a test moves
objects between frames and knows which landmark came from which object. Segments: 0 is
the table (a plane segment), then one cluster per object unless objects are given the same
segment (touching objects the depth segmentation would merge).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.frontend.measurements import (
    FrameMeasurements,
    PlaneMeasurement,
    PointMeasurements,
    Segment,
)
from gtsam_ip.geometry import make_T, transform_points
from gtsam_ip.types import FETCH_HEAD_CAMERA

K = FETCH_HEAD_CAMERA
TABLE_Y = 0.3  # the table plane, y = 0.3 in the camera frame (0.3 m below the camera axis)


@dataclass
class SceneObject:
    name: str
    p_obj: np.ndarray  # (N, 3) points in the object frame
    descriptors: np.ndarray  # (N, 128)
    T_cam_obj: np.ndarray  # noqa: N815 - the current pose
    segment: int


@dataclass
class Tabletop:
    seed: int = 0
    table_points: int = 200
    objects: dict[str, SceneObject] = field(default_factory=dict)
    #: Every object's descriptors, removed objects included (for origin_of).
    catalog: dict[str, np.ndarray] = field(default_factory=dict)
    noise_px: float = 0.3
    noise_depth_m: float = 0.0008

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        n = self.table_points
        x = self.rng.uniform(-0.45, 0.45, n)
        z = self.rng.uniform(0.6, 1.3, n)
        self.table_p = np.stack([x, np.full(n, TABLE_Y), z], axis=1)
        self.table_desc = self._descriptors(n)

    def _descriptors(self, n: int) -> np.ndarray:
        return (self.rng.random((n, 128)) * 100).astype(np.float32)

    def add_box(
        self,
        name: str,
        centre_xz: tuple[float, float],
        size: tuple[float, float, float] = (0.08, 0.1, 0.08),
        points: int = 90,
        segment: int | None = None,
    ) -> SceneObject:
        """A box standing on the table, ``points`` texture points on its visible faces."""
        sx, sy, sz = size
        # Points on the front (-z) face, the top (-y) face and a side: seen by the camera.
        rng = self.rng
        k = points // 3
        front = np.stack(
            [rng.uniform(-sx / 2, sx / 2, k), rng.uniform(-sy / 2, sy / 2, k), np.full(k, -sz / 2)],
            axis=1,
        )
        top = np.stack(
            [rng.uniform(-sx / 2, sx / 2, k), np.full(k, -sy / 2), rng.uniform(-sz / 2, sz / 2, k)],
            axis=1,
        )
        m = points - 2 * k
        side = np.stack(
            [np.full(m, -sx / 2), rng.uniform(-sy / 2, sy / 2, m), rng.uniform(-sz / 2, sz / 2, m)],
            axis=1,
        )
        p_obj = np.concatenate([front, top, side])
        T = make_T(t=[centre_xz[0], TABLE_Y - sy / 2, centre_xz[1]])  # noqa: N806
        seg = segment if segment is not None else 1 + len(self.objects)
        obj = SceneObject(name, p_obj, self._descriptors(points), T, seg)
        self.objects[name] = obj
        self.catalog[name] = obj.descriptors
        return obj

    def push(self, name: str, dx: float, dz: float, yaw_rad: float = 0.0) -> None:
        """Slide an object on the table (x, z in the camera frame) and turn it about y."""
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # noqa: N806
        T = self.objects[name].T_cam_obj.copy()  # noqa: N806
        T[:3, :3] = R @ T[:3, :3]
        T[:3, 3] += [dx, 0.0, dz]
        self.objects[name].T_cam_obj = T

    def remove(self, name: str) -> None:
        del self.objects[name]

    # ------------------------------------------------------------------ measuring
    def measure(self, frame_index: int) -> FrameMeasurements:
        parts_p, parts_d, parts_s = [self.table_p], [self.table_desc], [np.zeros(len(self.table_p))]
        for obj in self.objects.values():
            parts_p.append(transform_points(obj.T_cam_obj, obj.p_obj))
            parts_d.append(obj.descriptors)
            parts_s.append(np.full(len(obj.p_obj), obj.segment))
        p = np.concatenate(parts_p)
        desc = np.concatenate(parts_d)
        seg = np.concatenate(parts_s).astype(np.int32)
        z = p[:, 2]
        u = K.fx * p[:, 0] / z + K.cx + self.rng.normal(0, self.noise_px, len(p))
        v = K.fy * p[:, 1] / z + K.cy + self.rng.normal(0, self.noise_px, len(p))
        z = z + self.rng.normal(0, self.noise_depth_m, len(p))
        keep = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height) & (z > 0.2)
        u, v, z, desc, seg = u[keep], v[keep], z[keep], desc[keep], seg[keep]
        p_cam = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=1)
        desc = desc + self.rng.normal(0, 0.5, desc.shape).astype(np.float32)
        points = PointMeasurements(
            p_cam=p_cam,
            uv=np.stack([u, v], axis=1),
            descriptors=desc.astype(np.float32),
            segment=seg,
            colors=np.full((len(seg), 3), 200, np.uint8),
        )
        labels = np.full((K.height, K.width), -1, np.int32)
        segment_ids = sorted({0} | {o.segment for o in self.objects.values()})
        clouds, segments = {}, []
        for sid in segment_ids:
            sel = seg == sid
            for uu, vv in zip(u[sel].astype(int), v[sel].astype(int), strict=True):
                labels[max(vv - 3, 0) : vv + 4, max(uu - 3, 0) : uu + 4] = sid
            clouds[sid] = (p_cam[sel].copy(), np.full((int(sel.sum()), 3), 200, np.uint8))
            centroid = p_cam[sel].mean(axis=0) if sel.any() else np.zeros(3)
            kind = "plane" if sid == 0 else "cluster"
            segments.append(
                Segment(
                    sid,
                    kind,
                    int(np.count_nonzero(labels == sid)),
                    int(sel.sum()),
                    centroid,
                    plane=0 if sid == 0 else None,
                    ignored=int(sel.sum()) + (1 if sid == 0 else 0) < 20,
                )
            )
        noise = self.rng.normal(0, 0.0003, 4)
        plane = np.array([0.0, -1.0, 0.0, TABLE_Y]) + np.array([noise[0], 0, noise[1], noise[2]])
        plane /= np.linalg.norm(plane[:3])
        gx, gz = np.meshgrid(np.linspace(-0.45, 0.45, 20), np.linspace(0.6, 1.3, 20))
        table_pts = np.stack([gx.ravel(), np.full(gx.size, TABLE_Y), gz.ravel()], axis=1)
        planes = [PlaneMeasurement(plane, table_pts, 20000, 0)]
        return FrameMeasurements(
            frame_index=frame_index,
            timestamp_ns=1_000_000_000 + frame_index * 500_000_000,
            intrinsics=K,
            points=points,
            planes=planes,
            segments=segments,
            segment_labels=labels,
            segment_clouds=clouds,
        )

    def origin_of(self, descriptors: np.ndarray) -> list[str]:
        """Which object (or "table") each descriptor came from (nearest stored descriptor)."""
        names = ["table"] * len(self.table_desc)
        stored = [self.table_desc]
        for name, d in self.catalog.items():
            names += [name] * len(d)
            stored.append(d)
        ref = np.concatenate(stored)
        d2 = (descriptors**2).sum(1)[:, None] - 2 * descriptors @ ref.T + (ref**2).sum(1)
        return [names[i] for i in np.argmin(d2, axis=1)]
