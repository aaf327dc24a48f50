"""The per-frame front end: SIFT points, dominant planes and depth segments of one RGB-D frame.

SIFT (OpenCV, which releases the GIL) runs in a worker thread while the numpy depth
geometry (planes, then segmentation) runs in the calling thread; the two meet to give each
point measurement the segment of its pixel. Everything is in the frame's camera frame.
"""

from __future__ import annotations

import concurrent.futures
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from gtsam_ip.errors import InputError
from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.features import (
    SiftDetector,
    backproject,
    depth_at_keypoints,
    fit_keypoint_depth,
)
from gtsam_ip.frontend.measurements import (
    FrameMeasurements,
    PlaneMeasurement,
    PointMeasurements,
    Segment,
)
from gtsam_ip.frontend.planes import fit_planes, label_plane_pixels, organized_cloud
from gtsam_ip.frontend.segmentation import segment_grid, upsample_labels
from gtsam_ip.types import RGBDFrame

log = logging.getLogger(__name__)


@dataclass
class _Geometry:
    """What the depth geometry gives, before the keypoints join it."""

    planes: list[np.ndarray]  # [n, d] per plane, facing the camera
    plane_points: list[np.ndarray]  # (M, 3) inlier subsample per plane
    labels: np.ndarray  # (H, W) int32 segment ids
    num_segments: int
    num_pixels: np.ndarray  # (S,) full-resolution pixels per segment
    centroids: np.ndarray  # (S, 3)
    clouds: dict[int, tuple[np.ndarray, np.ndarray]]
    timing_ms: dict[str, float]


class FrontEnd:
    """Extracts :class:`FrameMeasurements` from RGB-D frames.

    Per frame: SIFT point measurements with valid depth (at most ``max_keypoints``), up to
    ``max_planes`` dominant planes, and segments with ids 0..S-1: one per plane (segment k
    is plane k), then the Euclidean clusters of the other pixels, largest first (ties by
    the raster position of their first pixel). Segments with fewer than
    ``min_segment_measurements`` measurements (points, plus one for a plane) are kept with
    ``ignored=True``. ``timing_ms`` has "sift", "planes", "segmentation", "points" and
    "total" (wall times; SIFT overlaps the two geometry stages).

    ``process`` is deterministic (the plane RANSAC is re-seeded from ``config.seed`` for
    every frame) and not re-entrant: use one FrontEnd per thread. Call :meth:`close` (or
    use it as a context manager) to stop the SIFT worker thread.
    """

    def __init__(self, config: FrontendConfig | None = None):
        self.config = config or FrontendConfig()
        threads = self.config.opencv_threads
        if threads >= 0:
            # Process-wide; one per core measured best on 2 cores with SIFT beside the geometry.
            cv2.setNumThreads(threads if threads > 0 else cv2.getNumberOfCPUs())
        self._sift = SiftDetector(self.config)
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._prefetched: tuple[RGBDFrame, concurrent.futures.Future] | None = None

    def close(self) -> None:
        """Stop the worker thread (a later ``process`` starts a new one)."""
        self._drop_prefetch()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> FrontEnd:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def process(
        self, frame: RGBDFrame, beside_sift: Callable[[], Any] | None = None
    ) -> FrameMeasurements:
        """The measurements of one frame; ``timing_ms`` holds per-stage wall times.

        ``beside_sift``, if given, is called in this thread after the depth geometry while
        SIFT still runs in its worker (work that needs no keypoints, such as the dense
        stage's alignment, fills the wait); its return value is ``out.beside_sift``.
        """
        t_start = time.perf_counter()
        rgb, depth = _checked_images(frame)
        cfg = self.config
        with np.errstate(invalid="ignore"):
            valid = (depth >= cfg.depth_min_m) & (depth <= cfg.depth_max_m)
        depth = np.where(valid, depth, np.float32(np.nan))

        if cfg.threaded:
            future = None
            if self._prefetched is not None and self._prefetched[0] is frame:
                future = self._prefetched[1]
                self._prefetched = None
            self._drop_prefetch()  # one for another frame: not wanted any more
            if future is None:
                future = self._worker().submit(self._timed_sift, rgb)
            try:
                geometry = self._geometry(frame, rgb, depth)
                extra = _timed(beside_sift)
            except BaseException:
                concurrent.futures.wait([future])  # never leave SIFT running on a failure
                raise
            uv, descriptors, sift_ms = future.result()
        else:
            uv, descriptors, sift_ms = self._timed_sift(rgb)
            geometry = self._geometry(frame, rgb, depth)
            extra = _timed(beside_sift)
        timing = {"sift": sift_ms, **geometry.timing_ms}
        if beside_sift is not None:
            timing["beside_sift"] = extra[1]

        t = time.perf_counter()
        out = self._assemble(frame, rgb, depth, uv, descriptors, geometry)
        timing["points"] = _ms(t)
        timing["total"] = _ms(t_start)
        out.timing_ms = timing
        out.beside_sift = extra[0]
        return out

    def prefetch(self, frame: RGBDFrame) -> None:
        """Start SIFT on ``frame`` in the worker now, while the caller still maps the
        previous frame, when ``frame`` is the next one it will ``process`` (the frame loop
        does this: the worker would idle through registration and mapping otherwise). Only
        with ``threaded``; a frame the front end will reject is left to ``process``."""
        if not self.config.threaded:
            return
        self._drop_prefetch()
        try:
            rgb, _ = _checked_images(frame)
        except InputError:
            return
        self._prefetched = (frame, self._worker().submit(self._timed_sift, rgb))

    def _worker(self) -> concurrent.futures.ThreadPoolExecutor:
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(
                max_workers=1, thread_name_prefix="gtsam-ip-sift"
            )
        return self._pool

    def _drop_prefetch(self) -> None:
        if self._prefetched is not None:
            concurrent.futures.wait([self._prefetched[1]])
            self._prefetched = None

    # ------------------------------------------------------------------ stages

    def _timed_sift(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        t = time.perf_counter()
        uv, descriptors = self._sift.detect(rgb)
        return uv, descriptors, _ms(t)

    def _geometry(self, frame: RGBDFrame, rgb: np.ndarray, depth: np.ndarray) -> _Geometry:
        """Planes, segment labels, per-segment statistics and clouds (no keypoints needed)."""
        cfg = self.config
        intr = frame.intrinsics
        t = time.perf_counter()
        rng = np.random.default_rng(cfg.seed)
        cloud_p = organized_cloud(depth, intr, cfg.plane_stride)
        planes = fit_planes(cloud_p, intr, cfg, rng)
        ss = cfg.segmentation_stride
        cloud_s = cloud_p if ss == cfg.plane_stride else organized_cloud(depth, intr, ss)
        plane_cells = label_plane_pixels(cloud_s, planes, cfg)
        plane_ms = _ms(t)

        t = time.perf_counter()
        min_cells = int(np.ceil(cfg.min_cluster_pixels / (ss * ss)))
        link = cfg.cluster_threshold_m(cloud_s[..., 2], ss, frame.intrinsics.fx)
        grid = segment_grid(cloud_s, plane_cells, len(planes), link, min_cells)
        labels = upsample_labels(grid, ss, depth, cloud_s[..., 2], link)
        num_segments = max(len(planes), int(grid.max()) + 1)
        num_pixels = np.bincount(labels.ravel() + 1, minlength=num_segments + 1)[1:]
        cs = cfg.cloud_stride
        cloud_c = cloud_s if cs == ss else organized_cloud(depth, intr, cs)
        clouds = _segment_clouds(cloud_c, rgb, labels, cs, num_segments)
        centroids = _centroids(clouds, cloud_s, grid, num_segments)
        plane_points = [
            _subsample(clouds[k][0], cfg.plane_max_points, rng) for k in range(len(planes))
        ]
        seg_ms = _ms(t)
        return _Geometry(
            planes=planes,
            plane_points=plane_points,
            labels=labels,
            num_segments=num_segments,
            num_pixels=num_pixels,
            centroids=centroids,
            clouds=clouds,
            timing_ms={"planes": plane_ms, "segmentation": seg_ms},
        )

    def _assemble(
        self,
        frame: RGBDFrame,
        rgb: np.ndarray,
        depth: np.ndarray,
        uv: np.ndarray,
        descriptors: np.ndarray,
        geometry: _Geometry,
    ) -> FrameMeasurements:
        cfg = self.config
        labels = geometry.labels
        num_segments = geometry.num_segments
        z, ok = depth_at_keypoints(depth, uv, cfg.edge_threshold_m)
        if cfg.keypoint_depth_window > 1:
            z_fit = fit_keypoint_depth(
                depth, uv, z, ok, cfg.keypoint_depth_window, cfg.edge_threshold_m
            )
            z = np.where(np.isfinite(z_fit), z_fit, z)
        uv = uv[ok]
        col = np.rint(uv[:, 0]).astype(np.int64)
        row = np.rint(uv[:, 1]).astype(np.int64)
        seg = labels[row, col].astype(np.int32)
        points = PointMeasurements(
            p_cam=backproject(uv, z[ok], frame.intrinsics),
            uv=uv,
            descriptors=descriptors[ok],
            segment=seg,
            colors=rgb[row, col].astype(np.uint8),
        )
        num_points = np.bincount(seg[seg >= 0], minlength=num_segments)
        planes = geometry.planes
        plane_measurements = [
            PlaneMeasurement(
                plane_cam=plane,
                points_cam=geometry.plane_points[k],
                num_inlier_pixels=int(geometry.num_pixels[k]),
                segment=k,
            )
            for k, plane in enumerate(planes)
        ]
        segments = []
        for k in range(num_segments):
            is_plane = k < len(planes)
            centroid = geometry.centroids[k]
            if not np.all(np.isfinite(centroid)) and is_plane:
                centroid = -planes[k][:3] * planes[k][3]  # no pixel left: its foot point
            s = Segment(
                id=k,
                kind="plane" if is_plane else "cluster",
                num_pixels=int(geometry.num_pixels[k]),
                num_points=int(num_points[k]),
                centroid_cam=centroid,
                plane=k if is_plane else None,
            )
            s.ignored = s.num_measurements < cfg.min_segment_measurements
            segments.append(s)
        return FrameMeasurements(
            frame_index=frame.index,
            timestamp_ns=frame.timestamp_ns,
            intrinsics=frame.intrinsics,
            points=points,
            planes=plane_measurements,
            segments=segments,
            segment_labels=labels,
            segment_clouds=geometry.clouds,
            frame=frame,
        )


def _timed(fn: Callable[[], Any] | None) -> tuple[Any, float]:
    if fn is None:
        return None, 0.0
    t = time.perf_counter()
    return fn(), _ms(t)


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def _segment_clouds(
    cloud: np.ndarray, rgb: np.ndarray, labels: np.ndarray, stride: int, num_segments: int
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Segment id -> (p_cam (K, 3) float64, rgb (K, 3) uint8) of every ``stride``-th pixel.

    ``cloud`` is the organized cloud at ``stride``; ``labels`` the full-resolution ids.
    """
    lab = labels[::stride, ::stride].ravel()
    sel = np.flatnonzero(lab >= 0)
    key = lab[sel]
    if num_segments < np.iinfo(np.int16).max:
        key = key.astype(np.int16)  # numpy radix-sorts 16-bit keys: 5x faster
    order = sel[np.argsort(key, kind="stable")]
    bounds = np.concatenate([[0], np.cumsum(np.bincount(lab[sel], minlength=num_segments))])
    pts = cloud.reshape(-1, 3)[order].astype(np.float64)
    cols = rgb[::stride, ::stride].reshape(-1, 3)[order]
    return {
        k: (pts[bounds[k] : bounds[k + 1]], cols[bounds[k] : bounds[k + 1]])
        for k in range(num_segments)
    }


def _centroids(
    clouds: dict[int, tuple[np.ndarray, np.ndarray]],
    cloud: np.ndarray,
    grid: np.ndarray,
    num_segments: int,
) -> np.ndarray:
    """(S, 3) mean camera-frame point of each segment: of its cloud, or of its grid cells
    when a coarse ``cloud_stride`` left it no cloud point (NaN when it has neither)."""
    out = np.full((num_segments, 3), np.nan)
    for k in range(num_segments):
        pts = clouds[k][0]
        if pts.shape[0]:
            out[k] = pts.mean(axis=0)
        else:
            cells = cloud[grid == k]
            if cells.shape[0]:
                out[k] = cells.astype(np.float64).mean(axis=0)
    return out


def _subsample(points: np.ndarray, cap: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``cap`` of ``points`` (a random subset, kept in their original order)."""
    if points.shape[0] <= cap:
        return points.copy()
    keep = np.sort(rng.choice(points.shape[0], cap, replace=False))
    return points[keep]


def _checked_images(frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
    """The frame's rgb (C-contiguous uint8) and float32 depth, or an InputError."""
    where = f"frame {frame.index}"
    rgb = np.asarray(frame.rgb)
    depth = np.asarray(frame.depth)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(None, f"{where}: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise InputError(
            None, f"{where}: depth must be (H, W) float metres, got {depth.shape} {depth.dtype}"
        )
    if depth.shape != rgb.shape[:2]:
        raise InputError(None, f"{where}: depth {depth.shape} and rgb {rgb.shape[:2]} differ")
    intr = frame.intrinsics
    if (intr.height, intr.width) != depth.shape:
        raise InputError(
            None,
            f"{where}: image {depth.shape[1]}x{depth.shape[0]} does not match the "
            f"intrinsics' {intr.width}x{intr.height}",
        )
    return np.ascontiguousarray(rgb), depth.astype(np.float32, copy=False)
