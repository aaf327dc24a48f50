"""The push planner without pybullet: the potential field's direction on constructed layouts,
the angle's spread, the planned motion's geometry and limits, shortening, refusals and
determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError
from gtsam_ip.robot.config import RobotConfig
from gtsam_ip.robot.kinematics import Kinematics
from gtsam_ip.robot.model import FETCH_GRIPPER_FRAME, fetch_tuck, load_fetch
from gtsam_ip.robot.push import (
    COLLISION,
    UNREACHABLE,
    WORKSPACE,
    Obstacle,
    PushPlanner,
    SupportRect,
    potential_direction,
    sample_push_angle,
)

TABLE_Z = 0.72


def table(centre=(0.8, 0.0), size=(0.6, 1.0), yaw=0.0) -> SupportRect:
    """The shipped scenes' table in base_link: its top's centre 0.8 m ahead, 0.72 m up."""
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [centre[0], centre[1], TABLE_Z]
    return SupportRect(T, size, thickness=TABLE_Z)


def box(name, x, y, size=(0.08, 0.12, 0.08), yaw=0.0) -> Obstacle:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [x, y, TABLE_Z + size[2] / 2]
    return Obstacle.box(name, T, size)


def at(x, y, z=TABLE_Z) -> np.ndarray:
    return np.array([x, y, z])


@pytest.fixture(scope="module")
def robot():
    return load_fetch()


@pytest.fixture(scope="module")
def planner(robot):
    q_rest = fetch_tuck(
        robot, robot.configuration({"torso_lift_joint": 0.35, "head_tilt_joint": 0.75})
    )
    return PushPlanner(q_rest, robot)


# ------------------------------------------------------------------------- the direction


def test_the_least_exit_distance_of_many_points_is_each_points_own_least():
    # min_exit_distance (all points at once) against exit_distance point by point, exactly:
    # the policy's free space ahead relies on the two being the same.
    support = table(size=(0.6, 1.0))
    rng = np.random.default_rng(4)
    for margin in (0.0, 0.03, 0.31):
        for _ in range(50):
            xy = rng.uniform([-0.35, -0.55], [0.35, 0.55], size=(int(rng.integers(1, 30)), 2))
            a = rng.uniform(-math.pi, math.pi)
            for d in (np.array([math.cos(a), math.sin(a)]), np.array([0.0, -1.0])):
                each = min(support.exit_distance(p, d, margin) for p in xy)
                assert support.min_exit_distance(xy, d, margin) == each
    beyond = np.array([[0.2, 0.0]])  # already within the margin: it cannot move outwards
    assert support.min_exit_distance(beyond, np.array([1.0, 0.0]), 0.2) == 0.0
    assert support.min_exit_distance(beyond, np.array([-1.0, 0.0]), 0.2) > 0.0
    assert support.min_exit_distance(beyond, np.array([1.0, 0.0]), 0.3) == -math.inf


def test_potential_direction_on_constructed_layouts():
    support = table()
    centre = at(0.8, 0.0)  # the table's centre

    def angle(target, others, weight=0.0):
        a, _ = potential_direction(target, np.array(others).reshape(-1, 3), support, weight)
        return math.degrees(a)

    # One neighbour: straight away from it.
    assert angle(centre, [at(0.9, 0.0)]) == pytest.approx(180.0)
    assert angle(centre, [at(0.8, -0.1)]) == pytest.approx(90.0)
    # Two at the same distance, one ahead and one to the left: away from both, diagonally.
    assert angle(centre, [at(0.9, 0.0), at(0.8, 0.1)]) == pytest.approx(-135.0)
    # Symmetric neighbours cancel.
    _, force = potential_direction(centre, np.array([at(0.8, 0.1), at(0.8, -0.1)]), support, 0.0)
    np.testing.assert_allclose(force, 0.0, atol=1e-9)
    # 1/r: the force falls as 1/r^2, so a neighbour at 5 cm beats one at 20 cm on the other
    # side (400 against 25), and a third of it at 10 cm beside the far one still loses.
    assert angle(centre, [at(0.85, 0.0), at(0.6, 0.0)]) == pytest.approx(180.0)
    F = np.array([-1 / 0.05**2, 0.0]) + np.array([1 / 0.2**2, 0.0]) + np.array([0.0, -1 / 0.1**2])
    a = angle(centre, [at(0.85, 0.0), at(0.6, 0.0), at(0.8, 0.1)])
    assert a == pytest.approx(math.degrees(math.atan2(F[1], F[0])))
    # The support's boundary repels from its closest point: near the left edge, go right;
    # near the near edge (x = 0.5), go away from the robot; weight scales it against a
    # neighbour.
    assert angle(at(0.8, 0.42), [], 1.0) == pytest.approx(-90.0)
    assert angle(at(0.55, 0.1), [], 1.0) == pytest.approx(0.0)
    neighbour = [at(0.6, 0.0)]  # 5 cm beyond the target, which is 5 cm from the near edge
    assert angle(at(0.55, 0.0), neighbour, 2.0) == pytest.approx(0.0)
    assert angle(at(0.55, 0.0), neighbour, 0.5) == pytest.approx(180.0)
    _, tie = potential_direction(at(0.55, 0.0), np.array(neighbour), support, 1.0)
    np.testing.assert_allclose(tie, 0.0, atol=1e-9)
    # Angles are in the support's frame: the same layout on a table turned by 90 degrees.
    turned = table(yaw=math.pi / 2, size=(1.0, 0.6))
    a, _ = potential_direction(centre, np.array([at(0.9, 0.0)]), turned, 0.0)
    assert math.degrees(a) == pytest.approx(90.0)
    np.testing.assert_allclose(turned.direction(a), [-1.0, 0.0, 0.0], atol=1e-12)


def test_the_executed_angle_is_sampled_around_the_potential_direction():
    rng = np.random.default_rng(0)
    draws = np.array([sample_push_angle(0.3, 0.4, rng) for _ in range(4000)])
    assert draws.mean() == pytest.approx(0.3, abs=0.02)
    assert draws.std() == pytest.approx(0.4, abs=0.002)  # measured 0.4 - 0.00068
    again = np.random.default_rng(0)
    assert sample_push_angle(0.3, 0.4, again) == draws[0]
    assert RobotConfig().push.sigma_rad == 0.4  # the paper's sigma_p


# ----------------------------------------------------------------------------- planning


def tool_points(planner, trajectory) -> np.ndarray:
    kin = Kinematics(planner.robot)
    out = []
    for q in trajectory.q:
        T = kin.T_base_frame(q, FETCH_GRIPPER_FRAME)
        out.append(T[:3, 3] + T[:3, 0] * planner.config.push.tool_offset_m)
    return np.array(out)


def test_a_planned_push_comes_from_behind_and_moves_in_a_straight_line(planner):
    support = table()
    target = box("tea", 0.7, -0.08)
    neighbour = box("cracker", 0.7, 0.06, size=(0.07, 0.16, 0.2))
    plan = planner.plan(
        0.0, support, [target, neighbour], target=target.centroid, target_name="tea"
    )
    assert plan.ok, plan.detail
    assert [t.label for t in plan.trajectories] == [
        "approach", "approach", "descend", "push", "retract", "return", "return",
    ]  # fmt: skip
    cfg = planner.config.push
    # The line: behind the target's near face by the gap, at the push height, straight
    # along +x for the distance plus the gap.
    (line,) = plan.trajectory("push")
    points = tool_points(planner, line)
    # Measured: 0.21, 0.045, 0.032, 0.11 and 0.16 um; bounded at twice the IK's tolerance
    # (10 um per coordinate: a solve may stop anywhere below it).
    np.testing.assert_allclose(points[0], plan.line_start, atol=2e-5)
    np.testing.assert_allclose(points[-1], plan.line_end, atol=2e-5)
    assert np.abs(points[:, 1] + 0.08).max() < 2e-5
    assert np.abs(points[:, 2] - (TABLE_Z + cfg.height_m)).max() < 2e-5
    assert points[-1, 0] - points[0, 0] == pytest.approx(0.1 + cfg.contact_gap_m, abs=2e-5)
    assert points[0, 0] < 0.7 - 0.04 - cfg.contact_gap_m  # behind the near face
    assert line.speed == pytest.approx(cfg.speed_mps)
    # From the rest pose and back to it, within the joint limits and the velocity limits.
    np.testing.assert_allclose(plan.trajectories[0].start, planner.q_rest)
    end = plan.final_configuration - planner.q_rest
    assert np.abs(np.mod(end + math.pi, 2 * math.pi) - math.pi).max() < 1e-9
    for traj in plan.trajectories:
        assert np.all(traj.peak_joint_speeds() <= planner.velocity_limits + 1e-9), traj.label
    # The descent comes straight down onto the line's start.
    (down,) = plan.trajectory("descend")
    above = tool_points(planner, down)
    assert np.abs(above[:, :2] - points[0, :2]).max() < 2e-5  # measured 2.3 um
    assert above[0, 2] > TABLE_Z + 0.2 + cfg.approach_clearance_m  # above the cracker box


def test_pushes_near_the_edge_are_shortened_or_refused(planner):
    support = table()
    cfg = planner.config.push
    target = box("tea", 0.95, 0.0)  # its far face 0.11 m from the far edge at x = 1.1
    plan = planner.plan(0.0, support, [target], target=target.centroid, target_name="tea")
    radius = math.hypot(0.04, 0.06)
    room = 1.1 - cfg.workspace_margin_m - radius - 0.95
    assert plan.ok and plan.shortened and plan.distance_m == pytest.approx(room)
    assert plan.requested_distance_m == cfg.distance_m
    # At the edge already: no room to push outwards, but inwards is fine.
    edge = box("tea", 0.8, 0.5 - 0.06)
    out = planner.plan(math.pi / 2, support, [edge], target=edge.centroid, target_name="tea")
    assert not out.ok and out.reason == WORKSPACE and not out.trajectories
    inwards = planner.plan(-math.pi / 2, support, [edge], target=edge.centroid, target_name="tea")
    assert inwards.reason != WORKSPACE


def test_pushes_that_cannot_be_reached_or_collide_are_refused(planner):
    far = table(centre=(1.6, 0.0), size=(0.6, 1.0))
    target = box("far", 1.6, 0.0)
    plan = planner.plan(0.0, far, [target], target=target.centroid, target_name="far")
    assert not plan.ok and plan.reason == UNREACHABLE and not plan.trajectories
    assert "pre-push" in plan.detail
    # A tall box touching the target's back: the hand cannot come down behind it.
    support = table()
    target = box("tea", 0.7, 0.0)
    wall = box("wall", 0.7 - 0.04 - 0.05, 0.0, size=(0.1, 0.3, 0.25))
    plan = planner.plan(0.0, support, [target, wall], target=target.centroid, target_name="tea")
    assert not plan.ok and plan.reason == COLLISION and "wall" in plan.detail
    with pytest.raises(ConfigError, match="exactly one"):
        planner.plan(0.0, support, [target])
    with pytest.raises(ConfigError, match="not among"):
        planner.plan(0.0, support, [target], target=target.centroid, target_name="nope")


def test_the_environment_is_checked_in_every_plan(planner):
    """A room's static bodies (set once, never left out like the target): a shelf 15 cm above
    the target blocks the way down; the same push without it is fine."""
    support = table()
    target = box("tea", 0.7, 0.0)

    def push():
        return planner.plan(0.0, support, [target], target=target.centroid, target_name="tea")

    assert push().ok
    shelf = Obstacle.box("room shelf", _pose(0.7, 0.0, TABLE_Z + 0.2), (0.5, 0.6, 0.04))
    planner.set_environment([shelf])
    try:
        assert planner.environment == (shelf,)
        blocked = push()
        assert not blocked.ok and blocked.reason == COLLISION and "room shelf" in blocked.detail
        with pytest.raises(ConfigError, match="not reserved"):
            planner.plan(0.0, support, [shelf], target=shelf.centroid, target_name="room shelf")
    finally:
        planner.set_environment([])
    assert push().ok
    with pytest.raises(ConfigError, match="unique"):
        planner.set_environment([shelf, shelf])


def _pose(x, y, z) -> np.ndarray:
    T = np.eye(4)  # noqa: N806
    T[:3, 3] = [x, y, z]
    return T


def test_a_seeded_plan_is_deterministic(planner, robot):
    support = table()
    objects = [box("a", 0.65, -0.12), box("b", 0.72, 0.08, size=(0.07, 0.16, 0.2))]
    others = np.array([objects[1].centroid])

    def plan(seed, p=planner):
        rng = np.random.default_rng(seed)
        return p.plan_potential(objects[0].centroid, others, support, rng, objects, target_name="a")

    first, again = plan(5), plan(5)
    third = plan(5, PushPlanner(planner.q_rest, robot))
    assert first.ok, first.detail
    assert first.angle_rad == again.angle_rad == third.angle_rad
    for a, b, c in zip(first.trajectories, again.trajectories, third.trajectories, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.q, c.q)
    assert plan(6).angle_rad != first.angle_rad
    alpha_p, _ = potential_direction(objects[0].centroid, others, support)
    assert first.potential_angle_rad == alpha_p


def test_a_push_with_a_rotation_turns_the_hand_about_the_target(planner):
    support = table()
    target = box("tea", 0.68, -0.1)
    plan = planner.plan(
        0.0, support, [target], target=target.centroid, target_name="tea",
        rotation=math.radians(10),
    )  # fmt: skip
    assert plan.ok, plan.detail
    (line,) = plan.trajectory("push")
    kin = Kinematics(planner.robot)
    R0 = kin.T_base_frame(line.q[0], FETCH_GRIPPER_FRAME)[:3, :3]
    R1 = kin.T_base_frame(line.q[-1], FETCH_GRIPPER_FRAME)[:3, :3]
    turn = R1 @ R0.T
    # Measured: 1.8e-6 deg off the 10 deg; 1 - cos(tilt) 5e-14 (a tilt of 3e-7 rad); bounded
    # at twice the IK's rotation tolerance (1e-5 rad).
    assert math.degrees(math.atan2(turn[1, 0], turn[0, 0])) == pytest.approx(10.0, abs=1.2e-3)
    assert abs(turn[2, 2] - 1.0) < 1e-9  # about the support's normal only


def test_grasp_plans(planner):
    support = table()
    block = box("block", 0.68, 0.0, size=(0.05, 0.05, 0.1))
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # from above
    T[:3, 3] = [0.68, 0.0, TABLE_Z + 0.08]
    plan = planner.plan_grasp(T, support, [block], target_name="block")
    assert plan.ok, plan.detail
    assert [t.label for t in plan.trajectories][-2:] == ["reach", "lift"]
    fingers = [planner.robot.joint_index("l_gripper_finger_joint")]
    assert plan.trajectory("reach")[0].q[0][fingers] == pytest.approx(0.05)
    low = T.copy()
    low[:3, 3] = [0.68, 0.0, TABLE_Z - 0.02]  # the fingers would go through the table
    refused = planner.plan_grasp(low, support, [block], target_name="block")
    assert not refused.ok and refused.reason == COLLISION


# ---------------------------------------------------------------- the tests before any IK


def _planner_with(robot, q_rest, **push) -> PushPlanner:
    """A planner with ``push`` settings, its clouds' octree leaves as fine as the closed
    loop's (5 mm, its obstacle_spacing_m)."""
    cfg = RobotConfig()
    collision = replace(cfg.collision, cloud_resolution_m=0.005)
    return PushPlanner(
        q_rest, robot, replace(cfg, push=replace(cfg.push, **push), collision=collision)
    )


def solid_cloud(obstacle: Obstacle, spacing=0.005) -> Obstacle:
    """A box obstacle as the closed loop sees objects: a cloud filling its volume."""
    axes = [np.arange(-s / 2, s / 2 + 1e-9, spacing) for s in obstacle.size]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    T = obstacle.T_base_box
    return Obstacle.cloud(obstacle.name, grid @ T[:3, :3].T + T[:3, 3])


def test_the_reach_bound_holds_for_every_configuration(planner):
    """ArmReach is a necessary condition: the gripper's pose of any joint configuration
    passes it (slack >= 0); a pose beyond the arm by a few centimetres fails it."""
    rng = np.random.default_rng(7)
    chain, reach = planner.chain, planner.reach
    T_base_chain = chain.T_root_base
    slacks = []
    for _ in range(2000):
        T = T_base_chain @ chain.T_base_tip(chain.random_configuration(rng))
        slacks.append(reach.slack(T[:3, 3], T[:3, :3]))
    assert min(slacks) > -1e-9
    assert reach.arm_m == pytest.approx(0.219 + 0.133 + 0.197 + 0.1245)  # the URDF's links
    down = np.column_stack([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # pointing down
    assert reach.slack(np.array([1.3, 0.0, TABLE_Z + 0.2]), down) < -0.05


def test_a_push_out_of_reach_is_refused_without_an_ik_solve(robot, planner):
    far = table(centre=(1.6, 0.0), size=(0.6, 1.0))
    target = box("far", 1.6, 0.0)
    kwargs = dict(target=target.centroid, target_name="far")
    plan = planner.plan(0.0, far, [target], **kwargs)
    assert not plan.ok and plan.reason == UNREACHABLE
    assert "pre-push" in plan.detail and "beyond the arm's reach" in plan.detail
    assert plan.ik_solves == 0 and plan.collision_checks == 0
    # Without the test the IK refuses it all the same, after solving.
    off = _planner_with(robot, planner.q_rest, reach_prefilter=False)
    plain = off.plan(0.0, far, [target], **kwargs)
    assert not plain.ok and plain.reason == UNREACHABLE and plain.ik_solves > 0
    # A push from within reach whose line ends beyond it (along +x, 0.3 m): refused at
    # the line, its waypoints beyond the bound never solved; the planner without the test
    # solves (and fails) them.
    edge = table(centre=(1.05, 0.0), size=(0.8, 1.0))
    near = box("near", 0.95, 0.0)
    kwargs = dict(target=near.centroid, target_name="near", distance=0.3)
    plan = planner.plan(0.0, edge, [near], **kwargs)
    assert not plan.ok and plan.reason == UNREACHABLE and "push line" in plan.detail
    plain = off.plan(0.0, edge, [near], **kwargs)
    assert not plain.ok and plain.reason == UNREACHABLE and "push line" in plain.detail
    assert plan.ik_solves < plain.ik_solves, (plan.ik_solves, plain.ik_solves)


def test_a_hand_start_inside_a_neighbour_cloud_is_refused_without_an_ik_solve(robot, planner):
    """A tall neighbour cloud right behind the target: the hand cannot come down there,
    whatever the arm does, and the planner says so before solving any IK; without the test
    the full checks find the same collision after IK solves."""
    support = table()
    target = solid_cloud(box("tea", 0.7, 0.0))
    wall = solid_cloud(box("wall", 0.7 - 0.04 - 0.05, 0.0, size=(0.1, 0.3, 0.25)))
    kwargs = dict(target=target.centroid, target_name="tea")
    plan = _planner_with(robot, planner.q_rest).plan(0.0, support, [target, wall], **kwargs)
    assert not plan.ok and plan.reason == COLLISION and "wall" in plan.detail, plan.detail
    assert plan.ik_solves == 0 and plan.collision_checks == 0
    off = _planner_with(robot, planner.q_rest, hand_prefilter=False)
    plain = off.plan(0.0, support, [target, wall], **kwargs)
    assert not plain.ok and plain.reason == COLLISION and "wall" in plain.detail
    assert plain.ik_solves > 0 and plain.collision_checks > 0


def test_the_tests_before_ik_do_not_change_an_accepted_plan(robot, planner):
    """A reachable push between clouds: planned by the same planner twice (its octrees and
    IK solver kept), by a new one, and with both tests off, the same motion."""
    support = table()
    target = solid_cloud(box("tea", 0.7, -0.08))
    neighbour = solid_cloud(box("cracker", 0.7, 0.06, size=(0.07, 0.16, 0.2)))
    kwargs = dict(target=target.centroid, target_name="tea")
    fine = _planner_with(robot, planner.q_rest)
    plans = [
        p.plan(0.0, support, [target, neighbour], **kwargs)
        for p in (
            fine,
            fine,
            _planner_with(robot, planner.q_rest),
            _planner_with(robot, planner.q_rest, reach_prefilter=False, hand_prefilter=False),
        )
    ]
    assert all(p.ok for p in plans), [p.detail for p in plans]
    for other in plans[1:]:
        assert other.candidate == plans[0].candidate
        assert other.ik_solves == plans[0].ik_solves
        for a, b in zip(plans[0].trajectories, other.trajectories, strict=True):
            np.testing.assert_array_equal(a.q, b.q)


def test_the_hand_may_brush_named_neighbours_on_the_line_only(planner):
    """A box right ahead of the target: the hand would run into it on the push line, so the
    push is refused; with the box in ``may_touch`` the hand may brush it there (in touching
    clutter a push moves its neighbours too), but a wall where the hand comes down is still
    refused, and an unknown name is a configuration error."""
    support = table()
    target = box("tea", 0.7, 0.0)
    ahead = box("ahead", 0.78, 0.0, size=(0.04, 0.2, 0.1))
    kwargs = dict(target=target.centroid, target_name="tea")
    plan = planner.plan(0.0, support, [target, ahead], **kwargs)
    assert not plan.ok and plan.reason == COLLISION
    assert plan.detail.startswith("the push line") and "ahead" in plan.detail
    brushed = planner.plan(0.0, support, [target, ahead], may_touch=("ahead",), **kwargs)
    assert brushed.ok, brushed.detail
    wall = box("wall", 0.7 - 0.04 - 0.05, 0.0, size=(0.1, 0.3, 0.25))
    blocked = planner.plan(0.0, support, [target, wall], may_touch=("wall",), **kwargs)
    assert not blocked.ok and blocked.reason == COLLISION and "wall" in blocked.detail
    assert not blocked.detail.startswith("the push line")
    with pytest.raises(ConfigError, match="may_touch"):
        planner.plan(0.0, support, [target], may_touch=("nope",), **kwargs)
