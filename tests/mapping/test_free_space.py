"""The free-space test on constructed depth: the camera sees through a point
in front of the surface it measures, never through one on or behind it, beside a nearer
surface within the window, where depth is missing, or outside the image."""

from __future__ import annotations

import numpy as np

from gtsam_ip.mapping.model import free_space_test
from gtsam_ip.types import Intrinsics

K = Intrinsics(fx=500.0, fy=500.0, cx=320.0, cy=240.0, width=640, height=480)


def cam_point(u: float, v: float, z: float) -> np.ndarray:
    return np.array([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z])


def test_the_camera_sees_through_points_in_front_of_the_measured_surface_only():
    depth = np.full((480, 640), 1.0, np.float32)  # a wall 1 m away
    depth[100:140, 100:140] = np.nan  # a hole in the depth
    depth[300:400, 500:540] = 0.85  # an object standing in front of the wall
    test = free_space_test(depth, K, margin_m=0.02, window_px=4)
    points = np.array(
        [
            cam_point(320, 240, 0.9),  # 10 cm in front of the wall: seen through
            cam_point(320, 240, 0.99),  # within the margin of it
            cam_point(320, 240, 1.0),  # on it
            cam_point(320, 240, 1.3),  # behind it
            cam_point(120, 120, 0.9),  # where the depth is missing
            cam_point(142, 120, 0.9),  # beside the hole, within the window
            cam_point(497, 350, 0.9),  # 3 px beside the object's edge, in front of the wall
            cam_point(480, 350, 0.9),  # 20 px from it
            cam_point(700, 240, 0.9),  # outside the image
            np.array([0.0, 0.0, -0.5]),  # behind the camera
        ]
    )
    assert test(points).tolist() == [
        True, False, False, False, False, False, False, True, False, False
    ]  # fmt: skip
    # Without a window only the point's own pixel counts.
    assert free_space_test(depth, K, 0.02, 0)(points[[5, 6]]).tolist() == [True, True]
