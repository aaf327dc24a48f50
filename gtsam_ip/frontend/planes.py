"""Dominant planes (table, walls) from the depth image, by a vectorised RANSAC.

All geometry is in the camera frame. Planes are ``[nx, ny, nz, d]`` with ``n . x + d = 0``,
``|n| = 1`` and ``d > 0``: the normal faces the camera (GTSAM's OrientedPlane3 cannot see a
flipped sign, api_notes).

The RANSAC runs on an organized cloud subsampled by ``plane_stride``. Each hypothesis is
three points close together in the image (a local sample lands on one surface far more
often than three global ones), hypotheses are scored together on a random subset of the
cloud by one matrix product, the best one's inliers are re-fitted by least squares, and a
plane is kept only when it is large (``plane_min_area_m2``, ``plane_min_inlier_fraction``)
so that the faces of objects on a table stay clusters.
"""

from __future__ import annotations

import logging

import numpy as np

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.features import pixel_rays
from gtsam_ip.geometry import normalize_plane
from gtsam_ip.types import Intrinsics

log = logging.getLogger(__name__)

#: The cosine between a plane's normal and the viewing ray is clipped to this in the area
#: estimate, so that a plane seen at a grazing angle does not get an unbounded area.
_MIN_VIEW_COSINE = 0.1


def organized_cloud(depth: np.ndarray, intrinsics: Intrinsics, stride: int) -> np.ndarray:
    """(h, w, 3) float32 camera-frame points of every ``stride``-th pixel; NaN where invalid.

    Cell (i, j) is pixel (column ``j * stride``, row ``i * stride``); ``depth`` holds
    z-depths in metres with NaN where invalid. float32 is ample for metres and halves the
    memory traffic of the per-pixel geometry. A camera with lens distortion back-projects
    each pixel along its undistorted ray (:func:`~gtsam_ip.frontend.features.pixel_rays`,
    cached per camera).
    """
    z = depth[::stride, ::stride]
    h, w = z.shape
    cloud = np.empty((h, w, 3), np.float32)
    if intrinsics.distortion is not None:
        rays = pixel_rays(intrinsics)[::stride, ::stride]
        np.multiply(rays[..., 0], z, out=cloud[..., 0])
        np.multiply(rays[..., 1], z, out=cloud[..., 1])
        cloud[..., 2] = z
        return cloud
    u = np.arange(0, depth.shape[1], stride, dtype=np.float64)
    v = np.arange(0, depth.shape[0], stride, dtype=np.float64)
    np.multiply(
        ((u - intrinsics.cx) / intrinsics.fx).astype(np.float32)[None, :], z, out=cloud[..., 0]
    )
    np.multiply(
        ((v - intrinsics.cy) / intrinsics.fy).astype(np.float32)[:, None], z, out=cloud[..., 1]
    )
    cloud[..., 2] = z
    return cloud


def inlier_threshold(z: np.ndarray, config: FrontendConfig) -> np.ndarray:
    """Point-to-plane inlier distance at z-depth ``z`` (grows with depth^2 like the noise)."""
    return config.plane_distance_m + config.plane_distance_per_m2 * z * z


def orient_plane(n: np.ndarray, d: float) -> np.ndarray:
    """``[n, d]`` normalised so that |n| = 1 and d >= 0 (the normal faces the camera)."""
    return normalize_plane(np.array([*n, d], dtype=np.float64))


def fit_plane_lsq(points: np.ndarray) -> np.ndarray:
    """Least-squares plane (total least squares, via the SVD of the centred points)."""
    points = np.asarray(points, dtype=np.float64)
    centroid = points.mean(axis=0)
    centred = points - centroid
    # The 3x3 scatter's smallest eigenvector is the SVD's last right singular vector.
    _, vecs = np.linalg.eigh(centred.T @ centred)
    n = vecs[:, 0]
    return orient_plane(n, -float(n @ centroid))


def _hypotheses(
    pts: np.ndarray,
    grid_index: np.ndarray,
    available: np.ndarray,
    config: FrontendConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Random local 3-point plane hypotheses: unit normals (H, 3) and offsets (H,)."""
    h, w = grid_index.shape
    candidates = np.flatnonzero(available)
    k = config.plane_iterations
    first = candidates[rng.integers(0, candidates.size, k)]
    flat_grid = np.flatnonzero(grid_index.ravel() >= 0)  # valid cells in raster order
    cell = flat_grid[first]
    r0, c0 = cell // w, cell % w
    radius = max(config.plane_sample_radius_px / config.plane_stride, 2.0)
    angle = rng.uniform(0.0, 2.0 * np.pi, k)
    turn = angle + np.pi / 2 + rng.uniform(-np.pi / 4, np.pi / 4, k)
    out = [first]
    ok = np.ones(k, bool)
    for a in (angle, turn):
        rad = rng.uniform(radius / 3, radius, k)
        r = np.rint(r0 + rad * np.sin(a)).astype(np.int64)
        c = np.rint(c0 + rad * np.cos(a)).astype(np.int64)
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        idx = np.full(k, -1, np.int64)
        idx[inside] = grid_index[r[inside], c[inside]]
        ok &= idx >= 0
        idx[idx < 0] = 0
        ok &= available[idx]
        out.append(idx)
    p0, p1, p2 = (pts[i].astype(np.float64) for i in out)
    normals = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(normals, axis=1)
    ok &= norm > 1e-9
    normals = normals[ok] / norm[ok, None]
    return normals, -np.einsum("ij,ij->i", normals, p0[ok])


def _inliers(pts: np.ndarray, thr: np.ndarray, plane: np.ndarray) -> np.ndarray:
    p = plane.astype(pts.dtype)
    return np.abs(pts @ p[:3] + p[3]) < thr


def _area(pts: np.ndarray, plane: np.ndarray, intrinsics: Intrinsics, stride: int) -> float:
    """Surface area (m^2) covered by cloud samples ``pts`` lying on ``plane``."""
    pts = np.asarray(pts, dtype=np.float64)
    z = pts[:, 2]
    footprint = (stride * z / intrinsics.fx) * (stride * z / intrinsics.fy)
    cosine = np.abs(pts @ plane[:3]) / np.linalg.norm(pts, axis=1)
    return float(np.sum(footprint / np.maximum(cosine, _MIN_VIEW_COSINE)))


def fit_planes(
    cloud: np.ndarray,
    intrinsics: Intrinsics,
    config: FrontendConfig,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """The dominant planes of an organized cloud (from :func:`organized_cloud` at
    ``config.plane_stride``), in extraction order (each the best-supported plane of the
    points the earlier ones left), each ``[n, d]`` facing the camera."""
    h, w, _ = cloud.shape
    flat = cloud.reshape(-1, 3)
    valid = np.isfinite(flat[:, 2])
    pts = flat[valid]
    n_valid = pts.shape[0]
    if n_valid < 3 or config.max_planes == 0:
        return []
    grid_index = np.full(h * w, -1, np.int64)
    grid_index[valid] = np.arange(n_valid)
    grid_index = grid_index.reshape(h, w)
    thr = inlier_threshold(pts[:, 2], config)
    available = np.ones(n_valid, bool)
    min_count = max(3, int(np.ceil(config.plane_min_inlier_fraction * n_valid)))
    planes: list[np.ndarray] = []
    for _ in range(config.max_planes):
        n_available = int(available.sum())
        if n_available < min_count:
            break
        normals, offsets = _hypotheses(pts, grid_index, available, config, rng)
        if normals.shape[0] == 0:
            break
        candidates = np.flatnonzero(available)
        m = min(config.plane_score_points, candidates.size)
        subset = candidates[rng.integers(0, candidates.size, m)]
        residual = pts[subset] @ normals.T.astype(pts.dtype)
        residual += offsets.astype(pts.dtype)[None, :]
        np.abs(residual, out=residual)
        scores = np.count_nonzero(residual < thr[subset, None], axis=0)
        best = int(np.argmax(scores))
        plane = orient_plane(normals[best], offsets[best])
        inliers = available & _inliers(pts, thr, plane)
        for _ in range(config.plane_refine_iterations):
            if inliers.sum() < 3:
                break
            plane = fit_plane_lsq(pts[inliers])
            inliers = available & _inliers(pts, thr, plane)
        count = int(inliers.sum())
        area = _area(pts[inliers], plane, intrinsics, config.plane_stride) if count else 0.0
        if count < min_count or area < config.plane_min_area_m2:
            log.debug("plane rejected: %d inliers (min %d), %.3f m^2", count, min_count, area)
            break
        planes.append(plane)
        available &= ~inliers
    if len(planes) > 1:
        # An earlier plane took the later ones' points near their intersection: re-fit each
        # on the points it is the closest plane to.
        closest = _closest_plane(pts, planes, thr)
        for k in range(len(planes)):
            mine = closest == k
            if mine.sum() >= 3:
                planes[k] = fit_plane_lsq(pts[mine])
    return planes


def _closest_plane(pts: np.ndarray, planes: list[np.ndarray], thr: np.ndarray) -> np.ndarray:
    """Index of the closest plane within ``thr`` of each point of ``pts`` (..., 3), else -1.

    One fused pass per plane over x, y, z is ~4x faster than an (N, P) matrix product.
    """
    x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
    best = np.full(z.shape, np.inf, pts.dtype)
    labels = np.full(z.shape, -1, np.int32)
    dist = np.empty(z.shape, pts.dtype)
    for k, plane in enumerate(planes):
        n0, n1, n2, d = plane.astype(pts.dtype)
        np.multiply(x, n0, out=dist)
        dist += y * n1
        dist += z * n2
        dist += d
        np.abs(dist, out=dist)
        better = (dist < best) & (dist < thr)  # NaN points are never better
        labels[better] = k
        np.copyto(best, dist, where=better)
    return labels


def label_plane_pixels(
    cloud: np.ndarray, planes: list[np.ndarray], config: FrontendConfig
) -> np.ndarray:
    """(h, w) int32: the index of the closest plane within the inlier distance, else -1."""
    if not planes:
        return np.full(cloud.shape[:2], -1, np.int32)
    return _closest_plane(cloud, planes, inlier_threshold(cloud[..., 2], config))
