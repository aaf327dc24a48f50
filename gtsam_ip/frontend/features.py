"""SIFT point measurements: keypoints with valid depth, back-projected into the camera frame.

Lens distortion: keypoints are found in the image as recorded, so a distorted camera's
pixel coordinates are undistorted (OpenCV's iterative inverse of the plumb_bob model) before
back-projection; registered depth shares the colour camera's pixel grid, so the depth read
at the recorded pixel belongs to the undistorted ray. Without distortion nothing changes.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable

import cv2
import numpy as np

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.types import Intrinsics

log = logging.getLogger(__name__)


class SiftDetector:
    """One reusable cv2.SIFT instance (creating it per frame costs more than it should).

    ``detect`` only touches OpenCV, which releases the GIL, so it runs well in a worker
    thread beside the numpy depth geometry.
    """

    def __init__(self, config: FrontendConfig):
        self._sift = cv2.SIFT_create(
            nfeatures=config.max_keypoints,
            nOctaveLayers=config.sift_octave_layers,
            contrastThreshold=config.sift_contrast_threshold,
            edgeThreshold=config.sift_edge_threshold,
            sigma=config.sift_sigma,
        )
        self._max = config.max_keypoints

    def detect(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints of an (H, W, 3) uint8 RGB image.

        Returns ``uv`` (N, 2) float64 pixel coordinates (OpenCV convention: integer
        coordinates at pixel centres) and descriptors (N, 128) float32, in a canonical
        order (by pixel row, then column) so that the result does not depend on
        OpenCV's threading.
        """
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        keypoints, descriptors = self._sift.detectAndCompute(grey, None)
        if not keypoints or descriptors is None:
            return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
        uv = np.array([kp.pt for kp in keypoints], dtype=np.float64).reshape(-1, 2)
        extra = np.array([(kp.size, kp.angle, kp.response) for kp in keypoints]).reshape(-1, 3)
        keys = (extra[:, 1], extra[:, 0], uv[:, 0], uv[:, 1])
        order = np.lexsort(keys)
        if order.size > self._max:  # OpenCV keeps response ties at the cut: keep the best
            best = np.lexsort((*keys, -extra[:, 2]))[: self._max]
            order = order[np.isin(order, best)]
        return uv[order], np.ascontiguousarray(descriptors[order], dtype=np.float32)


def depth_at_keypoints(
    depth: np.ndarray, uv: np.ndarray, depth_edge_m: float | Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Depth at each keypoint's nearest pixel and whether it is usable.

    A keypoint is usable when its pixel is inside the image with finite depth and, if the
    threshold is positive, the spread (max - min) of the finite depths of its 3x3
    neighbourhood is at most the threshold: on a depth discontinuity the rounded pixel may
    belong to either surface. ``depth_edge_m`` is a number or a function of the depths
    (the threshold at each keypoint's depth). Returns ``(z, ok)``, both (N,).
    """
    h, w = depth.shape
    n = uv.shape[0]
    col = np.rint(uv[:, 0]).astype(np.int64)
    row = np.rint(uv[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    z = np.full(n, np.nan)
    z[inside] = depth[row[inside], col[inside]]
    ok = inside & np.isfinite(z)
    threshold = _threshold_at(depth_edge_m, z[ok])
    if ok.any() and np.any(threshold > 0):
        offsets = np.arange(-1, 2)
        rr = np.clip(row[ok, None, None] + offsets[None, :, None], 0, h - 1)
        cc = np.clip(col[ok, None, None] + offsets[None, None, :], 0, w - 1)
        patch = depth[rr, cc].reshape(-1, 9)
        # The centre is finite, so nanmax/nanmin see at least one value.
        spread = np.nanmax(patch, axis=1) - np.nanmin(patch, axis=1)
        idx = np.flatnonzero(ok)
        ok[idx[(threshold > 0) & (spread > threshold)]] = False
    return z, ok


def _threshold_at(threshold, z: np.ndarray) -> np.ndarray:
    """A threshold given as a number or a function of depth, evaluated at depths ``z``."""
    if callable(threshold):
        return np.asarray(threshold(z), dtype=float)
    return np.full(z.shape, float(threshold))


def fit_keypoint_depth(
    depth: np.ndarray,
    uv: np.ndarray,
    z_nearest: np.ndarray,
    ok: np.ndarray,
    window: int,
    max_deviation_m: float | Callable[[np.ndarray], np.ndarray],
) -> np.ndarray:
    """Depth at sub-pixel keypoints from an affine fit of inverse depth over a window.

    On a plane, 1/z is exactly affine in (u, v), so the fit is unbiased on planar patches
    and averages independent per-pixel noise over the window's valid pixels. Pixels
    further than ``max_deviation_m`` (a number, or a function of depth evaluated at
    ``z_nearest``) from the nearest pixel's depth ``z_nearest`` belong to another surface and
    are left out (where the threshold is positive). Keypoints
    with fewer than 6 valid pixels in the window (or not ``ok``) keep NaN; the caller
    falls back to the nearest pixel. Returns (N,) depths.
    """
    h, w = depth.shape
    n = uv.shape[0]
    out = np.full(n, np.nan)
    idx = np.flatnonzero(ok)
    if window < 3 or idx.size == 0:
        return out
    r = window // 2
    offsets = np.arange(-r, r + 1)
    col = np.rint(uv[idx, 0]).astype(np.int64)
    row = np.rint(uv[idx, 1]).astype(np.int64)
    rr = row[:, None, None] + offsets[None, :, None]
    cc = col[:, None, None] + offsets[None, None, :]
    inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    vals = depth[np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1)]
    valid = inside & np.isfinite(vals) & (vals > 0)
    limit = _threshold_at(max_deviation_m, z_nearest[idx])
    if np.any(limit > 0):
        near = np.abs(vals - z_nearest[idx, None, None]) <= limit[:, None, None]
        valid &= near | (limit <= 0)[:, None, None]
    inv = np.where(valid, 1.0 / np.where(valid, vals, 1.0), 0.0).reshape(len(idx), -1)
    m = valid.reshape(len(idx), -1).astype(float)
    # Design matrix [1, du, dv] relative to the sub-pixel keypoint: the intercept is the fit there.
    shape = (len(idx), window, window)
    du = np.broadcast_to(cc - uv[idx, 0, None, None], shape).reshape(len(idx), -1)
    dv = np.broadcast_to(rr - uv[idx, 1, None, None], shape).reshape(len(idx), -1)
    A = np.stack([np.ones_like(du), du, dv], axis=2) * m[:, :, None]
    AtA = np.einsum("nki,nkj->nij", A, A)
    Atb = np.einsum("nki,nk->ni", A, inv)
    enough = m.sum(axis=1) >= 6
    det = np.linalg.det(AtA)
    good = enough & (np.abs(det) > 1e-9)
    if good.any():
        sol = np.linalg.solve(AtA[good], Atb[good][:, :, None])[:, 0, 0]
        z = np.where(sol > 0, 1.0 / np.where(sol > 0, sol, 1.0), np.nan)
        out[idx[good]] = z
    return out


#: Iterations of OpenCV's undistortion: 40 reach 1e-12 px on the TUM freiburg1 lens
#: (k1 = 0.26) at the image corners, where OpenCV's default 5 leave 0.1 px.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)


def undistort_pixels(uv: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Ideal pinhole pixel coordinates (N, 2) of pixels ``uv`` (N, 2) of the recorded
    (distorted) image; ``uv`` itself when the camera has no distortion."""
    if intrinsics.distortion is None or len(uv) == 0:
        return uv
    K = intrinsics.K  # noqa: N806
    pts = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(pts, K, intrinsics.dist_coeffs(), P=K, criteria=_UNDISTORT_CRITERIA)
    return ideal.reshape(-1, 2)


@functools.lru_cache(maxsize=8)
def pixel_rays(intrinsics: Intrinsics) -> np.ndarray:
    """(H, W, 2) float32: the ray through each pixel centre as ``(x / z, y / z)`` in the
    camera frame, lens distortion undone, so that ``p_cam = z * (x/z, y/z, 1)``.

    Computed once per camera (~80 ms at 640x480) and cached; read-only.
    """
    h, w = intrinsics.height, intrinsics.width
    v, u = np.mgrid[0:h, 0:w]
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)
    ideal = undistort_pixels(uv, intrinsics)
    rays = np.empty((h * w, 2), np.float32)
    rays[:, 0] = (ideal[:, 0] - intrinsics.cx) / intrinsics.fx
    rays[:, 1] = (ideal[:, 1] - intrinsics.cy) / intrinsics.fy
    rays = rays.reshape(h, w, 2)
    rays.setflags(write=False)
    return rays


def backproject(uv: np.ndarray, z: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Camera-frame points (N, 3) of recorded pixels ``uv`` (N, 2) at z-depths ``z`` (N,)
    (undistorted first when the camera has distortion)."""
    uv = undistort_pixels(uv, intrinsics)
    x = (uv[:, 0] - intrinsics.cx) / intrinsics.fx * z
    y = (uv[:, 1] - intrinsics.cy) / intrinsics.fy * z
    return np.column_stack([x, y, z]).astype(np.float64)
