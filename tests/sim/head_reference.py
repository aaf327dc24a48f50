"""A copy of the simulator's former hand-written head-chain kinematics (gtsam_ip/sim/camera.py
before the robot issue), kept as the reference that the Pinocchio head camera must agree with.

Frames and numbers as in the Fetch URDF (fetch_kinematics.md): base_link -> torso_lift_link
(prismatic z) -> head_pan_link (revolute z) -> head_tilt_link (revolute y) -> head_camera_link
-> head_camera_{rgb,depth}_frame -> the optical frame (rpy -pi/2, 0, -pi/2).
"""

from __future__ import annotations

import numpy as np

from gtsam_ip.geometry import T_from_xyz_rpy, make_T

_TORSO_ORIGIN = (-0.086875, 0.0, 0.37743)
_HEAD_PAN_ORIGIN = (0.053125, 0.0, 0.603001)
_HEAD_TILT_ORIGIN = (0.14253, 0.0, 0.057999)
_HEAD_CAMERA_ORIGIN = (0.055, 0.0, 0.0225)
_SENSOR_FRAME_ORIGIN = {
    "head_camera_rgb_optical_frame": (0.0, 0.02, 0.0),
    "head_camera_depth_optical_frame": (0.0, 0.045, 0.0),
}
_OPTICAL_RPY = (-np.pi / 2, 0.0, -np.pi / 2)


def _rot_z(q: float) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(q: float) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def hand_written_T_base_cam(  # noqa: N802
    torso_lift: float,
    head_pan: float,
    head_tilt: float,
    optical_frame: str = "head_camera_rgb_optical_frame",
) -> np.ndarray:
    """base_link -> optical frame, the joints' transforms multiplied out by hand."""
    T_base_torso = make_T(t=_TORSO_ORIGIN) @ make_T(t=(0.0, 0.0, torso_lift))
    T_torso_pan = make_T(t=_HEAD_PAN_ORIGIN) @ make_T(R=_rot_z(head_pan))
    T_pan_tilt = make_T(t=_HEAD_TILT_ORIGIN) @ make_T(R=_rot_y(head_tilt))
    T_tilt_camlink = make_T(t=_HEAD_CAMERA_ORIGIN)
    T_camlink_sensor = make_T(t=_SENSOR_FRAME_ORIGIN[optical_frame])
    T_sensor_optical = T_from_xyz_rpy((0.0, 0.0, 0.0), _OPTICAL_RPY)
    return (
        T_base_torso
        @ T_torso_pan
        @ T_pan_tilt
        @ T_tilt_camlink
        @ T_camlink_sensor
        @ (T_sensor_optical)
    )
