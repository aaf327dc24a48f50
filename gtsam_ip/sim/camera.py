"""The simulated Fetch head camera: its pose from the robot model's head chain, and pybullet
camera matrices.

The camera pose is forward kinematics of ``robot/fetch/fetch.urdf`` with Pinocchio
(:mod:`gtsam_ip.robot.kinematics`): ``base_link`` -> torso_lift_link -> head_pan_link ->
head_tilt_link -> head_camera_link -> head_camera_{rgb,depth}_frame -> the optical frame
(z forward, x right, y down). Only the torso lift and the two head joints move it. (Until the
robot issue this module wrote the chain out by hand; tests/sim/head_reference.py keeps a copy
of it, and tests/sim/test_camera.py checks that both agree for every shipped scene.)

The rendering helpers turn a camera pose in the optical convention plus pinhole intrinsics
into the column-major matrices ``p.getCameraImage`` takes, and decode its depth and
segmentation buffers. pybullet and Pinocchio are imported lazily.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import logging
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from gtsam_ip.errors import ConfigError
from gtsam_ip.geometry import make_T
from gtsam_ip.types import Intrinsics

log = logging.getLogger(__name__)

#: The joints that move the head camera relative to ``base_link``.
HEAD_CHAIN_JOINTS = ("torso_lift_joint", "head_pan_joint", "head_tilt_joint")

OPTICAL_FRAMES = ("head_camera_rgb_optical_frame", "head_camera_depth_optical_frame")

# OpenGL looks down -z with y up; the optical frame looks down +z with y down.
_GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])


def head_joint_limits() -> dict[str, tuple[float, float]]:
    """Position limits (lower, upper) of the head chain's joints from the Fetch URDF, metres
    or radians."""
    from gtsam_ip.robot.model import load_fetch

    robot = load_fetch()
    out = {}
    for name in HEAD_CHAIN_JOINTS:
        i = robot.joint_index(name)
        out[name] = (float(robot.lower[i]), float(robot.upper[i]))
    return out


def __getattr__(name: str):
    # HEAD_JOINT_LIMITS is read from the URDF on first use, not at import.
    if name == "HEAD_JOINT_LIMITS":
        return head_joint_limits()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _check_limit(joint: str, value: float, limits: dict[str, tuple[float, float]]) -> float:
    lo, hi = limits[joint]
    value = float(value)
    if not np.isfinite(value) or value < lo or value > hi:
        raise ConfigError(f"{joint} = {value!r} is outside its limits [{lo}, {hi}]")
    return value


def T_base_cam(  # noqa: N802
    torso_lift: float,
    head_pan: float,
    head_tilt: float,
    optical_frame: str = "head_camera_rgb_optical_frame",
) -> np.ndarray:
    """``base_link`` -> ``optical_frame`` for the given torso lift (m) and head angles (rad):
    Pinocchio forward kinematics of the Fetch URDF.

    Raises ConfigError when a joint value is outside its URDF limits or the frame is unknown.
    """
    if optical_frame not in OPTICAL_FRAMES:
        raise ConfigError(f"optical_frame = {optical_frame!r} is not one of {list(OPTICAL_FRAMES)}")
    from gtsam_ip.robot.kinematics import Kinematics
    from gtsam_ip.robot.model import load_fetch

    limits = head_joint_limits()
    values = {
        "torso_lift_joint": _check_limit("torso_lift_joint", torso_lift, limits),
        "head_pan_joint": _check_limit("head_pan_joint", head_pan, limits),
        "head_tilt_joint": _check_limit("head_tilt_joint", head_tilt, limits),
    }
    robot = load_fetch()
    return Kinematics(robot).T_base_frame(robot.configuration(values), optical_frame)


def T_world_base(x: float, y: float, yaw: float) -> np.ndarray:  # noqa: N802
    """``world`` -> ``base_link`` for a base standing on the floor (z = 0) at (x, y, yaw)."""
    c, s = np.cos(float(yaw)), np.sin(float(yaw))
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return make_T(R, (float(x), float(y), 0.0))


# ----------------------------------------------------------------------------- rendering


def view_matrix(T_world_cam: np.ndarray) -> list[float]:  # noqa: N803
    """pybullet view matrix (16 floats, column-major) of a camera pose in the optical convention."""
    T_world_cam = np.asarray(T_world_cam, dtype=float)
    if T_world_cam.shape != (4, 4):
        raise ValueError(f"T_world_cam must be 4x4, got shape {T_world_cam.shape}")
    view = _GL_FROM_OPTICAL @ np.linalg.inv(T_world_cam)
    return [float(v) for v in view.T.reshape(16)]


def projection_matrix(intrinsics: Intrinsics, near: float, far: float) -> list[float]:
    """pybullet projection matrix (16 floats, column-major) reproducing pinhole ``intrinsics``.

    OpenCV puts pixel (u, v)'s centre at integer coordinates, OpenGL at +0.5, hence the
    shifted principal point. Image rows run top-down, so the vertical term changes sign.
    """
    if not 0.0 < near < far:
        raise ConfigError(f"camera clip planes need 0 < near < far, got near={near}, far={far}")
    w, h = float(intrinsics.width), float(intrinsics.height)
    cx, cy = intrinsics.cx + 0.5, intrinsics.cy + 0.5
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * intrinsics.fx / w
    P[0, 2] = 1.0 - 2.0 * cx / w
    P[1, 1] = 2.0 * intrinsics.fy / h
    P[1, 2] = 2.0 * cy / h - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return [float(v) for v in P.T.reshape(16)]


def depth_from_buffer(depth_buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth (float32 metres along the optical axis) from an OpenGL depth buffer.

    Background (nothing rendered: the buffer at the far plane, within 1e-6, since
    TinyRenderer stores the largest float32 below 1 there) becomes NaN.
    """
    buf = np.asarray(depth_buffer, dtype=np.float64)
    z = far * near / (far - (far - near) * buf)
    z[buf >= 1.0 - 1e-6] = np.nan
    return z.astype(np.float32)


def decode_segmentation(seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body and link ids (int32) from an ``ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX`` mask.

    Background is -1 in both; a body's base link is -1 as in pybullet.
    """
    seg = np.asarray(seg).astype(np.int64)
    background = seg == -1
    raw = seg & 0xFFFFFFFF  # link indices >= 127 set the int32 sign bit
    body = (raw & 0xFFFFFF).astype(np.int32)
    link = ((raw >> 24) - 1).astype(np.int32)
    body[background] = -1
    link[background] = -1
    return body, link


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library symbols to reach (non-glibc platforms)
        pass


@contextlib.contextmanager
def suppress_c_stdout(*, stderr: bool = False) -> Iterator[None]:
    """Silence writes to file descriptor 1 (and 2 with ``stderr``) for the block.

    pybullet's C code prints banners ("pybullet build time", "EGL device choice") with
    printf; they would clutter the CLI's output and cannot be turned off otherwise.
    """
    # Flush both Python's and C's buffers on entry (earlier output must not be swallowed)
    # and C's on exit (buffered output from inside must not surface after the restore).
    fds = (1, 2) if stderr else (1,)
    sys.stdout.flush()
    sys.stderr.flush()
    _flush_c_stdio()
    try:
        saved = [os.dup(fd) for fd in fds]
    except OSError:  # no such fd to redirect
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        _flush_c_stdio()
        sys.stdout.flush()
        sys.stderr.flush()
        for fd, old in zip(fds, saved, strict=True):
            os.dup2(old, fd)
            os.close(old)
        os.close(devnull)


def import_pybullet():
    """``import pybullet`` without its build-time banner (printed to stderr)."""
    if "pybullet" not in sys.modules:
        with suppress_c_stdout(stderr=True):
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]


def load_renderer(client_id: int) -> str:
    """Load the EGL renderer plugin into ``client_id``; return ``"egl"`` or ``"tiny"``.

    Call before creating any body: bodies created earlier are invisible to the plugin.
    Falls back to pybullet's TinyRenderer (software, ~3x slower, about half a pixel off the
    pinhole model) when the plugin is missing or fails to load.
    """
    import pybullet as p

    spec = importlib.util.find_spec("eglRenderer")
    if spec is None or spec.origin is None:
        log.info("eglRenderer plugin not installed; using TinyRenderer")
        return "tiny"
    with suppress_c_stdout(stderr=True):
        plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client_id)
    if plugin < 0:
        log.warning("EGL renderer plugin failed to load; using TinyRenderer")
        return "tiny"
    return "egl"


def renderer_flag(name: str) -> int:
    """The ``renderer=`` argument of ``p.getCameraImage`` for a name from :func:`load_renderer`."""
    import pybullet as p

    flags = {"egl": p.ER_BULLET_HARDWARE_OPENGL, "tiny": p.ER_TINY_RENDERER}
    if name not in flags:
        raise ConfigError(f"renderer = {name!r} is not one of {sorted(flags)}")
    return flags[name]


@dataclass
class CameraImage:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres (NaN where
    nothing was rendered), ``body_ids`` / ``link_ids`` (H, W) int32, -1 for background."""

    rgb: np.ndarray
    depth: np.ndarray
    body_ids: np.ndarray
    link_ids: np.ndarray


def render(
    client_id: int,
    T_world_cam: np.ndarray,  # noqa: N803
    intrinsics: Intrinsics,
    near: float,
    far: float,
    renderer: str,
) -> CameraImage:
    """Render the camera at ``T_world_cam`` (optical convention) with ``p.getCameraImage``."""
    import pybullet as p

    w, h = intrinsics.width, intrinsics.height
    _, _, rgba, depth_buffer, seg = p.getCameraImage(
        w,
        h,
        viewMatrix=view_matrix(T_world_cam),
        projectionMatrix=projection_matrix(intrinsics, near, far),
        renderer=renderer_flag(renderer),
        flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client_id,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    depth = depth_from_buffer(np.asarray(depth_buffer).reshape(h, w), near, far)
    body_ids, link_ids = decode_segmentation(np.asarray(seg).reshape(h, w))
    return CameraImage(rgb=rgb, depth=depth, body_ids=body_ids, link_ids=link_ids)
