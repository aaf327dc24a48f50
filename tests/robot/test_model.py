"""The Fetch URDF against the kinematic facts, and the model's joints, limits and chains."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError, InputError
from gtsam_ip.robot.model import (
    FETCH_ARM_JOINTS,
    FETCH_TUCK_ARM,
    FETCH_URDF,
    bounded_urdf,
    fetch_arm_chain,
    fetch_tuck,
    load_fetch,
    load_robot,
    make_chain,
)

# fetch_kinematics.md: joint, type, parent, child, origin xyz, axis, lower, upper ("-": none)
FACTS_TABLE = """
torso_lift_joint prismatic base_link torso_lift_link -0.086875,0,0.37743 z 0 0.38615
shoulder_pan_joint revolute torso_lift_link shoulder_pan_link 0.119525,0,0.34858 z -1.6056 1.6056
shoulder_lift_joint revolute shoulder_pan_link shoulder_lift_link 0.117,0,0.06 y -1.221 1.518
upperarm_roll_joint continuous shoulder_lift_link upperarm_roll_link 0.219,0,0 x - -
elbow_flex_joint revolute upperarm_roll_link elbow_flex_link 0.133,0,0 y -2.251 2.251
forearm_roll_joint continuous elbow_flex_link forearm_roll_link 0.197,0,0 x - -
wrist_flex_joint revolute forearm_roll_link wrist_flex_link 0.1245,0,0 y -2.16 2.16
wrist_roll_joint continuous wrist_flex_link wrist_roll_link 0.1385,0,0 x - -
gripper_axis fixed wrist_roll_link gripper_link 0.16645,0,0 - - -
r_gripper_finger_joint prismatic gripper_link r_gripper_finger_link 0,0.015425,0 y 0 0.05
l_gripper_finger_joint prismatic gripper_link l_gripper_finger_link 0,-0.015425,0 -y 0 0.05
head_pan_joint revolute torso_lift_link head_pan_link 0.053125,0,0.603001 z -1.57 1.57
head_tilt_joint revolute head_pan_link head_tilt_link 0.14253,0,0.057999 y -0.76 1.45
head_camera_joint fixed head_tilt_link head_camera_link 0.055,0,0.0225 - - -
head_camera_rgb_joint fixed head_camera_link head_camera_rgb_frame 0,0.02,0 - - -
head_camera_depth_joint fixed head_camera_link head_camera_depth_frame 0,0.045,0 - - -
"""


AXES = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1), "-y": (0, -1, 0), "-": None}


def _fact(line: str):
    name, kind, parent, child, xyz, axis, lower, upper = line.split()
    origin = tuple(float(v) for v in xyz.split(","))
    limits = (None, None) if lower == "-" else (float(lower), float(upper))
    return name, kind, parent, child, origin, AXES[axis], *limits


FACTS = [_fact(line) for line in FACTS_TABLE.strip().splitlines()]
MASSES = {
    "base_link": 70.1, "torso_lift_link": 10.8, "shoulder_pan_link": 2.56,
    "shoulder_lift_link": 2.66, "upperarm_roll_link": 2.33, "elbow_flex_link": 2.13,
    "forearm_roll_link": 1.66, "wrist_flex_link": 1.73, "wrist_roll_link": 0.135,
    "gripper_link": 1.52, "r_gripper_finger_link": 0.08, "l_gripper_finger_link": 0.08,
}  # fmt: skip


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split())


@pytest.fixture(scope="module")
def urdf():
    return ET.parse(FETCH_URDF).getroot()


@pytest.mark.parametrize("fact", FACTS, ids=lambda f: f[0])
def test_joints_are_the_facts(urdf, fact):
    name, kind, parent, child, xyz, axis, lower, upper = fact
    joint = urdf.find(f"joint[@name='{name}']")
    assert joint is not None
    assert joint.get("type") == kind
    assert joint.find("parent").get("link") == parent
    assert joint.find("child").get("link") == child
    np.testing.assert_allclose(_floats(joint.find("origin").get("xyz")), xyz, atol=1e-12)
    np.testing.assert_allclose(_floats(joint.find("origin").get("rpy")), (0, 0, 0), atol=1e-12)
    if axis is not None:
        np.testing.assert_allclose(_floats(joint.find("axis").get("xyz")), axis, atol=1e-12)
    if lower is not None:
        limit = joint.find("limit")
        assert (float(limit.get("lower")), float(limit.get("upper"))) == (lower, upper)


def test_optical_frames_and_every_link_has_an_inertial(urdf):
    for name in ("head_camera_rgb_optical_joint", "head_camera_depth_optical_joint"):
        rpy = _floats(urdf.find(f"joint[@name='{name}']/origin").get("rpy"))
        np.testing.assert_allclose(rpy, (-math.pi / 2, 0, -math.pi / 2), atol=1e-12)
    links = urdf.findall("link")
    assert len(links) == 19
    for link in links:
        mass = float(link.find("inertial/mass").get("value"))
        assert mass > 0, link.get("name")
        assert mass == MASSES.get(link.get("name"), mass)
    assert all(link.find("collision") is not None for link in links if link.get("name") in MASSES)
    assert not urdf.findall(".//safety_controller")


def test_continuous_joints_are_bounded_to_pi():
    robot = load_fetch()
    assert robot.continuous == ("upperarm_roll_joint", "forearm_roll_joint", "wrist_roll_joint")
    for name in robot.continuous:
        i = robot.joint_index(name)
        assert (robot.lower[i], robot.upper[i]) == (-math.pi, math.pi)
        assert robot.revolute[i]
    assert robot.n == 12 and robot.model.nq == robot.model.nv == 12
    assert robot.root_frame == "base_link"
    assert not robot.revolute[robot.joint_index("torso_lift_joint")]


def test_wrap_moves_revolute_joints_by_two_pi_into_their_limits():
    robot = load_fetch()
    q = robot.configuration({"wrist_roll_joint": 4.0, "shoulder_pan_joint": 2.0})
    wrapped = robot.wrap(q)
    assert wrapped[robot.joint_index("wrist_roll_joint")] == pytest.approx(4.0 - 2 * math.pi)
    assert wrapped[robot.joint_index("shoulder_pan_joint")] == 2.0  # no turn fits: left as is
    assert not robot.within_limits(wrapped)


def test_configurations_and_their_errors():
    robot = load_fetch()
    assert robot.within_limits(robot.neutral())
    tuck = fetch_tuck(robot)
    assert robot.within_limits(tuck)
    assert robot.joint_values(tuck)["elbow_flex_joint"] == FETCH_TUCK_ARM["elbow_flex_joint"]
    with pytest.raises(ConfigError, match="no_such_joint"):
        robot.configuration({"no_such_joint": 0.0})
    with pytest.raises(ConfigError, match="not_a_frame"):
        robot.frame_id("not_a_frame")
    with pytest.raises(ValueError, match="shape"):
        robot.check(np.zeros(3))


def test_bounded_urdf_names_bad_files(tmp_path):
    with pytest.raises(InputError, match="no such URDF"):
        bounded_urdf(tmp_path / "none.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot><link")
    with pytest.raises(InputError, match="cannot read"):
        load_robot(bad)
    other = tmp_path / "other.urdf"
    other.write_text("<sdf/>")
    with pytest.raises(InputError, match="not a URDF"):
        load_robot(other)


def test_arm_chain_and_its_reach_bound():
    robot = load_fetch()
    chain = fetch_arm_chain(robot)
    assert chain.joint_names == FETCH_ARM_JOINTS
    assert chain.model.nq == 8
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = chain.T_base_tip(chain.random_configuration(rng))
        assert np.linalg.norm(T[:3, 3] - chain.reach_center_base) <= chain.reach_m
    q = chain.to_robot(np.full(8, 0.1), robot.neutral())
    np.testing.assert_array_equal(chain.from_robot(q), np.full(8, 0.1))
    with pytest.raises(ConfigError, match="no joint moves"):
        make_chain(robot, "gripper_link", "gripper_link")
