"""Head-camera kinematics (Pinocchio on the Fetch URDF) against hand values, the former
hand-written head chain and pybullet's URDF loader; camera matrices against real pybullet
renders of boxes at known poses."""

from __future__ import annotations

import os
import subprocess
import sys

import cv2
import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from gtsam_ip.errors import ConfigError
from gtsam_ip.geometry import R_to_quat_xyzw, inv_T, make_T, quat_xyzw_to_R, transform_points
from gtsam_ip.paths import SCENES_DIR
from gtsam_ip.sim import camera
from gtsam_ip.sim.scene import load_scene
from gtsam_ip.types import FETCH_HEAD_CAMERA
from tests.sim.head_reference import hand_written_T_base_cam

NEAR, FAR = 0.05, 10.0

# ------------------------------------------------------------------------------ kinematics


def test_zero_pose_optical_frame_by_hand():
    T = camera.T_base_cam(0.0, 0.0, 0.0)
    expected = [
        -0.086875 + 0.053125 + 0.14253 + 0.055,
        0.02,
        0.37743 + 0.603001 + 0.057999 + 0.0225,
    ]
    np.testing.assert_allclose(T[:3, 3], expected, atol=1e-12)
    R = T[:3, :3]
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # optical forward = base x
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)  # image right = base -y
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # image down = base -z
    T_depth = camera.T_base_cam(0.0, 0.0, 0.0, "head_camera_depth_optical_frame")
    np.testing.assert_allclose(T_depth[:3, 3] - T[:3, 3], [0, 0.025, 0], atol=1e-12)
    np.testing.assert_allclose(T_depth[:3, :3], R, atol=1e-12)


def test_head_joints_move_the_view_as_expected():
    T0 = camera.T_base_cam(0.0, 0.0, 0.0)
    down = camera.T_base_cam(0.0, 0.0, 0.5)
    np.testing.assert_allclose(down[:3, 2], [np.cos(0.5), 0, -np.sin(0.5)], atol=1e-12)
    left = camera.T_base_cam(0.0, 0.4, 0.0)
    np.testing.assert_allclose(left[:3, 2], [np.cos(0.4), np.sin(0.4), 0], atol=1e-12)
    up = camera.T_base_cam(0.3, 0.0, 0.0)
    np.testing.assert_allclose(up[:3, 3] - T0[:3, 3], [0, 0, 0.3], atol=1e-12)
    np.testing.assert_allclose(up[:3, :3], T0[:3, :3], atol=1e-12)
    # tilting pivots about the tilt axis, 0.14253 m ahead of the pan axis
    pivot = np.array([-0.086875 + 0.053125 + 0.14253, 0.0, 0.37743 + 0.603001 + 0.057999])
    for T in (T0, down):
        r = T[:3, 3] - pivot
        assert np.hypot(r[0], r[2]) == pytest.approx(np.hypot(0.055, 0.0225), abs=1e-12)


_URDF_JOINTS = [  # name, type, parent, child, xyz, rpy, axis, limits: the Fetch URDF's head chain
    (
        "torso_lift_joint",
        "prismatic",
        "base_link",
        "torso_lift_link",
        "-0.086875 0 0.37743",
        "0 0 0",
        "0 0 1",
        (0.0, 0.38615),
    ),
    (
        "head_pan_joint",
        "revolute",
        "torso_lift_link",
        "head_pan_link",
        "0.053125 0 0.603001",
        "0 0 0",
        "0 0 1",
        (-1.57, 1.57),
    ),
    (
        "head_tilt_joint",
        "revolute",
        "head_pan_link",
        "head_tilt_link",
        "0.14253 0 0.057999",
        "0 0 0",
        "0 1 0",
        (-0.76, 1.45),
    ),
    (
        "head_camera_joint",
        "fixed",
        "head_tilt_link",
        "head_camera_link",
        "0.055 0 0.0225",
        "0 0 0",
        None,
        None,
    ),
    (
        "head_camera_rgb_joint",
        "fixed",
        "head_camera_link",
        "head_camera_rgb_frame",
        "0 0.02 0",
        "0 0 0",
        None,
        None,
    ),
    (
        "head_camera_rgb_optical_joint",
        "fixed",
        "head_camera_rgb_frame",
        "head_camera_rgb_optical_frame",
        "0 0 0",
        f"{-np.pi / 2} 0 {-np.pi / 2}",
        None,
        None,
    ),
    (
        "head_camera_depth_joint",
        "fixed",
        "head_camera_link",
        "head_camera_depth_frame",
        "0 0.045 0",
        "0 0 0",
        None,
        None,
    ),
    (
        "head_camera_depth_optical_joint",
        "fixed",
        "head_camera_depth_frame",
        "head_camera_depth_optical_frame",
        "0 0 0",
        f"{-np.pi / 2} 0 {-np.pi / 2}",
        None,
        None,
    ),
]


def _head_urdf() -> str:
    inertial = (
        '<inertial><origin xyz="0 0 0"/><mass value="0.1"/>'
        '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>'
    )
    links = ["base_link"] + [j[3] for j in _URDF_JOINTS]
    parts = ['<?xml version="1.0"?>', '<robot name="fetch_head">']
    parts += [f'<link name="{name}">{inertial}</link>' for name in links]
    for name, kind, parent, child, xyz, rpy, axis, limits in _URDF_JOINTS:
        parts.append(f'<joint name="{name}" type="{kind}"><parent link="{parent}"/>')
        parts.append(f'<child link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/>')
        if axis is not None:
            parts.append(f'<axis xyz="{axis}"/>')
            parts.append(
                f'<limit lower="{limits[0]}" upper="{limits[1]}" effort="10" velocity="1"/>'
            )
        parts.append("</joint>")
    parts.append("</robot>")
    return "\n".join(parts)


def test_forward_kinematics_agrees_with_pybullet_urdf(tmp_path):
    urdf = tmp_path / "fetch_head.urdf"
    urdf.write_text(_head_urdf())
    cid = p.connect(p.DIRECT)
    try:
        robot = p.loadURDF(str(urdf), useFixedBase=True, physicsClientId=cid)
        index = {}
        for j in range(p.getNumJoints(robot, physicsClientId=cid)):
            info = p.getJointInfo(robot, j, physicsClientId=cid)
            index[info[1].decode()] = j
            index[info[12].decode()] = j  # child link name -> link index
        rng = np.random.default_rng(0)
        limits = camera.HEAD_JOINT_LIMITS
        for _ in range(20):
            q = {name: rng.uniform(*limits[name]) for name in limits}
            for name, value in q.items():
                p.resetJointState(robot, index[name], value, physicsClientId=cid)
            for frame in camera.OPTICAL_FRAMES:
                state = p.getLinkState(
                    robot, index[frame], computeForwardKinematics=True, physicsClientId=cid
                )
                T_pb = make_T(quat_xyzw_to_R(state[5]), state[4])
                T = camera.T_base_cam(
                    q["torso_lift_joint"], q["head_pan_joint"], q["head_tilt_joint"], frame
                )
                np.testing.assert_allclose(T, T_pb, atol=1e-6)
    finally:
        p.disconnect(cid)


def test_head_camera_from_pinocchio_agrees_with_the_old_kinematics_for_every_scene():
    """The camera pose now comes from Pinocchio forward kinematics of the URDF; the former
    hand-written head chain (tests/sim/head_reference.py) gives the same poses, for every
    shipped scene that poses its camera with the robot and at random head configurations."""
    scenes = [load_scene(path) for path in sorted(SCENES_DIR.glob("*.yaml"))]
    robots = [s for s in scenes if s.robot is not None]
    assert len(robots) >= 10 and any(s.pusher == "arm" for s in robots)
    for scene in robots:
        r = scene.robot
        for frame in camera.OPTICAL_FRAMES:
            reference = hand_written_T_base_cam(r.torso_lift, r.head_pan, r.head_tilt, frame)
            T = camera.T_base_cam(r.torso_lift, r.head_pan, r.head_tilt, frame)
            np.testing.assert_allclose(T, reference, atol=1e-12, err_msg=scene.name)
        np.testing.assert_allclose(
            scene.T_world_cam(),
            r.T_world_base(scene.table.height)
            @ hand_written_T_base_cam(r.torso_lift, r.head_pan, r.head_tilt),
            atol=1e-12,
        )
    rng = np.random.default_rng(3)
    limits = camera.head_joint_limits()
    for _ in range(50):
        q = [rng.uniform(*limits[j]) for j in camera.HEAD_CHAIN_JOINTS]
        np.testing.assert_allclose(camera.T_base_cam(*q), hand_written_T_base_cam(*q), atol=1e-12)


def test_joint_limits_are_enforced():
    assert camera.HEAD_JOINT_LIMITS["head_tilt_joint"] == (-0.76, 1.45)
    with pytest.raises(ConfigError, match=r"head_tilt_joint = 1\.5.*-0\.76, 1\.45"):
        camera.T_base_cam(0.0, 0.0, 1.5)
    with pytest.raises(ConfigError, match="torso_lift_joint"):
        camera.T_base_cam(0.4, 0.0, 0.0)
    with pytest.raises(ConfigError, match="head_pan_joint"):
        camera.T_base_cam(0.0, float("nan"), 0.0)
    with pytest.raises(ConfigError, match="optical_frame"):
        camera.T_base_cam(0.0, 0.0, 0.0, "head_camera_link")
    camera.T_base_cam(0.38615, -1.57, -0.76)  # the limits themselves are valid


def test_world_base_pose():
    T = camera.T_world_base(1.0, -2.0, np.pi / 2)
    np.testing.assert_allclose(transform_points(T, np.array([[1.0, 0, 0.5]])), [[1, -1, 0.5]])
    np.testing.assert_allclose(inv_T(T) @ T, np.eye(4), atol=1e-12)


# ------------------------------------------------------------------------------- buffers


def test_depth_from_buffer_inverts_the_opengl_depth():
    z = np.array([[0.06, 0.5, 1.0], [2.0, 9.9, np.nan]])
    buf = (1.0 / z - 1.0 / NEAR) / (1.0 / FAR - 1.0 / NEAR)
    buf[1, 2] = 1.0  # background
    out = camera.depth_from_buffer(buf, NEAR, FAR)
    tiny_background = np.array([np.nextafter(np.float32(1), np.float32(0))])
    assert np.isnan(camera.depth_from_buffer(tiny_background, NEAR, FAR)).all()
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[~np.isnan(z)], z[~np.isnan(z)], rtol=1e-6)
    assert np.isnan(out[1, 2])


def test_decode_segmentation():
    seg = np.array([[-1, 3, 3 + (1 << 24)], [7 + (5 << 24), 2 + (200 << 24) - (1 << 32), 0]])
    body, link = camera.decode_segmentation(seg.astype(np.int32))
    np.testing.assert_array_equal(body, [[-1, 3, 3], [7, 2, 0]])
    np.testing.assert_array_equal(link, [[-1, -1, 0], [4, 199, -1]])
    assert body.dtype == np.int32 and link.dtype == np.int32


def test_suppress_c_stdout(capfd):
    with camera.suppress_c_stdout():
        os.write(1, b"hidden from fd 1\n")
    os.write(1, b"visible\n")
    out = capfd.readouterr().out
    assert "hidden" not in out and "visible" in out


_C_STDIO_SCRIPT = """
import ctypes
from gtsam_ip.sim import camera
libc = ctypes.CDLL(None)
libc.printf(b"before\\n")
with camera.suppress_c_stdout():
    libc.printf(b"hidden\\n")
libc.printf(b"after\\n")
"""


def test_suppress_c_stdout_handles_c_stdio_buffering():
    # Piped and without PYTHONUNBUFFERED, C's stdout is fully buffered: what printf wrote
    # inside the block must not surface later, nor may the earlier text be swallowed.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    run = subprocess.run(
        [sys.executable, "-c", _C_STDIO_SCRIPT], capture_output=True, env=env, check=True
    )
    assert run.stdout == b"before\nafter\n"


def test_bad_renderer_and_clip_planes():
    with pytest.raises(ConfigError, match="renderer"):
        camera.renderer_flag("vulkan")
    assert camera.renderer_flag("tiny") == p.ER_TINY_RENDERER
    assert camera.renderer_flag("egl") == p.ER_BULLET_HARDWARE_OPENGL
    with pytest.raises(ConfigError, match="near"):
        camera.projection_matrix(FETCH_HEAD_CAMERA, 1.0, 0.5)


# ---------------------------------------------------------------------------- rendering


def _box_corners(half: np.ndarray) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return signs * half


def _project(K, p_cam: np.ndarray) -> np.ndarray:
    return np.stack(
        [K.fx * p_cam[:, 0] / p_cam[:, 2] + K.cx, K.fy * p_cam[:, 1] / p_cam[:, 2] + K.cy], axis=1
    )


def _silhouette_errors(mask: np.ndarray, uv: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Largest distance of a mask pixel outside the projected hull, largest distance inside the
    hull of a pixel missing from the mask, and the offset of the mask centroid from the hull's."""
    hull = cv2.convexHull(uv.astype(np.float32))
    vs, us = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    box = cv2.boundingRect(hull)
    u0, v0, w, h = box[0] - 3, box[1] - 3, box[2] + 6, box[3] + 6
    outside, missing = 0.0, 0.0
    for v in range(v0, v0 + h):
        for u in range(u0, u0 + w):
            dist = cv2.pointPolygonTest(hull, (float(u), float(v)), True)  # > 0 inside
            if mask[v, u] and dist < 0:
                outside = max(outside, -dist)
            if not mask[v, u] and dist > 0:
                missing = max(missing, dist)
    m = cv2.moments(hull)
    hull_centroid = np.array([m["m10"] / m["m00"], m["m01"] / m["m00"]])
    mask_centroid = np.array([us[mask].mean(), vs[mask].mean()])
    return outside, missing, mask_centroid - hull_centroid


@pytest.fixture(params=["egl", "tiny"])
def render_client(request):
    cid = p.connect(p.DIRECT)
    try:
        name = camera.load_renderer(cid) if request.param == "egl" else "tiny"
        yield cid, name
    finally:
        p.disconnect(cid)


def test_render_matches_pinhole_projection_and_depth(render_client):
    cid, renderer = render_client
    K = FETCH_HEAD_CAMERA
    T_world_cam = camera.T_world_base(0.3, -0.2, 0.25) @ camera.T_base_cam(0.1, 0.3, 0.7)

    # Body base: a box with faces parallel to the image, its centre 1.1 m ahead, right, below.
    half_a = np.array([0.04, 0.03, 0.02])
    T_cam_a = make_T(t=(0.10, 0.06, 1.1))
    # Its link 0: a box turned about all three axes, up and to the left.
    half_b = np.array([0.05, 0.02, 0.03])
    R_ab = Rotation.from_euler("xyz", [0.4, -0.6, 0.9]).as_matrix()
    T_a_b = make_T(R_ab, (-0.25, -0.12, 0.15))
    T_world_a = T_world_cam @ T_cam_a

    def shapes(half, color):
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=cid)
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half.tolist(), rgbaColor=color, physicsClientId=cid
        )
        return col, vis

    col_a, vis_a = shapes(half_a, [0.8, 0.2, 0.2, 1])
    col_b, vis_b = shapes(half_b, [0.2, 0.2, 0.8, 1])
    body = p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=col_a,
        baseVisualShapeIndex=vis_a,
        basePosition=T_world_a[:3, 3].tolist(),
        baseOrientation=R_to_quat_xyzw(T_world_a[:3, :3]).tolist(),
        linkMasses=[0],
        linkCollisionShapeIndices=[col_b],
        linkVisualShapeIndices=[vis_b],
        linkPositions=[T_a_b[:3, 3].tolist()],
        linkOrientations=[R_to_quat_xyzw(R_ab).tolist()],
        linkInertialFramePositions=[[0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]],
        linkParentIndices=[0],
        linkJointTypes=[p.JOINT_FIXED],
        linkJointAxis=[[0, 0, 1]],
        physicsClientId=cid,
    )
    state = p.getLinkState(body, 0, computeForwardKinematics=True, physicsClientId=cid)
    T_world_b = make_T(quat_xyzw_to_R(state[5]), state[4])
    np.testing.assert_allclose(T_world_b, T_world_a @ T_a_b, atol=1e-6)

    img = camera.render(cid, T_world_cam, K, NEAR, FAR, renderer)
    assert img.rgb.shape == (480, 640, 3) and img.rgb.dtype == np.uint8
    assert img.depth.shape == (480, 640) and img.depth.dtype == np.float32
    background = img.body_ids == -1
    assert np.isnan(img.depth[background]).all() and (img.link_ids[background] == -1).all()

    # px: EGL's silhouettes match the pinhole model exactly here, TinyRenderer's are ~0.5 px off
    tol, tol_centroid = (0.5, 0.35) if renderer == "egl" else (1.0, 0.8)
    for link, T_world_box, half in ((-1, T_world_a, half_a), (0, T_world_b, half_b)):
        mask = (img.body_ids == body) & (img.link_ids == link)
        assert mask.sum() > 200
        p_cam = transform_points(inv_T(T_world_cam) @ T_world_box, _box_corners(half))
        outside, missing, centroid_offset = _silhouette_errors(mask, _project(K, p_cam))
        assert outside <= tol and missing <= tol, (renderer, link, outside, missing)
        assert np.all(np.abs(centroid_offset) <= tol_centroid), (renderer, link, centroid_offset)
        centre = _project(K, transform_points(inv_T(T_world_cam) @ T_world_box, np.zeros((1, 3))))
        u, v = np.rint(centre[0]).astype(int)
        assert mask[v, u]

    # The near face of the base box is fronto-parallel: its depth is known exactly.
    z_face = T_cam_a[2, 3] - half_a[2]
    face = _project(
        K, np.array([[0.10 - 0.04, 0.06 - 0.03, z_face], [0.10 + 0.04, 0.06 + 0.03, z_face]])
    )
    (u0, v0), (u1, v1) = np.ceil(face[0] + 1).astype(int), np.floor(face[1] - 1).astype(int)
    depth_face = img.depth[v0 : v1 + 1, u0 : u1 + 1]
    assert depth_face.size > 500
    np.testing.assert_allclose(depth_face, z_face, atol=0.003)
    assert abs(float(np.median(depth_face)) - z_face) < 0.001
    assert img.rgb[(v0 + v1) // 2, (u0 + u1) // 2, 0] > 100  # the red box is red
