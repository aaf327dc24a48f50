"""Collision checks on constructed configurations; the never-touch pairs file; the tuck pose
out of the head camera's view."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from gtsam_ip.errors import ConfigError, InputError
from gtsam_ip.robot.collision import (
    CollisionChecker,
    adjacent_link_pairs,
    load_link_pairs,
)
from gtsam_ip.robot.config import CollisionConfig
from gtsam_ip.robot.kinematics import Kinematics
from gtsam_ip.robot.model import (
    FETCH_CAMERA_FRAME,
    FETCH_COLLISION_PAIRS,
    fetch_tuck,
    load_fetch,
)
from gtsam_ip.types import FETCH_HEAD_CAMERA

ARM_LINKS = (
    "shoulder_pan_link", "shoulder_lift_link", "upperarm_roll_link", "elbow_flex_link",
    "forearm_roll_link", "wrist_flex_link", "wrist_roll_link", "gripper_link",
    "l_gripper_finger_link", "r_gripper_finger_link",
)  # fmt: skip


@pytest.fixture(scope="module")
def robot():
    return load_fetch()


@pytest.fixture()
def checker(robot):
    return CollisionChecker(robot)


def scene_table(checker):
    """The shipped scenes' table, 0.8 m in front of the base: top 0.6 x 1.0 m at 0.72 m."""
    T = np.eye(4)
    T[:3, 3] = [0.8, 0.0, 0.36]
    checker.add_box("table", T, [0.6, 1.0, 0.72])


def test_the_pairs_file_names_links_and_holds_the_adjacent_pairs(robot):
    pairs = load_link_pairs(FETCH_COLLISION_PAIRS, robot)
    assert adjacent_link_pairs(robot) <= pairs
    assert ("l_gripper_finger_link", "r_gripper_finger_link") in pairs
    # Links that do touch in some configuration stay checked.
    for pair in [("base_link", "gripper_link"), ("elbow_flex_link", "head_tilt_link")]:
        assert pair not in pairs


def test_pairs_listed_as_never_touching_do_not_touch(robot):
    everything = CollisionChecker(robot, allowed_pairs=adjacent_link_pairs(robot))
    listed = load_link_pairs(FETCH_COLLISION_PAIRS, robot) - adjacent_link_pairs(robot)
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = robot.random_configuration(rng)
        if rng.random() < 0.5:  # limits are where the closest approaches are
            at = rng.integers(0, 3, robot.n)
            q = np.where(at == 1, robot.lower, np.where(at == 2, robot.upper, q))
        assert not set(everything.self_collisions(q)) & listed


def test_bad_pairs_files(tmp_path, robot):
    path = tmp_path / "pairs.yaml"
    path.write_text("adjacent:\n  - [base_link]\n")
    with pytest.raises(InputError, match=r"adjacent\[0\]"):
        load_link_pairs(path, robot)
    path.write_text("adjacent:\n  - [base_link, no_link]\n")
    with pytest.raises(InputError, match="no_link"):
        load_link_pairs(path, robot)
    with pytest.raises(InputError, match="no such"):
        load_link_pairs(tmp_path / "none.yaml")


@pytest.mark.parametrize(
    ("joints", "expected"),
    [
        # the elbow and wrist folded back: the hand comes back onto the shoulder
        (
            {"elbow_flex_joint": 2.251, "wrist_flex_joint": 2.16},
            ("gripper_link", "shoulder_lift_link"),
        ),
        # the arm raised and the elbow bent up: the forearm hits the head
        (
            {"shoulder_lift_joint": -1.221, "elbow_flex_joint": -2.0},
            ("elbow_flex_link", "head_tilt_link"),
        ),
        # shoulder down, torso down: the hand goes into the base
        ({"shoulder_lift_joint": 1.518, "elbow_flex_joint": 1.2}, ("base_link", "gripper_link")),
    ],
)
def test_self_colliding_arm_poses(robot, checker, joints, expected):
    q = robot.configuration(joints)
    report = checker.check(q)
    assert report.in_collision and expected in report.self_pairs
    assert not report.obstacle_pairs
    assert all(a < b for a, b in report.self_pairs)


def test_the_arm_through_the_table(robot, checker):
    scene_table(checker)
    # Reaching forward and down: the hand ends below the table top.
    q = robot.configuration({"torso_lift_joint": 0.0, "shoulder_lift_joint": 0.6})
    kin = Kinematics(robot)
    assert kin.T_base_frame(q, "gripper_link")[2, 3] < 0.72
    report = checker.check(q)
    assert ("gripper_link", "table") in report.obstacle_pairs
    assert not report.self_pairs
    assert report.obstacles() == {"table"}
    assert not checker.check(q, obstacles=False)
    # Obstacles left out by name (the push planner lets the hand touch its target).
    assert not checker.check(q, ignore=("table",)).obstacle_pairs
    assert checker.check(q, ignore=("something else",)).obstacles() == {"table"}
    checker.remove("table")
    assert not checker.check(q)


def test_the_gripper_inside_a_point_cloud(robot, checker):
    kin = Kinematics(robot)
    q = robot.configuration(
        {"torso_lift_joint": 0.3, "shoulder_lift_joint": 0.3, "elbow_flex_joint": 0.4}
    )
    T = kin.T_base_frame(q, "gripper_link")
    grid = np.stack(np.meshgrid(*[np.linspace(-0.08, 0.08, 9)] * 3), -1).reshape(-1, 3)
    checker.add_point_cloud("object", T[:3, 3] + grid)
    report = checker.check(q)
    assert ("gripper_link", "object") in report.obstacle_pairs
    assert {"gripper_link", "l_gripper_finger_link"} <= report.links()
    beside = T[:3, 3] + grid + [0.0, 0.4, 0.0]
    checker.add_point_cloud("object", beside)  # replaces the first one
    assert not checker.check(q).obstacle_pairs
    # A margin brings a near cloud into contact.
    near = CollisionChecker(robot, CollisionConfig(obstacle_margin_m=0.3))
    near.add_point_cloud("object", beside)
    assert ("gripper_link", "object") in near.check(q).obstacle_pairs


def test_the_tuck_pose_is_free(robot, checker):
    scene_table(checker)
    for torso in (0.0, 0.05, 0.35, 0.386):
        for tilt in (-0.76, 0.75, 1.45):
            q = fetch_tuck(
                robot, robot.configuration({"torso_lift_joint": torso, "head_tilt_joint": tilt})
            )
            assert not checker.check(q), (torso, tilt)


def test_bad_obstacles(checker):
    with pytest.raises(ConfigError, match="size"):
        checker.add_box("b", np.eye(4), [0.1, -1.0, 0.1])
    with pytest.raises(ConfigError, match=r"\(N, 3\)"):
        checker.add_point_cloud("c", np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="no obstacle"):
        checker.remove("nothing")


# ----------------------------------------------------------------------------- the tuck pose


def _surface_points(geometry, n: int = 10) -> np.ndarray:
    """Points on a box's or cylinder's surface, in its own frame."""
    if isinstance(geometry, coal.Box):
        u = np.linspace(-1.0, 1.0, n)
        a, b = (m.ravel() for m in np.meshgrid(u, u))
        faces = []
        for axis in range(3):
            others = [i for i in range(3) if i != axis]
            for side in (-1.0, 1.0):
                face = np.zeros((a.size, 3))
                face[:, axis], face[:, others[0]], face[:, others[1]] = side, a, b
                faces.append(face * geometry.halfSide)
        return np.vstack(faces)
    assert isinstance(geometry, coal.Cylinder)
    r, h = geometry.radius, geometry.halfLength
    t, z = (m.ravel() for m in np.meshgrid(np.linspace(0, 2 * np.pi, 4 * n), np.linspace(-h, h, n)))
    rho, s = (
        m.ravel() for m in np.meshgrid(np.linspace(0, r, n), np.linspace(0, 2 * np.pi, 4 * n))
    )
    side = np.c_[r * np.cos(t), r * np.sin(t), z]
    caps = [
        np.c_[rho * np.cos(s), rho * np.sin(s), np.full(rho.size, sign * h)] for sign in (-1, 1)
    ]
    return np.vstack([side, *caps])


def visible_arm_points(robot, q) -> dict[str, int]:
    """How many surface points of each arm link project into the head camera's image."""
    cam = FETCH_HEAD_CAMERA
    assert (cam.width, cam.height, cam.fx, cam.fy) == (640, 480, 554.257, 554.257)
    T_base_cam = Kinematics(robot).T_base_frame(q, FETCH_CAMERA_FRAME)
    geom = pin.buildGeomFromUrdfString(robot.model, robot.urdf_xml, pin.GeometryType.COLLISION)
    data, gdata = robot.model.createData(), pin.GeometryData(geom)
    pin.updateGeometryPlacements(robot.model, data, geom, gdata, q)
    seen = {}
    for gid, obj in enumerate(geom.geometryObjects):
        link = robot.model.frames[obj.parentFrame].name
        if link not in ARM_LINKS:
            continue
        M = gdata.oMg[gid]
        p_base = _surface_points(obj.geometry) @ M.rotation.T + M.translation
        p_cam = (p_base - T_base_cam[:3, 3]) @ T_base_cam[:3, :3]
        front = p_cam[:, 2] > 1e-3
        u = cam.fx * p_cam[front, 0] / p_cam[front, 2] + cam.cx
        v = cam.fy * p_cam[front, 1] / p_cam[front, 2] + cam.cy
        inside = (u >= -0.5) & (u <= cam.width - 0.5) & (v >= -0.5) & (v <= cam.height - 0.5)
        if inside.any():
            seen[link] = int(inside.sum())
    return seen


def test_the_tuck_pose_is_out_of_the_head_cameras_view(robot):
    # Head poses that look at a table in front (the scenes: torso 0.35, pan 0, tilt 0.75).
    for torso in (0.0, 0.35, 0.386):
        for pan in (-0.5, 0.0, 0.5):
            for tilt in (-0.76, 0.0, 0.5, 0.75, 0.9):
                head = {"torso_lift_joint": torso, "head_pan_joint": pan, "head_tilt_joint": tilt}
                q = fetch_tuck(robot, robot.configuration(head))
                assert visible_arm_points(robot, q) == {}, head


def test_the_view_test_sees_an_arm_in_front_and_a_steep_look_down():
    robot = load_fetch()
    head = {"torso_lift_joint": 0.35, "head_tilt_joint": 0.75}
    reaching = robot.configuration({**head, "shoulder_lift_joint": 0.5, "elbow_flex_joint": 0.3})
    assert "gripper_link" in visible_arm_points(robot, reaching)
    # Looking steeply down at its own base (tilt 1.45) the robot does see its tucked arm.
    assert visible_arm_points(
        robot, fetch_tuck(robot, robot.configuration({"head_tilt_joint": 1.45}))
    )
