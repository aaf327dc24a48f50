"""Published camera models selectable by name (``ReadOptions.camera``, ``--camera``).

The TUM RGB-D benchmark's three Kinect v1 calibrations of the colour camera (its
documentation's "intrinsic camera calibration" table, 640x480; depth registered to colour,
16-bit PNGs at 5000 units per metre in the benchmark's folders), and the OpenNI driver's
default camera_info that the benchmark's bags (and many uncalibrated Kinects) carry.
freiburg1 and freiburg2 images are published without undistortion, so their models carry
the lens distortion (plumb_bob: k1 k2 p1 p2 k3); freiburg3's images are undistorted.
"""

from __future__ import annotations

from dataclasses import dataclass

from gtsam_ip.types import FETCH_HEAD_CAMERA, Intrinsics


@dataclass(frozen=True)
class CameraModel:
    name: str
    description: str
    intrinsics: Intrinsics


#: The OpenNI / ROS default Kinect calibration (fx = fy = 525, cx 319.5, cy 239.5).
OPENNI_DEFAULT = Intrinsics(fx=525.0, fy=525.0, cx=319.5, cy=239.5, width=640, height=480)

CAMERAS: dict[str, CameraModel] = {
    m.name: m
    for m in [
        CameraModel(
            "tum-fr1",
            "TUM RGB-D freiburg1 (Kinect v1), with distortion",
            Intrinsics(
                517.3, 516.5, 318.6, 255.3, 640, 480, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
            ),
        ),
        CameraModel(
            "tum-fr2",
            "TUM RGB-D freiburg2 (Kinect v1), with distortion",
            Intrinsics(
                520.9, 521.0, 325.1, 249.7, 640, 480, (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)
            ),
        ),
        CameraModel(
            "tum-fr3",
            "TUM RGB-D freiburg3, images published undistorted",
            Intrinsics(535.4, 539.2, 320.1, 247.6, 640, 480),
        ),
        CameraModel("openni-default", "OpenNI / ROS default Kinect camera_info", OPENNI_DEFAULT),
        CameraModel("fetch-sim", "Fetch's simulated head camera (fetch_gazebo)", FETCH_HEAD_CAMERA),
    ]
}


def camera_intrinsics(name: str) -> Intrinsics:
    """The intrinsics of a named camera model; KeyError (naming the known ones) otherwise."""
    model = CAMERAS.get(name)
    if model is None:
        raise KeyError(f"unknown camera {name!r} (known: {', '.join(CAMERAS)})")
    return model.intrinsics


def is_openni_default(intrinsics: Intrinsics, tolerance: float = 1e-6) -> bool:
    """Whether ``intrinsics`` are exactly the OpenNI defaults (any size, no distortion)."""
    d = OPENNI_DEFAULT
    same = all(
        abs(a - b) <= tolerance
        for a, b in (
            (intrinsics.fx, d.fx),
            (intrinsics.fy, d.fy),
            (intrinsics.cx, d.cx),
            (intrinsics.cy, d.cy),
        )
    )
    return same and intrinsics.distortion is None


def guess_tum_camera(text: str) -> str | None:
    """The TUM camera a benchmark name (``rgbd_dataset_freiburg1_xyz``, ``fr2``) points to."""
    import re

    m = re.search(r"(?:freiburg|fr)([123])(?![0-9])", text.lower())
    return f"tum-fr{m.group(1)}" if m else None
