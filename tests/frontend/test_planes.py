"""Plane extraction on ray-cast frames with known planes."""

from __future__ import annotations

import numpy as np
import pytest

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.planes import (
    fit_plane_lsq,
    fit_planes,
    inlier_threshold,
    label_plane_pixels,
    organized_cloud,
    orient_plane,
)
from gtsam_ip.types import FETCH_HEAD_CAMERA

from .synthetic import Box, Scene, render, table_plane_cam, table_scene, wall_plane_cam

CFG = FrontendConfig()


def _angle_deg(n1: np.ndarray, n2: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(n1 @ n2, -1.0, 1.0))))


def _planes(frame, cfg: FrontendConfig = CFG, seed: int = 0) -> list[np.ndarray]:
    cloud = organized_cloud(frame.depth, frame.intrinsics, cfg.plane_stride)
    return fit_planes(cloud, frame.intrinsics, cfg, np.random.default_rng(seed))


def _match(planes: list[np.ndarray], truth: np.ndarray) -> np.ndarray:
    """The found plane closest in normal to ``truth``."""
    return min(planes, key=lambda p: _angle_deg(p[:3], truth[:3]))


def _check_plane(plane: np.ndarray, truth: np.ndarray) -> None:
    assert np.linalg.norm(plane[:3]) == pytest.approx(1.0, abs=1e-9)
    assert plane[3] > 0  # the camera origin is on the positive side: the normal faces it
    assert _angle_deg(plane[:3], truth[:3]) < 0.5
    assert abs(plane[3] - truth[3]) < 0.002


def test_organized_cloud_back_projects_pixels():
    depth = np.full((480, 640), 2.0, np.float32)
    depth[0, 0] = np.nan
    cloud = organized_cloud(depth, FETCH_HEAD_CAMERA, 4)
    assert cloud.shape == (120, 160, 3)
    assert np.isnan(cloud[0, 0]).all()
    i, j = 50, 70  # pixel (column 280, row 200)
    expected = [
        (280 - FETCH_HEAD_CAMERA.cx) / FETCH_HEAD_CAMERA.fx * 2.0,
        (200 - FETCH_HEAD_CAMERA.cy) / FETCH_HEAD_CAMERA.fy * 2.0,
        2.0,
    ]
    np.testing.assert_allclose(cloud[i, j], expected, rtol=1e-6)


def test_orient_plane_faces_the_camera():
    plane = orient_plane(np.array([0.0, 0.0, 2.0]), -3.0)  # z = 1.5 with a normal away from us
    np.testing.assert_allclose(plane, [0.0, 0.0, -1.0, 1.5])


def test_least_squares_plane_is_exact_on_noise_free_points():
    rng = np.random.default_rng(1)
    n = np.array([0.3, -0.5, -0.8])
    n /= np.linalg.norm(n)
    d = 1.2
    xy = rng.uniform(-1, 1, (200, 2))
    # Solve n . p + d = 0 for z.
    z = -(d + n[0] * xy[:, 0] + n[1] * xy[:, 1]) / n[2]
    plane = fit_plane_lsq(np.column_stack([xy, z]))
    np.testing.assert_allclose(plane, [*n, d], atol=1e-9)


def test_inlier_threshold_grows_with_depth_squared():
    thr = inlier_threshold(np.array([0.0, 1.0, 2.0]), CFG)
    np.testing.assert_allclose(
        thr, CFG.plane_distance_m + CFG.plane_distance_per_m2 * np.array([0.0, 1.0, 4.0])
    )


def test_noisy_table_plane_is_accurate():
    scene = Scene(table_x=(-3, 3), table_y=(0.0, 5.0), floor_z=None)
    frame = render(scene, seed=3)
    planes = _planes(frame)
    assert len(planes) == 1
    _check_plane(planes[0], table_plane_cam(scene))


def test_table_and_wall_are_both_found():
    scene = Scene(table_x=(-3, 3), table_y=(0.0, 1.5), wall_y=1.5, floor_z=None)
    frame = render(scene, seed=4)
    planes = _planes(frame)
    assert len(planes) == 2
    _check_plane(_match(planes, table_plane_cam(scene)), table_plane_cam(scene))
    _check_plane(_match(planes, wall_plane_cam(scene)), wall_plane_cam(scene))


def test_box_faces_are_not_planes_and_keep_their_pixels():
    scene = table_scene(
        table_x=(-3, 3),
        table_y=(0.0, 5.0),
        floor_z=None,
        boxes=[
            Box(center_xy=(-0.15, 0.8), size=(0.20, 0.15, 0.10)),
            Box(center_xy=(0.15, 0.9), size=(0.12, 0.10, 0.08), yaw=0.4),
        ],
    )
    frame = render(scene, seed=5)
    planes = _planes(frame)
    assert len(planes) == 1  # the table only: a 20 x 15 cm top face is not a dominant plane
    _check_plane(planes[0], table_plane_cam(scene))
    cloud = organized_cloud(frame.depth, frame.intrinsics, CFG.segmentation_stride)
    labels = label_plane_pixels(cloud, planes, CFG)
    mask = frame.ground_truth.instance_mask[:: CFG.segmentation_stride, :: CFG.segmentation_stride]
    for k in range(len(scene.boxes)):
        on_box = mask == k
        # Only the bottom ~1 cm of the boxes' sides may fall within the table's threshold.
        assert (labels[on_box] >= 0).mean() < 0.15
    table = mask < 0
    assert (labels[table] == 0).mean() > 0.99


def test_no_planes_in_empty_or_small_clouds():
    nan = np.full((120, 160, 3), np.nan, np.float32)
    assert fit_planes(nan, FETCH_HEAD_CAMERA, CFG, np.random.default_rng(0)) == []
    frame = render(Scene(table_x=(-0.05, 0.05), table_y=(0.85, 0.95), floor_z=None), seed=6)
    assert _planes(frame) == []  # a 10 x 10 cm patch is below plane_min_area_m2
    assert _planes(render(table_scene()), FrontendConfig(max_planes=0)) == []


def test_labels_take_the_closest_plane_within_threshold():
    scene = Scene(table_x=(-3, 3), table_y=(0.0, 1.5), wall_y=1.5, floor_z=None)
    frame = render(scene, noise=False)
    truth = [table_plane_cam(scene), wall_plane_cam(scene)]
    cloud = organized_cloud(frame.depth, frame.intrinsics, 2)
    labels = label_plane_pixels(cloud, truth, CFG)
    pts = cloud.reshape(-1, 3).astype(np.float64)
    dist = np.abs(pts @ np.array(truth)[:, :3].T + np.array(truth)[:, 3])
    np.testing.assert_array_equal(labels.ravel(), np.argmin(dist, axis=1))
    assert label_plane_pixels(cloud, [], CFG).max() == -1


def test_seeded_ransac_is_deterministic():
    frame = render(table_scene(wall_y=1.7), seed=7)
    a, b = _planes(frame, seed=11), _planes(frame, seed=11)
    assert len(a) == len(b) >= 2
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p, q)
