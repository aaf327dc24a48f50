"""The recorder: frame counts, timestamps, ground-truth document, trajectories, determinism."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError
from gtsam_ip.geometry import pose_delta
from gtsam_ip.paths import SCENES_DIR
from gtsam_ip.sim.noise import NoiseConfig
from gtsam_ip.sim.recorder import Recorder, ping_pong, trajectory_poses
from gtsam_ip.sim.scene import Scene, load_scene
from gtsam_ip.sim.world import World, WorldConfig, push_render_steps
from gtsam_ip.types import FETCH_HEAD_CAMERA


def small_trajectory_scene(**trajectory) -> Scene:
    """The shipped moving-camera objects seen along a short 3-waypoint trajectory."""
    data = load_scene(SCENES_DIR / "moving_camera.yaml").to_dict()
    data["camera_trajectory"] = {
        "waypoints": [
            {"position": [-0.75, 0.1, 0.5], "look_at": [0.0, 0.0, 0.05]},
            {"position": [-0.75, 0.0, 0.5], "look_at": [0.0, 0.0, 0.05]},
            {"position": [-0.7, -0.1, 0.55], "look_at": [0.0, 0.0, 0.05]},
        ],
        **(trajectory or {"frames_per_segment": [2, 3]}),
    }
    data["render"] = {"rate_hz": 10.0}
    return Scene.from_dict(data, SCENES_DIR / "small_trajectory.yaml")


def test_push_scene_frames_and_ground_truth():
    with Recorder(SCENES_DIR / "two_objects.yaml", seed=3) as rec:
        assert rec.num_frames == 1 + len(rec.scene.pushes) == 3
        assert rec.renderer in ("egl", "tiny")
        gt = rec.ground_truth()
        frames = list(rec.frames())
        with pytest.raises(RuntimeError):
            next(rec.frames())
    assert [f.index for f in frames] == [0, 1, 2]
    stamps = [f.timestamp_ns for f in frames]
    assert stamps[0] == 0 and all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    for f in frames:
        assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8
        assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
        assert f.intrinsics == FETCH_HEAD_CAMERA
        assert f.frame_id == "head_camera_rgb_optical_frame"
        assert set(f.ground_truth.T_world_obj) == {"cracker_box", "tea_box"}
        np.testing.assert_allclose(f.ground_truth.T_world_cam, rec.scene.T_world_cam())
    # The first push moved the tea box, the second the cracker box.
    tea = [f.ground_truth.T_world_obj["tea_box"][:3, 3] for f in frames]
    assert np.linalg.norm(tea[1] - tea[0]) > 0.05 and np.linalg.norm(tea[2] - tea[1]) < 0.005

    # The scene document.
    doc = gt.to_document()
    json.dumps(doc)
    assert doc["scene_name"] == "two_objects"
    assert doc["scene_file"] == str(SCENES_DIR / "two_objects.yaml")
    assert Scene.from_dict(doc["scene"], doc["scene_file"]) == rec.scene
    assert doc["seed"] == 3 and doc["renderer"] == rec.renderer
    assert doc["noise"]["enabled"] is True and doc["noise"]["focal_px"] == pytest.approx(554.257)
    assert doc["intrinsics"] == FETCH_HEAD_CAMERA.to_dict()
    robot = doc["robot"]
    assert robot["joint_names"] == ["torso_lift_joint", "head_pan_joint", "head_tilt_joint"]
    assert robot["positions"] == [0.35, 0.0, 0.75]
    T = np.array(robot["T_world_base"]) @ np.array(robot["T_base_cam"])
    np.testing.assert_allclose(T, rec.scene.T_world_cam(), atol=1e-12)
    assert [o["name"] for o in doc["objects"]] == ["cracker_box", "tea_box"]
    assert [o["index"] for o in doc["objects"]] == [0, 1]
    box = gt.objects[0]
    assert box.shape["kind"] == "box" and box.shape["size"] == [0.07, 0.16, 0.2]
    assert box.shape["textured"] is True
    # A box's ground-truth mesh: its 8 corners, 12 triangles.
    assert box.mesh_vertices.shape == (8, 3) and box.mesh_triangles.shape == (12, 3)
    np.testing.assert_allclose(np.abs(box.mesh_vertices), [[0.035, 0.08, 0.1]] * 8)


def test_during_push_frames_and_max_frames():
    scene = load_scene(SCENES_DIR / "one_object.yaml")
    dt = WorldConfig().time_step_s
    during = [push_render_steps(p, 0.5, dt) for p in scene.pushes]
    # The first push: 0.1 m at 0.07 m/s = 1.43 s of motion, a frame every 0.5 s: 2 frames.
    assert [len(d) for d in during] == [2, 2]
    assert during[0] == [120, 240]
    data = scene.to_dict()
    data["render"]["during_push_interval_s"] = 0.5
    scene = Scene.from_dict(data, scene.source)
    with Recorder(
        scene,
        render_during_pushes=True,
        max_frames=4,
        renderer="tiny",
        noise=NoiseConfig(enabled=False),
    ) as rec:
        assert rec.num_frames == 4  # of 1 + 2 + 2 + 2 + 1 = 7 (3 after the caps)
        frames = list(rec.frames())
    assert len(frames) == 4
    # Frames 1 and 2 are taken during the first push, 0.5 s and 1 s into its motion.
    ts = np.array([f.timestamp_ns for f in frames]) * 1e-9
    assert ts[2] - ts[1] == pytest.approx(0.5, abs=1e-6)
    y = [f.ground_truth.T_world_obj["cracker_box"][1, 3] for f in frames]
    assert y[0] < y[1] < y[2] < y[3]
    with Recorder(scene, render_during_pushes=False, renderer="tiny") as rec:
        assert rec.num_frames == 3
    with pytest.raises(ConfigError, match="max_frames"):
        Recorder(scene, max_frames=0)


def test_trajectory_interpolation_and_ping_pong():
    scene = small_trajectory_scene()
    poses = trajectory_poses(scene.camera_trajectory)
    assert len(poses) == 1 + 2 + 3
    waypoints = [w.T_world_cam() for w in scene.camera_trajectory.waypoints]
    for k, w in [(0, 0), (2, 1), (5, 2)]:
        np.testing.assert_allclose(poses[k], waypoints[w], atol=1e-12)
    mid = poses[1]  # halfway between waypoints 0 and 1
    np.testing.assert_allclose(mid[:3, 3], (waypoints[0][:3, 3] + waypoints[1][:3, 3]) / 2)
    half_angle = pose_delta(waypoints[0], waypoints[1])[1] / 2
    assert pose_delta(waypoints[0], mid)[1] == pytest.approx(half_angle, rel=1e-9)
    assert ping_pong(4, 10) == [0, 1, 2, 3, 2, 1, 0, 1, 2, 3]
    assert ping_pong(4, 2) == [0, 1]
    assert ping_pong(1, 3) == [0, 0, 0]
    # max_step_m / max_step_deg: the fewest frames that keep the motion per frame in bounds.
    stepped = small_trajectory_scene(max_step_m=0.02, max_step_deg=1.0)
    poses = trajectory_poses(stepped.camera_trajectory)
    deltas = [pose_delta(a, b) for a, b in zip(poses, poses[1:], strict=False)]
    assert all(t <= 0.02 + 1e-9 and math.degrees(r) <= 1.0 + 1e-9 for t, r in deltas)
    assert max(t for t, _ in deltas) > 0.015 or max(math.degrees(r) for _, r in deltas) > 0.8


def test_trajectory_recording_runs_back_and_forth():
    scene = small_trajectory_scene()
    poses = trajectory_poses(scene.camera_trajectory)
    with Recorder(scene, max_frames=9, noise=NoiseConfig(enabled=False)) as rec:
        assert rec.num_frames == 9
        frames = list(rec.frames())
    order = [0, 1, 2, 3, 4, 5, 4, 3, 2]
    for f, k in zip(frames, order, strict=True):
        np.testing.assert_allclose(f.ground_truth.T_world_cam, poses[k])
    assert [f.timestamp_ns for f in frames] == [round(i * 1e8) for i in range(9)]  # 10 Hz
    # A static scene: the objects never move.
    first = frames[0].ground_truth.T_world_obj
    for f in frames[1:]:
        for name, T in f.ground_truth.T_world_obj.items():
            np.testing.assert_array_equal(T, first[name])
    # Frames 4 and 6 see the scene from the same pose: only the noise could differ (off).
    np.testing.assert_array_equal(frames[4].rgb, frames[6].rgb)


def test_moving_camera_scene_moves_about_1cm_and_half_a_degree_per_frame():
    scene = load_scene(SCENES_DIR / "moving_camera.yaml")
    poses = trajectory_poses(scene.camera_trajectory)
    assert len(poses) == 100
    deltas = np.array([pose_delta(a, b) for a, b in zip(poses, poses[1:], strict=False)])
    assert 0.008 < deltas[:, 0].mean() < 0.012 and deltas[:, 0].max() < 0.013
    assert 0.4 < np.degrees(deltas[:, 1]).mean() < 0.6 and np.degrees(deltas[:, 1]).max() < 0.7
    # It goes around the table: 50 degrees of azimuth about the table centre.
    azimuth = [math.degrees(math.atan2(T[1, 3], -T[0, 3])) for T in poses]
    assert max(azimuth) - min(azimuth) == pytest.approx(50.0, abs=0.5)
    # Every object stays in view all along.
    with World(scene, renderer="tiny") as world:
        centres = [T[:3, 3] for T in world.object_poses().values()]
    K = scene.intrinsics
    for T in poses[::11]:
        p_cam = (np.linalg.inv(T) @ np.c_[centres, np.ones(len(centres))].T)[:3].T
        u, v = K.fx * p_cam[:, 0] / p_cam[:, 2] + K.cx, K.fy * p_cam[:, 1] / p_cam[:, 2] + K.cy
        assert np.all((u > 40) & (u < 600) & (v > 40) & (v < 440))


def record(scene, n: int, seed: int = 0) -> list:
    with Recorder(scene, seed=seed, max_frames=n) as rec:
        return list(rec.frames())


def test_recording_is_deterministic_bit_for_bit():
    scene = load_scene(SCENES_DIR / "three_objects.yaml")
    a = record(scene, 3)
    b = record(scene, 3)
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa.rgb, fb.rgb)
        np.testing.assert_array_equal(fa.depth, fb.depth)  # NaNs in the same places too
        np.testing.assert_array_equal(fa.ground_truth.instance_mask, fb.ground_truth.instance_mask)
        assert fa.timestamp_ns == fb.timestamp_ns
        for name in fa.ground_truth.T_world_obj:
            np.testing.assert_array_equal(
                fa.ground_truth.T_world_obj[name], fb.ground_truth.T_world_obj[name]
            )
    # Another seed changes the sensor noise only.
    c = record(scene, 1, seed=1)
    assert not np.array_equal(a[0].rgb, c[0].rgb)
    np.testing.assert_array_equal(a[0].ground_truth.instance_mask, c[0].ground_truth.instance_mask)


def test_two_worlds_side_by_side_do_not_interfere():
    one = load_scene(SCENES_DIR / "one_object.yaml")
    two = load_scene(SCENES_DIR / "two_objects.yaml")
    alone = record(one, 1)[0]
    with Recorder(one, max_frames=1) as r1, Recorder(two, max_frames=1) as r2:
        first_renderer = r1.renderer
        if r1.renderer == "egl":
            # pybullet's EGL plugin mixes up textures between live clients: one at a time.
            assert r2.renderer == "tiny"
            with pytest.raises(ConfigError, match="another World"):
                World(two, renderer="egl")
        it1, it2 = r1.frames(), r2.frames()
        f2 = next(it2)
        f1 = next(it1)
    np.testing.assert_array_equal(f1.rgb, alone.rgb)
    np.testing.assert_array_equal(f1.depth, alone.depth)
    assert set(np.unique(f2.ground_truth.instance_mask)) == {-1, 0, 1}
    # Once the first is closed, EGL is free again.
    with World(two) as world:
        assert world.renderer == first_renderer
