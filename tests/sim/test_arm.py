"""The Fetch in pybullet: arm pushes (distance and direction, determinism, refusals that
move nothing), the robot's pixels in the instance mask, joint states in the ground truth and
in recorded bags, the gripper and a grasp, and the step-wise World API."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError, SceneError
from gtsam_ip.geometry import inv_T, quat_xyzw_to_R, transform_points
from gtsam_ip.paths import SCENES_DIR
from gtsam_ip.robot.model import FETCH_ARM_JOINTS, load_fetch
from gtsam_ip.sim.noise import NoiseConfig
from gtsam_ip.sim.recorder import Recorder
from gtsam_ip.sim.scene import ObjectPushSpec, PushSpec, Scene, load_scene
from gtsam_ip.sim.world import World
from gtsam_ip.types import ROBOT_MASK_VALUE
from tests.sim.test_world import assert_tucked


def arm_scene_data(objects=("tea_box",), pushes=(), **extra) -> dict:
    """The shipped arm_two_objects scene with the named objects and the given pushes."""
    data = load_scene(SCENES_DIR / "arm_two_objects.yaml").to_dict()
    data["objects"] = [o for o in data["objects"] if o["name"] in objects]
    data["pushes"] = list(pushes)
    data.update(extra)
    return data


def scene_of(data: dict, tmp_path=None) -> Scene:
    return Scene.from_dict(data, None if tmp_path is None else tmp_path / "scene.yaml")


def centre(world: World, name: str) -> np.ndarray:
    return world.object_pose(name)[:3, 3].copy()


@pytest.mark.parametrize("direction_deg, distance", [(30.0, 0.1), (120.0, 0.08)])
def test_an_arm_push_moves_a_lone_box_the_commanded_distance_and_direction(direction_deg, distance):
    data = arm_scene_data()
    data["objects"][0]["pose"].update(x=-0.12, y=-0.05)
    push = ObjectPushSpec("tea_box", distance, direction_deg=direction_deg)
    with World(scene_of(data), renderer="tiny") as world:
        before = centre(world, "tea_box")
        result = world.push(push)
        moved = centre(world, "tea_box") - before
        assert result.completed, result.reason
        assert_tucked(world)
        tilt = math.degrees(math.acos(min(1.0, world.object_pose("tea_box")[2, 2])))
    assert result.plan.distance_m == distance and not result.plan.shortened
    length = float(np.linalg.norm(moved[:2]))
    angle = math.degrees(math.atan2(moved[1], moved[0]))
    assert abs(length - distance) < 0.3 * distance, length
    assert abs((angle - direction_deg + 180) % 360 - 180) < 20.0, angle
    assert abs(moved[2]) < 0.002 and tilt < 3.0  # slid, not tipped


def test_a_seeded_planned_push_is_deterministic():
    data = arm_scene_data(objects=("cracker_box", "tea_box"))
    data["objects"][1]["pose"]["x"] = 0.02  # apart: as after arm_two_objects' first push
    push = ObjectPushSpec("cracker_box", 0.06)  # planned: the angle is sampled
    runs = []
    for _ in range(2):
        with World(scene_of(data), renderer="tiny") as world:
            result = world.push(push)
            runs.append((result.plan.angle_rad, world.object_poses(), world.joint_positions()))
    assert result.completed and result.plan.potential_angle_rad is not None
    (a1, poses1, q1), (a2, poses2, q2) = runs
    assert a1 == a2 and q1 == q2
    for name in poses1:
        np.testing.assert_array_equal(poses1[name], poses2[name])
    other = dict(data, push_seed=1)
    with World(scene_of(other), renderer="tiny") as world:
        assert world.plan_push(push).angle_rad != a1  # another seed, another angle


def test_a_refused_push_leaves_the_world_unchanged():
    # Pushing the tea box away from the cracker box it touches: the hand would have to come
    # down between them.
    data = arm_scene_data(objects=("cracker_box", "tea_box"))
    refused = ObjectPushSpec("tea_box", 0.1, direction_deg=-90.0)
    with World(scene_of(data), renderer="tiny") as world:
        poses = world.object_poses()
        joints = world.joint_positions()
        t0 = world.sim_time_s
        result = world.push(refused, render_steps=[60, 120])
        assert not result.completed and result.reason.startswith("collision")
        assert not result.plan.ok and not result.plan.trajectories
        for name, T in world.object_poses().items():
            np.testing.assert_array_equal(T, poses[name])
        assert world.joint_positions() == joints
        # The push's nominal time passes and its frames are rendered, nothing moving.
        assert world.sim_time_s - t0 == pytest.approx(0.1 / 0.07, abs=0.01)
        assert [f.timestamp_ns for f in result.frames] == sorted(
            {f.timestamp_ns for f in result.frames}
        )
        assert len(result.frames) == 2
        # Out of reach: refused too, nothing moves.
        far = PushSpec(start=(0.28, 0.45), direction_deg=0.0, distance=0.05)
        result = world.push(far)
        assert not result.completed and world.joint_positions() == joints


def test_robot_pixels_have_their_own_mask_value_and_leave_the_view_at_rest():
    data = arm_scene_data(objects=("cracker_box", "tea_box"))
    push = ObjectPushSpec("tea_box", 0.1, direction_deg=0.0)
    with World(scene_of(data), renderer="tiny") as world:
        rest = world.render()
        result = world.push(push, render_steps=[120])
        after = world.render()
        T_world_base = world.actuator.T_world_base
    (during,) = result.frames
    for frame in (rest, after):  # the tucked arm is out of view
        assert set(np.unique(frame.ground_truth.instance_mask)) == {-1, 0, 1}
    mask = during.ground_truth.instance_mask
    assert set(np.unique(mask)) <= {ROBOT_MASK_VALUE, -1, 0, 1}
    robot = mask == ROBOT_MASK_VALUE
    assert robot.sum() > 20_000  # the arm reaches across the view
    # The robot's pixels are the arm's surface: in front of the camera, above the floor,
    # within the arm's reach of the base.
    v, u = np.nonzero(robot & np.isfinite(during.depth))
    z = during.depth[v, u].astype(np.float64)
    K = during.intrinsics
    p_cam = np.column_stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z])
    p_base = transform_points(inv_T(T_world_base) @ during.ground_truth.T_world_cam, p_cam)
    assert len(p_base) > 0.99 * robot.sum()
    assert np.all(np.linalg.norm(p_base[:, :2], axis=1) < 1.3) and np.all(p_base[:, 2] > 0.3)
    # The objects keep their indices where the arm does not cover them.
    assert (mask == 0).sum() > 500 and (mask == 1).sum() > 300


def test_joint_states_in_the_frames_and_in_the_recording(tmp_path):
    from rosbags.highlevel import AnyReader

    from gtsam_ip.io.rosbag import McapBagWriter

    data = arm_scene_data(
        objects=("cracker_box", "tea_box"),
        pushes=[{"object": "tea_box", "direction_deg": 0.0, "distance": 0.1}],
    )
    scene = scene_of(data, tmp_path)
    with Recorder(
        scene,
        max_frames=3,
        render_during_pushes=True,
        renderer="tiny",
        noise=NoiseConfig(enabled=False),
    ) as rec:
        gt = rec.ground_truth()
        frames = list(rec.frames())
    robot = load_fetch()
    doc = gt.scene["robot"]
    assert doc["joint_names"] == list(robot.joint_names) and doc["pusher"] == "arm"
    q_rest = dict(zip(doc["joint_names"], doc["positions"], strict=True))
    assert q_rest["shoulder_pan_joint"] == 1.32 and q_rest["torso_lift_joint"] == 0.35
    assert all(f.ground_truth.joint_positions for f in frames)
    joints = [f.ground_truth.joint_positions for f in frames]
    assert set(joints[0]) == set(robot.joint_names)
    assert max(abs(joints[0][n] - q_rest[n]) for n in q_rest) < 1e-3  # tucked
    moving = max(abs(joints[1][n] - q_rest[n]) for n in FETCH_ARM_JOINTS)
    assert moving > 0.3  # frame 1 is taken during the push: the arm is out

    path = tmp_path / "arm.mcap"
    McapBagWriter().write(path, frames, gt)
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        messages = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(messages) == len(frames)
    for msg, frame in zip(messages, frames, strict=True):
        assert list(msg.name) == list(robot.joint_names)
        expected = [frame.ground_truth.joint_positions[n] for n in msg.name]
        np.testing.assert_allclose(msg.position, expected, atol=1e-12)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == frame.timestamp_ns
    # /tf and /tf_static carry the link tree as a robot's state publisher sends it: the
    # chain base_link -> ... -> the optical frame is the camera mount.
    with AnyReader([path]) as reader:
        tf = [c for c in reader.connections if c.topic == "/tf"]
        static = [c for c in reader.connections if c.topic == "/tf_static"]
        per_frame = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(tf)]
        (fixed,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(static)]
    assert len(per_frame) == len(frames)

    def tree_of(*messages):
        out = {}
        for m in messages:
            for t in m.transforms:
                q, p = t.transform.rotation, t.transform.translation
                T = np.eye(4)  # noqa: N806
                T[:3, :3] = quat_xyzw_to_R([q.x, q.y, q.z, q.w])
                T[:3, 3] = [p.x, p.y, p.z]
                out[t.child_frame_id] = (t.header.frame_id, T)
        return out

    for msg, frame in zip(per_frame, frames, strict=True):
        links = tree_of(fixed, msg)
        T, name = np.eye(4), frame.frame_id  # noqa: N806
        while name != "base_link":
            parent, T_parent_child = links[name]  # noqa: N806
            T, name = T_parent_child @ T, parent  # noqa: N806
        # The measured head joints (position control) are within 1e-6 of the commanded ones.
        np.testing.assert_allclose(T, np.array(doc["T_base_cam"]), atol=1e-5)
    moving = {t.child_frame_id for t in per_frame[0].transforms}
    assert "shoulder_pan_link" in moving and "head_camera_rgb_optical_frame" not in moving


def test_gripper_grasp_and_the_step_api(tmp_path):
    data = arm_scene_data()
    data["objects"][0].update(name="block", size=[0.05, 0.05, 0.1], mass=0.1, friction=0.8)
    data["objects"][0]["pose"].update(x=-0.12, y=0.0)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])  # from above
    T[:3, 3] = [-0.12, 0.0, 0.08]
    with World(scene_of(data, tmp_path), renderer="tiny") as world:
        t0 = world.sim_time_s
        world.step(24)
        assert world.sim_time_s - t0 == pytest.approx(0.1)
        z0 = centre(world, "block")[2]
        result = world.grasp(T, target="block")
        assert result.completed and result.holding, result
        assert result.finger_gap_m == pytest.approx(0.025, abs=0.003)  # 5 cm block, 2 fingers
        assert centre(world, "block")[2] - z0 == pytest.approx(0.1, abs=0.01)  # lifted
        assert world.set_gripper(0.05) == pytest.approx(0.05, abs=1e-3)  # released
        world.settle()
        assert centre(world, "block")[2] == pytest.approx(z0, abs=0.002)
        world.tuck()
        assert_tucked(world)
        # Move: the joints follow a timed line to the target configuration.
        arm = world.actuator
        q = arm.planner.q_untucked()
        world.move_arm(q)
        q_now = np.array(list(world.joint_positions().values()))
        assert np.abs(q_now - q).max() < 2e-3
        # Unreachable grasps are refused and move nothing.
        far = T.copy()
        far[:3, 3] = [0.28, 0.45, 0.08]
        before = world.joint_positions()
        assert not world.grasp(far).completed and world.joint_positions() == before


def test_after_a_grasp_the_arm_goes_back_the_way_it_came_and_leaves_a_neighbour_alone(
    tmp_path,
):
    data = arm_scene_data(objects=("tea_box", "cracker_box"))
    block, other = sorted(data["objects"], key=lambda o: o["name"] != "tea_box")
    block.update(name="block", size=[0.05, 0.05, 0.1], mass=0.1, friction=0.8)
    block["pose"].update(x=-0.12, y=0.0)
    other["pose"].update(x=-0.12, y=0.18)
    T_world_gripper = np.eye(4)  # noqa: N806
    T_world_gripper[:3, :3] = np.column_stack([[0, 0, -1.0], [0, 1, 0], [1, 0, 0]])
    T_world_gripper[:3, 3] = [-0.12, 0.0, 0.08]
    with World(scene_of(data, tmp_path), renderer="tiny") as world:
        arm = world.actuator
        neighbour = other["name"]
        before = centre(world, neighbour)
        plan = arm.planner.plan_grasp(
            arm.T_base_world @ T_world_gripper,
            arm.support(),
            arm.obstacles(),
            target_name="block",
            q_start=arm.q(),
        )
        assert plan.ok, plan
        assert world.execute_grasp(plan).holding
        world.undo_grasp(plan)
        # Back at the rest pose along the plan's own (checked) approach, reversed: no
        # unchecked joint-space line from beside the objects.
        assert_tucked(world, atol=5e-3)
        world.settle()
        assert np.linalg.norm(centre(world, neighbour) - before) < 0.005
        assert centre(world, "block")[2] == pytest.approx(0.05, abs=0.01)  # put back down
        assert world.fallen_objects == frozenset()
        # An object off the table is reported as fallen once the scene settles.
        body = world.object_ids[world.scene.object_index(neighbour)]
        world._p.resetBasePositionAndOrientation(
            body, [0.0, 3.0, -1.0], [0, 0, 0, 1], physicsClientId=world.client
        )
        world.settle()
        assert world.fallen_objects == frozenset({neighbour})


def test_the_finger_cannot_grasp_and_the_robot_must_clear_the_table():
    with World(load_scene(SCENES_DIR / "one_object.yaml"), renderer="tiny") as world:
        assert world.pusher == "finger" and world.joint_positions() == {}
        with pytest.raises(ConfigError, match="cannot grasp"):
            world.grasp(np.eye(4))
        with pytest.raises(ConfigError, match="pusher: arm"):
            world.plan_push(ObjectPushSpec("cracker_box", 0.1))
    data = copy.deepcopy(arm_scene_data())
    data["robot"]["base"]["x"] = -0.55  # the base cylinder (r 0.28) reaches into the table
    with pytest.raises(SceneError, match="touches the table"):
        World(scene_of(data), renderer="tiny")
