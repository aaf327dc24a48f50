"""Pinocchio forward kinematics against pybullet's link frames; Jacobians against finite
differences; the head camera against the simulator's former hand-written head chain."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.kinematics import Kinematics
from gtsam_ip.robot.model import (
    FETCH_CAMERA_FRAME,
    FETCH_DEPTH_CAMERA_FRAME,
    FETCH_URDF,
    load_fetch,
)
from tests.sim.head_reference import hand_written_T_base_cam


@pytest.fixture(scope="module")
def robot():
    return load_fetch()


@pytest.fixture(scope="module")
def kin(robot):
    return Kinematics(robot)


@pytest.fixture(scope="module")
def bullet():
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(FETCH_URDF), useFixedBase=True, physicsClientId=client)
    yield client, body
    p.disconnect(client)


def test_every_link_matches_pybullet(robot, kin, bullet):
    client, body = bullet
    joints = {}
    links = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        info = p.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    assert set(links) | {"base_link"} == set(robot.link_names)
    rng = np.random.default_rng(0)
    for trial in range(20):
        q = robot.random_configuration(rng)
        if trial % 2:  # continuous joints beyond [-pi, pi] give the same frames
            for name in robot.continuous:
                q[robot.joint_index(name)] += 2 * np.pi * rng.choice([-1, 1])
        for name, value in robot.joint_values(q).items():
            p.resetJointState(body, joints[name], value, physicsClientId=client)
        poses = kin.frame_poses(q)
        np.testing.assert_allclose(poses["base_link"], np.eye(4), atol=1e-12)
        for link, index in links.items():
            state = p.getLinkState(
                body, index, computeForwardKinematics=True, physicsClientId=client
            )
            position, quat = np.array(state[4]), state[5]
            R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
            assert np.abs(poses[link][:3, 3] - position).max() < 1e-6, link
            assert np.abs(poses[link][:3, :3] - R).max() < 1e-6, link


def test_pybullet_reads_every_links_mass(bullet):
    client, body = bullet
    masses = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        link = p.getJointInfo(body, j, physicsClientId=client)[12].decode()
        masses[link] = p.getDynamicsInfo(body, j, physicsClientId=client)[0]
    assert 1.0 not in masses.values()  # no link fell back to pybullet's 1 kg default
    assert masses["gripper_link"] == pytest.approx(1.52)
    assert masses["head_camera_rgb_optical_frame"] == pytest.approx(0.001)


@pytest.mark.parametrize(
    "frame", ["gripper_link", "elbow_flex_link", FETCH_CAMERA_FRAME, "l_gripper_finger_link"]
)
def test_frame_jacobians_match_finite_differences(robot, kin, frame):
    rng = np.random.default_rng(1)
    h = 1e-6
    for _ in range(3):
        q = robot.random_configuration(rng)
        T0 = kin.T_base_frame(q, frame)
        numeric = np.zeros((6, robot.n))
        for i in range(robot.n):
            dq = np.zeros(robot.n)
            dq[i] = h
            Tp, Tm = kin.T_base_frame(q + dq, frame), kin.T_base_frame(q - dq, frame)
            numeric[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
            numeric[3:, i] = pin.log3(Tp[:3, :3] @ Tm[:3, :3].T) / (2 * h)
        J = kin.frame_jacobian(q, frame)
        np.testing.assert_allclose(J, numeric, atol=1e-6)
        R, t = T0[:3, :3], T0[:3, 3]
        local = kin.frame_jacobian(q, frame, "local")
        np.testing.assert_allclose(local[:3], R.T @ J[:3], atol=1e-9)
        np.testing.assert_allclose(local[3:], R.T @ J[3:], atol=1e-9)
        world = kin.frame_jacobian(q, frame, "world")
        np.testing.assert_allclose(world[:3], J[:3] + np.cross(t, J[3:].T).T, atol=1e-9)
    with pytest.raises(ConfigError, match="reference"):
        kin.frame_jacobian(q, frame, "global")


def test_head_camera_agrees_with_the_simulator(robot, kin):
    for torso, pan, tilt in [
        (0.0, 0.0, 0.0),
        (0.35, 0.0, 0.75),
        (0.2, -0.6, 1.2),
        (0.386, 1.5, -0.7),
    ]:
        q = robot.configuration(
            {"torso_lift_joint": torso, "head_pan_joint": pan, "head_tilt_joint": tilt}
        )
        for frame in (FETCH_CAMERA_FRAME, FETCH_DEPTH_CAMERA_FRAME):
            np.testing.assert_allclose(
                kin.T_base_frame(q, frame),
                hand_written_T_base_cam(torso, pan, tilt, frame),
                atol=1e-12,
            )
