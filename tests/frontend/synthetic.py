"""Analytically ray-cast RGB-D frames of a table top with boxes, with known ground truth.

World frame: z up, the table top is the plane z = 0. The camera looks along +y, pitched
down. Depth is the exact z-depth of the first surface hit by each pixel's ray, plus
optional depth-dependent Gaussian noise (a Kinect-like model); the RGB is a seeded
multi-scale noise texture (so SIFT finds keypoints) shaded per surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gtsam_ip.geometry import make_T
from gtsam_ip.types import FETCH_HEAD_CAMERA, FrameGroundTruth, Intrinsics, RGBDFrame

TABLE_ID = -2
WALL_ID = -3
FLOOR_ID = -4


@dataclass
class Box:
    """An upright box resting on the table: ``center_xy`` in the world, ``size`` (x, y, z)."""

    center_xy: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0
    textured: bool = True
    gray: int = 200  # the flat colour of an untextured box


@dataclass
class Scene:
    boxes: list[Box] = field(default_factory=list)
    camera_height: float = 0.9
    camera_pitch: float = np.deg2rad(45.0)
    table_x: tuple[float, float] = (-0.7, 0.7)
    table_y: tuple[float, float] = (0.2, 1.6)
    wall_y: float | None = None  # a wall (plane y = wall_y) behind the table
    floor_z: float | None = -0.75
    textured: bool = True  # False: the whole image is one flat grey (no SIFT keypoints)
    table_textured: bool = True  # False: a flat table, so keypoints come from the boxes


def camera_pose(scene: Scene) -> np.ndarray:
    """T_world_cam of the scene's camera (optical frame: z forward, x right, y down)."""
    c, s = np.cos(scene.camera_pitch), np.sin(scene.camera_pitch)
    x = np.array([1.0, 0.0, 0.0])
    z = np.array([0.0, c, -s])
    y = np.cross(z, x)
    return make_T(np.column_stack([x, y, z]), [0.0, 0.0, scene.camera_height])


def plane_in_camera(n_world: np.ndarray, d_world: float, T_world_cam: np.ndarray) -> np.ndarray:
    """A world plane n . x + d = 0 expressed in the camera frame, facing the camera (d > 0)."""
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    n_cam = R.T @ n_world
    d_cam = float(n_world @ t + d_world)
    plane = np.array([*n_cam, d_cam])
    return plane if d_cam > 0 else -plane


def table_plane_cam(scene: Scene) -> np.ndarray:
    return plane_in_camera(np.array([0.0, 0.0, 1.0]), 0.0, camera_pose(scene))


def wall_plane_cam(scene: Scene) -> np.ndarray:
    assert scene.wall_y is not None
    return plane_in_camera(np.array([0.0, 1.0, 0.0]), -scene.wall_y, camera_pose(scene))


def _texture(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """(h, w) float in [0, 1]: sum of nearest-upsampled random grids at several scales."""
    out = np.zeros((h, w))
    for cell, weight in [(32, 0.35), (16, 0.3), (8, 0.2), (4, 0.15)]:
        g = rng.random((h // cell + 2, w // cell + 2))
        out += weight * np.kron(g, np.ones((cell, cell)))[:h, :w]
    return out


def distort_normalized(
    x: np.ndarray, y: np.ndarray, k: tuple[float, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """The plumb_bob model (k1, k2, p1, p2, k3) on normalised image coordinates."""
    k1, k2, p1, p2, k3 = k
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def undistort_normalized(
    xd: np.ndarray, yd: np.ndarray, k: tuple[float, ...], iterations: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`distort_normalized` by Newton's method (independent of OpenCV,
    to test the front end's undistortion against)."""
    xd, yd = np.asarray(xd, dtype=float), np.asarray(yd, dtype=float)
    x, y = xd.copy(), yd.copy()
    h = 1e-7
    for _ in range(iterations):
        fx, fy = distort_normalized(x, y, k)
        ex, ey = fx - xd, fy - yd
        ax, ay = distort_normalized(x + h, y, k)
        bx, by = distort_normalized(x, y + h, k)
        j11, j21 = (ax - fx) / h, (ay - fy) / h
        j12, j22 = (bx - fx) / h, (by - fy) / h
        det = j11 * j22 - j12 * j21
        x = x - (j22 * ex - j12 * ey) / det
        y = y - (-j21 * ex + j11 * ey) / det
    return x, y


def render(
    scene: Scene,
    intrinsics: Intrinsics = FETCH_HEAD_CAMERA,
    noise: bool = True,
    seed: int = 0,
    index: int = 0,
) -> RGBDFrame:
    """Ray-cast ``scene``; the ground truth's instance mask holds the box index (-1 elsewhere).

    A camera with lens distortion (plumb_bob) records each pixel along its distorted ray."""
    rng = np.random.default_rng(seed)
    h, w = intrinsics.height, intrinsics.width
    T = camera_pose(scene)
    R, o = T[:3, :3], T[:3, 3]
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    x, y = (u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy
    if intrinsics.distortion is not None:  # each pixel sees along its undistorted ray
        x, y = undistort_normalized(x, y, intrinsics.distortion)
    rays_cam = np.stack([x, y, np.ones_like(u)], axis=-1)
    d = rays_cam @ R.T  # world ray per pixel; its parameter t is the camera z-depth
    depth = np.full((h, w), np.inf)
    surface = np.full((h, w), -1, np.int32)
    shade = np.ones((h, w))
    flat = np.full((h, w), np.nan)  # the grey of untextured surfaces

    def take(t: np.ndarray, hit: np.ndarray, sid: int, brightness: float, grey=np.nan) -> None:
        closer = hit & (t > 0) & (t < depth)
        depth[closer] = t[closer]
        surface[closer] = sid
        shade[closer] = brightness
        flat[closer] = grey

    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / d[..., 2]
        p = o + t[..., None] * d
        on_table = (p[..., 0] > scene.table_x[0]) & (p[..., 0] < scene.table_x[1])
        on_table &= (p[..., 1] > scene.table_y[0]) & (p[..., 1] < scene.table_y[1])
        take(t, on_table, TABLE_ID, 0.9, np.nan if scene.table_textured else 90.0)
        if scene.floor_z is not None:
            t = (scene.floor_z - o[2]) / d[..., 2]
            take(t, np.isfinite(t), FLOOR_ID, 0.5)
        if scene.wall_y is not None:
            t = (scene.wall_y - o[1]) / d[..., 1]
            take(t, np.isfinite(t), WALL_ID, 0.7)
        for k, box in enumerate(scene.boxes):
            c, s = np.cos(box.yaw), np.sin(box.yaw)
            R_wb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            center = np.array([box.center_xy[0], box.center_xy[1], box.size[2] / 2])
            o_b = R_wb.T @ (o - center)
            d_b = d @ R_wb
            half = np.asarray(box.size) / 2
            t1 = (-half - o_b) / d_b
            t2 = (half - o_b) / d_b
            t_near = np.max(np.minimum(t1, t2), axis=-1)
            t_far = np.min(np.maximum(t1, t2), axis=-1)
            take(t_near, t_far >= t_near, k, 1.0, np.nan if box.textured else box.gray)

    valid = np.isfinite(depth)
    if noise:
        sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2  # Kinect-like axial noise, metres
        noise_m = rng.normal(size=depth.shape) * np.where(valid, sigma, 0.0)
        depth = np.where(valid, depth + noise_m, depth)
    depth = np.where(valid, depth, np.nan).astype(np.float32)

    if scene.textured:
        grey = np.clip(255 * _texture(h, w, rng) * shade, 0, 255)
        grey = np.where(np.isnan(flat), grey, flat)
    else:
        grey = np.full((h, w), 128.0)
    grey[~valid] = 0
    rgb = np.repeat(grey[..., None], 3, axis=-1)
    rgb[..., 0] *= 0.95
    rgb = np.clip(rgb, 0, 255).astype(np.uint8)
    mask = np.where(surface >= 0, surface, -1).astype(np.int32)
    gt = FrameGroundTruth(T_world_cam=T, instance_mask=mask)
    return RGBDFrame(
        rgb=rgb,
        depth=depth,
        intrinsics=intrinsics,
        timestamp_ns=index * 100_000_000,
        index=index,
        ground_truth=gt,
    )


def table_scene(**kwargs) -> Scene:
    """Two separated textured boxes on the table (ground truth instance 0 and 1)."""
    boxes = [
        Box(center_xy=(-0.15, 0.85), size=(0.10, 0.08, 0.12)),
        Box(center_xy=(0.15, 0.95), size=(0.12, 0.10, 0.08), yaw=0.4),
    ]
    return Scene(boxes=kwargs.pop("boxes", boxes), **kwargs)
