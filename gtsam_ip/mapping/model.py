"""A map's 3D model: the union of its keyframes' segment clouds in the map frame, and the
free-space test that carves from it what a later frame sees through.

method.md: "the 3D reconstruction of a map is the union of its registered segments over all
its keyframes, expressed in the map frame". The point cloud needs only numpy; the optional
TSDF mesh uses open3d (imported lazily).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from gtsam_ip.geometry import inv_T, transform_points
from gtsam_ip.mapping.keyframe import Keyframe


def voxel_downsample(
    points: np.ndarray, colors: np.ndarray, voxel_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Average points and colours per cubic voxel of edge ``voxel_m`` (0 keeps everything).

    Deterministic: voxels come out sorted by their integer grid coordinates.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    colors = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
    if voxel_m <= 0.0 or len(points) == 0:
        return points, colors
    cells = np.floor(points / voxel_m).astype(np.int64)
    # One integer per cell, in the cells' lexicographic order (x, then y, then z): a 1-D
    # unique is an order of magnitude faster than np.unique(axis=0) and sorts the same.
    cells -= cells.min(axis=0)
    span = cells.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0**62:
        key = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    else:  # a cloud too wide for one integer per cell
        _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    n = len(counts)
    out_p = np.zeros((n, 3))
    out_c = np.zeros((n, 3))
    np.add.at(out_p, inverse, points)
    np.add.at(out_c, inverse, colors.astype(float))
    out_p /= counts[:, None]
    out_c = np.clip(np.rint(out_c / counts[:, None]), 0, 255).astype(np.uint8)
    return out_p, out_c


def fuse_segment_clouds(
    keyframes: Iterable[Keyframe],
    poses: Mapping[int, np.ndarray],
    voxel_m: float,
    segment_ids: Iterable[int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Union of the keyframes' segment clouds in the map frame, voxel-downsampled.

    ``poses[k]`` is ``T_map_cam`` of keyframe number k; ``segment_ids`` restricts which
    segments of each keyframe contribute (None: all the keyframe kept).
    """
    wanted = None if segment_ids is None else set(int(s) for s in segment_ids)
    parts_p, parts_c = [], []
    for kf in keyframes:
        T_map_cam = poses[kf.number]  # noqa: N806
        for seg, (p_cam, rgb) in sorted(kf.segment_clouds.items()):
            if wanted is not None and seg not in wanted:
                continue
            if len(p_cam):
                parts_p.append(transform_points(T_map_cam, p_cam))
                parts_c.append(np.asarray(rgb, dtype=np.uint8).reshape(-1, 3))
    if not parts_p:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
    return voxel_downsample(np.concatenate(parts_p), np.concatenate(parts_c), voxel_m)


def free_space_test(depth: np.ndarray, intrinsics, margin_m: float, window_px: int):
    """A test of (N, 3) camera-frame points: True where the ``depth`` image ((H, W) metres,
    NaN invalid) sees through the point, its measured depth beyond it by more than
    ``margin_m`` at every pixel within ``window_px`` of its projection (a square window;
    a pixel without depth there keeps the point). Points behind the camera or outside the
    image are never seen through."""
    import cv2

    d = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    if window_px > 0:
        d = cv2.erode(d, np.ones((2 * window_px + 1,) * 2, np.uint8))  # the window's minimum
    K = np.array(  # noqa: N806
        [[intrinsics.fx, 0.0, intrinsics.cx], [0.0, intrinsics.fy, intrinsics.cy], [0, 0, 1]]
    )
    dist = None if intrinsics.distortion is None else np.asarray(intrinsics.distortion, float)
    h, w = d.shape

    def seen_through(p_cam: np.ndarray) -> np.ndarray:
        p_cam = np.asarray(p_cam, dtype=np.float64).reshape(-1, 3)
        out = np.zeros(len(p_cam), dtype=bool)
        front = p_cam[:, 2] > 1e-3
        if not front.any():
            return out
        q = p_cam[front]
        if dist is None:
            uv = (q[:, :2] / q[:, 2:3]) @ K[:2, :2].T + K[:2, 2]
        else:
            uv = cv2.projectPoints(q, np.zeros(3), np.zeros(3), K, dist)[0].reshape(-1, 2)
        u, v = np.rint(uv[:, 0]).astype(np.int64), np.rint(uv[:, 1]).astype(np.int64)
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        far = np.zeros(len(q), dtype=bool)
        far[inside] = d[v[inside], u[inside]] > q[inside, 2] + margin_m
        out[np.flatnonzero(front)] = far
        return out

    return seen_through


def carve_keyframes(
    keyframes: Iterable[Keyframe],
    poses: Mapping[int, np.ndarray],
    T_cam_map: np.ndarray,  # noqa: N803
    seen_through,
    max_fraction: float,
) -> tuple[int, int]:
    """Drop the keyframes' segment-cloud points that a frame sees through.

    ``poses[k]`` is ``T_map_cam`` of keyframe number k, ``T_cam_map`` the frame's camera
    in the map, ``seen_through`` a :func:`free_space_test` of the frame. When more than
    ``max_fraction`` of the points would go, nothing is dropped (the pose, not the model,
    is then the likelier error). Returns ``(dropped, points before)``.
    """
    keyframes = list(keyframes)
    masks: list[dict[int, np.ndarray]] = []
    dropped = total = 0
    for kf in keyframes:
        T_cam_kf = T_cam_map @ poses[kf.number]  # noqa: N806
        masks.append({})
        for seg, (p_cam, _) in kf.segment_clouds.items():
            if not len(p_cam):
                continue
            gone = seen_through(transform_points(T_cam_kf, p_cam))
            total += len(p_cam)
            if gone.any():
                masks[-1][seg] = ~gone
                dropped += int(gone.sum())
    if not dropped or dropped > max_fraction * total:
        return 0, total
    for kf, keep in zip(keyframes, masks, strict=True):
        for seg, m in keep.items():
            p_cam, rgb = kf.segment_clouds[seg]
            kf.segment_clouds[seg] = (p_cam[m], rgb[m])
    return dropped, total


def tsdf_mesh(
    keyframes: Iterable[Keyframe],
    poses: Mapping[int, np.ndarray],
    voxel_m: float,
    trunc_m: float,
    depth_max_m: float,
    max_resolution: int = 256,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A mesh fused from the keyframes' RGB and masked depth (open3d UniformTSDFVolume).

    The cubic volume spans the masked depth's points in the map frame plus a margin; when
    that needs more than ``max_resolution`` voxels per side the voxel grows to fit. (open3d
    0.20's ScalableTSDFVolume and tensor VoxelBlockGrid returned empty meshes on this
    project's machines for any input; the uniform volume works.) Returns ``(vertices (V, 3)
    map frame, triangles (F, 3) int64, vertex colours (V, 3) uint8)``; keyframes without
    images (``keep_keyframe_images`` off) are skipped, and with none the mesh is empty.
    """
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - open3d is a declared dependency
        raise ImportError(f"tsdf_mesh needs open3d (pip install open3d): {exc}") from None

    frames = []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for kf in keyframes:
        if kf.rgb is None or kf.depth_masked is None:
            continue
        rgb, depth = _undistorted(kf)
        depth = np.where(np.isfinite(depth) & (depth > 0) & (depth <= depth_max_m), depth, 0.0)
        if not depth.any():
            continue
        p_map = transform_points(poses[kf.number], _back_project(depth[::4, ::4], kf, stride=4))
        lo, hi = np.minimum(lo, p_map.min(axis=0)), np.maximum(hi, p_map.max(axis=0))
        frames.append((kf, rgb, depth.astype(np.float32)))
    if not frames:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3), np.uint8)
    margin = 2.0 * trunc_m + voxel_m
    length = float((hi - lo).max() + 2.0 * margin)
    resolution = int(min(max_resolution, max(8, np.ceil(length / voxel_m))))
    volume = o3d.pipelines.integration.UniformTSDFVolume(
        length=length,
        resolution=resolution,
        sdf_trunc=trunc_m,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8,
        origin=(lo - margin).reshape(3, 1),
    )
    for kf, rgb, depth in frames:
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray(rgb, dtype=np.uint8)),
            o3d.geometry.Image(np.ascontiguousarray(depth)),
            depth_scale=1.0,
            depth_trunc=depth_max_m,
            convert_rgb_to_intensity=False,
        )
        k = kf.intrinsics
        intrinsic = o3d.camera.PinholeCameraIntrinsic(k.width, k.height, k.fx, k.fy, k.cx, k.cy)
        # open3d wants the extrinsic world -> camera, i.e. T_cam_map.
        volume.integrate(rgbd, intrinsic, inv_T(poses[kf.number]))
    mesh = volume.extract_triangle_mesh()
    vertices = np.asarray(mesh.vertices, dtype=float)
    triangles = np.asarray(mesh.triangles, dtype=np.int64)
    colors = np.clip(np.rint(np.asarray(mesh.vertex_colors) * 255.0), 0, 255).astype(np.uint8)
    return vertices, triangles.reshape(-1, 3), colors.reshape(-1, 3)


def _undistorted(kf: Keyframe) -> tuple[np.ndarray, np.ndarray]:
    """The keyframe's RGB and masked depth as an ideal pinhole with the same fx, fy, cx, cy
    sees them (open3d integrates pinhole images): remapped when the lens distorts
    (colour bilinear, depth nearest, so no depth is invented across edges)."""
    rgb = np.asarray(kf.rgb, dtype=np.uint8)
    depth = np.asarray(kf.depth_masked, dtype=np.float32)
    k = kf.intrinsics
    if k.distortion is None:
        return rgb, depth
    import cv2

    map_x, map_y = cv2.initUndistortRectifyMap(
        k.K, k.dist_coeffs(), None, k.K, (k.width, k.height), cv2.CV_32FC1
    )
    rgb = cv2.remap(rgb, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    depth = cv2.remap(
        np.nan_to_num(depth, nan=0.0),
        map_x,
        map_y,
        cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )
    return rgb, depth


def _back_project(depth: np.ndarray, kf: Keyframe, stride: int) -> np.ndarray:
    """Camera-frame points of the valid pixels of a (strided) pinhole depth image."""
    v, u = np.nonzero(depth > 0)
    z = depth[v, u].astype(float)
    u, v = u * stride, v * stride
    k = kf.intrinsics
    return np.stack([(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z], axis=1)
