"""The closed loop in pybullet: a grasp of a lone box planned on its model succeeds; a seeded
two-object episode is deterministic and discovers both; the paper's experiment (random pushes,
a grasp after each) grasps; an episode runs with every ground truth accessor of the simulator
made to raise (perception alone drives the robot)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from gtsam_ip.errors import SceneError
from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.env import TabletopEnv, closed_loop_scene
from gtsam_ip.interaction.episode import END_CLEARED, END_NO_HYPOTHESIS, EpisodeRunner
from gtsam_ip.interaction.perception import estimate_scene
from gtsam_ip.interaction.policies import MapMemory, make_policy
from gtsam_ip.paths import SCENES_DIR
from gtsam_ip.pipeline import PipelineConfig
from gtsam_ip.sim.scene import Scene, load_scene

pytestmark = pytest.mark.slow

#: Keys of an interaction record that measure time, not what happened.
TIMING = ("decision_ms", "wall_s", "timing_ms", "planning_ms")


def lone_box_scene() -> Scene:
    data = load_scene(SCENES_DIR / "arm_two_objects.yaml").to_dict()
    data["objects"] = [o for o in data["objects"] if o["name"] == "tea_box"]
    data["objects"][0]["pose"].update(x=-0.1, y=0.0)
    data["pushes"] = []
    return Scene.from_dict(data, source=SCENES_DIR / "arm_two_objects.yaml")


def test_a_lone_box_is_grasped_from_its_model(tmp_path):
    with TabletopEnv(lone_box_scene(), seed=0) as env:
        runner = EpisodeRunner(env, make_policy("singulate"))
        runner.scorer.set_objects(env.truth_objects())
        obs = env.reset()
        runner._perceive(obs)
        scene = estimate_scene(runner.pipeline, obs.T_base_cam, runner.config)
        assert scene.support is not None and len(scene.hypotheses) == 1
        h = scene.hypotheses[0]
        candidates = runner.propose_grasps(scene, h)
        assert candidates, "no grasp proposed on the box's model"
        runner.memory.maps[h.id] = MapMemory(0, 0)
        from gtsam_ip.interaction.episode import _Clock

        after = runner._grasp(scene, h.id, "test", _Clock())
        inter = runner.interactions[-1]
        assert inter.kind == "grasp" and inter.outcome == "done", inter.to_dict()
        assert inter.object == "tea_box" and inter.success is True
        # The box was taken off the table: the next view shows none of it.
        assert not (after.frame.ground_truth.instance_mask == 0).any()


def test_no_grasp_is_tried_below_the_minimum_score():
    config = InteractionConfig(grasp_min_score=1.0)  # no proposal scores a perfect 1
    with TabletopEnv(lone_box_scene(), seed=0) as env:
        runner = EpisodeRunner(env, make_policy("singulate", config), config=config)
        obs = env.reset()
        runner._perceive(obs)
        scene = estimate_scene(runner.pipeline, obs.T_base_cam, runner.config)
        h = scene.hypotheses[0]
        assert runner.propose_grasps(scene, h)  # there are candidates, all below it
        runner.memory.maps[h.id] = MapMemory(0, 0)
        from gtsam_ip.interaction.episode import _Clock

        before = env.world.object_pose("tea_box")
        assert runner._grasp(scene, h.id, "test", _Clock()) is None
        inter = runner.interactions[-1]
        assert inter.outcome == "refused" and "scoring at least 1" in inter.reason
        np.testing.assert_array_equal(env.world.object_pose("tea_box"), before)  # untouched


def _episode(scene, seed, **cfg):
    config = InteractionConfig(**cfg)
    with TabletopEnv(scene, seed=seed) as env:
        return EpisodeRunner(env, make_policy("singulate", config), config=config, seed=seed).run()


def _record(result):
    lines = []
    for i in result.interactions:
        d = i.to_dict()
        for k in TIMING:
            d.pop(k, None)
        lines.append(json.dumps(d, sort_keys=True))
    maps = {m.id: m.model_points()[0] for m in result.run.maps}
    return lines, maps


def test_a_seeded_two_object_episode_repeats_exactly_and_discovers_both(tmp_path):
    from gtsam_ip.interaction.outputs import write_episode
    from gtsam_ip.sim.recorder import scene_document

    scene = load_scene(SCENES_DIR / "two_objects.yaml")
    runs = [_episode(scene, seed=1, max_pushes=6) for _ in range(2)]
    (lines_a, maps_a), (lines_b, maps_b) = (_record(r) for r in runs)
    assert lines_a == lines_b and lines_a
    assert maps_a.keys() == maps_b.keys()
    for k in maps_a:
        np.testing.assert_array_equal(maps_a[k], maps_b[k])
    with TabletopEnv(scene, seed=1) as env:
        doc = scene_document(env.world, len(runs[0].frames), False)
    metrics = write_episode(runs[0], tmp_path / "ep", doc)
    assert metrics["objects_total"] == 2
    assert metrics["objects_discovered"] == 2, [
        (o["name"], o["iou"], o["purity"]) for o in metrics["objects"]
    ]


def test_the_papers_experiment_grasps_what_a_random_push_split_off():
    # The random policy's pushes have no hand start of the policy's own: the plan's counts,
    # and the map the first push splits off is grasped (grasp_after_every_push).
    scene = load_scene(SCENES_DIR / "two_objects.yaml")
    config = InteractionConfig(max_pushes=2, grasp_after_every_push=True)
    with TabletopEnv(scene, seed=0) as env:
        runner = EpisodeRunner(env, make_policy("random", config), config=config)
        result = runner.run()
    pushes = [i for i in result.interactions if i.kind == "push" and i.outcome == "done"]
    grasps = [i for i in result.interactions if i.kind == "grasp" and i.outcome != "refused"]
    assert pushes and grasps, [(i.kind, i.hypothesis, i.outcome) for i in result.interactions]
    assert grasps[0].frame > pushes[0].frame and grasps[0].reason == "moved in the last push"
    assert not runner.memory.grasped  # the paper's experiment puts every object back


def test_an_episode_runs_without_any_ground_truth(monkeypatch):
    from gtsam_ip.sim import actuators, world

    def forbidden(*args, **kwargs):
        raise AssertionError("the loop read the simulator's ground truth")

    for name in ("object_pose", "object_poses", "objects", "object_box", "object_distance"):
        monkeypatch.setattr(world.World, name, forbidden)
    for name in ("obstacles", "support"):
        monkeypatch.setattr(actuators.FetchArm, name, forbidden)
    # The lone box is pushed until its map counts as singulated, then grasped and taken
    # away: the grasp's path too runs without ground truth (and without a score).
    config = InteractionConfig(max_pushes=4, grasp_picture_candidates=1)
    with TabletopEnv(lone_box_scene(), seed=0, record_truth=False) as env:
        runner = EpisodeRunner(env, make_policy("singulate"), config=config)
        assert runner.policy.config is config  # the policy decides by the runner's rules
        result = runner.run()
    assert result.pushes >= 1 and result.grasps_attempted >= 1
    assert result.end_reason == END_CLEARED
    assert all(f.ground_truth is None for f in result.frames)
    assert result.objects == [] and result.grasps_succeeded == 0
    # The maps it took away, as the robot knows them (no scorer's verdict needed).
    grasped = sorted(
        i.map for i in result.interactions if i.kind == "grasp" and i.outcome == "done"
    )
    assert grasped and result.summary()["grasped_maps"] == grasped
    # Each grasp's picture shows the executed candidate, whatever its rank.
    for g in result.grasps:
        assert len(g.candidates) == max(1, 0 if g.chosen is None else g.chosen + 1)


def test_an_episode_that_sees_no_object_does_not_claim_it_cleared_the_table(monkeypatch):
    from gtsam_ip.interaction import episode

    real = episode.estimate_scene

    def nothing_seen(*args, **kwargs):
        return dataclasses.replace(real(*args, **kwargs), hypotheses=[])

    monkeypatch.setattr(episode, "estimate_scene", nothing_seen)
    with TabletopEnv(lone_box_scene(), seed=0) as env:
        result = EpisodeRunner(env, make_policy("singulate")).run()
    assert result.end_reason == END_NO_HYPOTHESIS and not result.interactions


def test_a_scene_without_the_fetch_or_with_a_moving_camera_is_refused():
    scene = load_scene(SCENES_DIR / "two_objects.yaml")
    with pytest.raises(SceneError, match="no 'robot:' key"):
        closed_loop_scene(dataclasses.replace(scene, robot=None))
    moving = load_scene(SCENES_DIR / "moving_camera.yaml")
    with pytest.raises(SceneError, match="camera trajectory"):
        closed_loop_scene(dataclasses.replace(scene, camera_trajectory=moving.camera_trajectory))
    ready = closed_loop_scene(scene)
    assert ready.pusher == "arm" and ready.pushes == ()


def _cluster_four(divide: bool):
    base = PipelineConfig()
    pipeline = dataclasses.replace(
        base, management=dataclasses.replace(base.management, divide_shared_segments=divide)
    )
    # The push sequence the docstring below describes: one proposal at a time (pushed
    # whole, the cluster's first pushes go elsewhere), and the box maps pushed while the
    # guard holds their segment back (left out, the next pushes go elsewhere too).
    config = InteractionConfig(max_pushes=6, push_whole=False, unsegmented_maps_act=True)
    with TabletopEnv(load_scene(SCENES_DIR / "cluster_four.yaml"), seed=0) as env:
        runner = EpisodeRunner(
            env, make_policy("singulate", config), pipeline_config=pipeline, config=config
        )
        return runner.run().run.events


def test_touching_object_maps_divide_their_segment_and_split_off_what_they_left_behind():
    """cluster_four seed 0: the first push splits the cluster's map; by the third, two maps
    register one segment (their objects touch). Divided between the maps, the segment lets
    one of them split off what it left behind on that frame, and another split follows;
    without the division the contamination guard holds the maps back on that frame, the
    split comes a frame later and one split fewer happens in the six pushes."""
    events = _cluster_four(divide=True)
    splits = [(e["frame"], e["map"]) for e in events if e["event"] == "split"]
    assert splits[0] == (1, "m0") and len(splits) >= 3, splits
    divided = {e["frame"] for e in events if e["event"] == "segment_divided"}
    assert divided and {f for f, _ in splits} & divided, (splits, divided)
    held = _cluster_four(divide=False)
    held_splits = [(e["frame"], e["map"]) for e in held if e["event"] == "split"]
    assert held_splits[0] == (1, "m0") and len(held_splits) < len(splits), held_splits
    assert not any(e["event"] == "segment_divided" for e in held)
    skipped = {e["frame"] for e in held if e["event"] == "contamination_skip"}
    assert divided <= skipped and not {f for f, _ in held_splits} & divided, skipped


def test_a_map_holding_no_segment_of_the_frame_is_not_a_hypothesis():
    # After one push of two_objects both boxes have maps, each holding its segment. Were a
    # map's segment held by no map (a self-similar texture registered a tile off, two maps
    # of one object held back by the contamination guard), its pose is not its object's:
    # it is left out like a lost map, and its object's segment is a cluster of its own.
    scene = load_scene(SCENES_DIR / "two_objects.yaml")
    config = InteractionConfig(max_pushes=1)
    with TabletopEnv(scene, seed=1) as env:
        runner = EpisodeRunner(env, make_policy("singulate", config), config=config, seed=1)
        runner.run()
        T_base_cam = runner.frames[-1].T_base_cam  # noqa: N806
        before = estimate_scene(runner.pipeline, T_base_cam, config)
        maps = {h.id: h for h in before.hypotheses if h.kind == "map"}
        assert len(maps) == 2 and all(h.segments and h.tracked for h in maps.values())
        gone, kept = sorted(maps)
        (segment,) = maps[gone].segments
        snap = runner.pipeline.last_segments
        runner.pipeline._last_segments = dataclasses.replace(
            snap,
            registered_to={s: [k for k in ks if k != gone] for s, ks in snap.registered_to.items()},
        )
        after = estimate_scene(runner.pipeline, T_base_cam, config)
        ids = {h.id for h in after.hypotheses}
        assert gone not in ids and kept in ids and gone in after.lost_maps
        clusters = [h for h in after.hypotheses if h.kind == "cluster"]
        assert [h.segments for h in clusters] == [(segment,)]
        acting = dataclasses.replace(config, unsegmented_maps_act=True)
        assert gone in {
            h.id for h in estimate_scene(runner.pipeline, T_base_cam, acting).hypotheses
        }


def test_model_points_the_frame_sees_through_are_carved_from_a_hypothesis(monkeypatch):
    # A ghost in a map's model: points 10 cm above the table, beside the map's object,
    # where the frame sees the table (as a model keeps where one of its objects stood
    # before it moved off). The hypothesis leaves them out; its own points stay.
    scene = load_scene(SCENES_DIR / "two_objects.yaml")
    config = InteractionConfig(max_pushes=1)
    with TabletopEnv(scene, seed=1) as env:
        runner = EpisodeRunner(env, make_policy("singulate", config), config=config, seed=1)
        runner.run()
        T_base_cam = runner.frames[-1].T_base_cam  # noqa: N806
        before = {h.id: h for h in estimate_scene(runner.pipeline, T_base_cam, config).hypotheses}
        track = next(t for t in runner.pipeline.maps.active() if t.id in before)
        h = before[track.id]
        T_map_base = np.linalg.inv(h.T_base_map)  # noqa: N806
        # The support's height under the map's points, and a patch of the table 20 cm
        # beside them (away from the other box), 10 cm above it.
        top = np.percentile(h.points_base[:, 2], 1)
        xy = h.points_base[:, :2].mean(axis=0)
        xy = xy + [0.0, 0.2 * np.sign(xy[1])]
        g = np.stack(np.meshgrid(np.linspace(-0.02, 0.02, 9), np.linspace(-0.02, 0.02, 9)), -1)
        ghost_base = np.column_stack([g.reshape(-1, 2) + xy, np.full(81, top + 0.10)])
        ghost_map = (T_map_base[:3, :3] @ ghost_base.T).T + T_map_base[:3, 3]
        real = track.map.model_points

        def with_ghost():
            points, colours = real()
            return np.vstack([points, ghost_map]), np.vstack([colours, colours[:81]])

        monkeypatch.setattr(track.map, "model_points", with_ghost)
        carved = estimate_scene(runner.pipeline, T_base_cam, config).by_id(h.id)
        kept = estimate_scene(
            runner.pipeline, T_base_cam, dataclasses.replace(config, carve_free_space=False)
        ).by_id(h.id)
    assert len(kept.points_base) == len(h.points_base) + 81
    # The map's own points all stay; of the ghost, all but those near the simulated depth's
    # dropouts on the table (a pixel without depth keeps a point).
    n = len(h.points_base)
    np.testing.assert_allclose(carved.points_base[:n], h.points_base)
    assert len(carved.points_base) - n <= 81 // 4


def test_a_pushed_map_is_registered_within_its_push_gate_on_the_next_frame_only():
    # three_objects seed 0: three pushes split the objects off the static map's clusters;
    # the fourth pushes the soup can's map. The frame after that push is registered with the
    # push's gate on that map, the others not. (The table's sides are not the base's axes
    # here: the push angle is the support's.)
    scene = load_scene(SCENES_DIR / "three_objects.yaml")
    config = InteractionConfig(max_pushes=4)
    gates: list[set[str]] = []
    along: dict[int, float] = {}  # frame -> how far the pushed map's model moved along it

    seen: list = []
    cosines: list[float] = []

    def on_frame(frame, report):
        gates.append(set(runner.pipeline.gates))
        if runner.pipeline.gates:
            # The gate's direction is the pushed object's true motion (ground truth: scoring
            # and tests only), seen from the camera.
            before, now = seen[-1].ground_truth, frame.ground_truth
            R_cam_world = now.T_world_cam[:3, :3].T  # noqa: N806
            motion = {
                name: R_cam_world @ (now.T_world_obj[name][:3, 3] - T[:3, 3])
                for name, T in before.T_world_obj.items()
            }
            pushed = max(motion.values(), key=np.linalg.norm)
            for g in runner.pipeline.gates.values():
                cosines.append(float(pushed @ g.direction_cam / np.linalg.norm(pushed)))
        seen.append(frame)
        for k, g in runner.pipeline.gates.items():
            T = runner.pipeline.maps[k].map.frame_pose(frame.index)  # noqa: N806
            assert T is not None, f"map {k} lost on frame {frame.index}, after its push"
            assert g.admits(T)
            c0 = g.T_map_cam_before[:3, :3].T @ (g.pivot_map - g.T_map_cam_before[:3, 3])
            c = T[:3, :3].T @ (g.pivot_map - T[:3, 3])
            along[frame.index] = float((c - c0) @ g.direction_cam)

    with TabletopEnv(scene, seed=0) as env:
        runner = EpisodeRunner(env, make_policy("singulate", config), config=config, seed=0)
        runner.on_frame = on_frame
        result = runner.run()
    pushes = [i for i in result.interactions if i.kind == "push" and i.outcome == "done"]
    for i in pushes:
        expected = {i.map} if i.hypothesis == i.map else set()  # a map's push, not a cluster's
        assert gates[i.frame + 1] == expected, (i.frame, i.hypothesis, gates)
    assert any(gates) and not gates[0]
    # The map registered where the push took its object: centimetres along the push.
    assert along and all(d > 0.02 for d in along.values()), along
    assert cosines and min(cosines) > 0.8, cosines


def _tiled_episode(scene: str, max_pushes: int, register_stationary: bool):
    """A singulate episode, seed 1, with ``stationary_segments_register`` as given."""
    base = PipelineConfig()
    pipeline = dataclasses.replace(
        base,
        management=dataclasses.replace(
            base.management, stationary_segments_register=register_stationary
        ),
    )
    config = InteractionConfig(max_pushes=max_pushes)
    with TabletopEnv(load_scene(SCENES_DIR / f"{scene}.yaml"), seed=1) as env:
        policy = make_policy("singulate", config)
        runner = EpisodeRunner(env, policy, pipeline_config=pipeline, config=config, seed=1)
        return runner.run()


def test_a_tiled_box_whose_keypoints_match_a_tile_off_keeps_its_segment():
    """revealed_object seed 1: the side box (a tiled texture) splits off on its first push;
    on later frames its keypoints match its map half at its pose and half a tile (2.4 cm)
    off, so the segment is matched, not registered, and the split's depth test rejects the
    tile's motion. Registered to the map whose pose explains its depth, the box is pushed
    as its map and grasped; without, its map holds no segment and the box is pushed as a
    cluster of the static map again."""
    result = _tiled_episode("revealed_object", 5, register_stationary=True)
    promoted = {e["map"] for e in result.run.events if e["event"] == "stationary_registered"}
    side = [i for i in result.interactions if i.object == "side_box"]
    grasped = [i for i in side if i.kind == "grasp" and i.success]
    assert grasped and grasped[0].map in promoted
    assert any(i.kind == "push" and i.hypothesis == grasped[0].map for i in side)

    held = _tiled_episode("revealed_object", 5, register_stationary=False)
    assert not any(e["event"] == "stationary_registered" for e in held.run.events)
    side = [i for i in held.interactions if i.object == "side_box"]
    assert not any(i.kind == "grasp" and i.success for i in side)
    pushed = [i.hypothesis for i in side if i.kind == "push"]
    # Split off by its first push, then pushed as a cluster of the static map.
    assert len(pushed) >= 2 and all(":" in h for h in pushed[1:])


def test_a_tiled_box_whose_keypoints_find_no_motion_of_their_own_keeps_its_segment():
    """arm_head_pan seed 1: the tiled box's map, made when its push moved it, matches the
    box's segment on later frames but registers neither it nor a motion of its own for it
    (the split defers it). Its depth agrees with the map's latest frame at the map's pose,
    so the segment is the map's, and the box is pushed on as its map; without, as a cluster
    of the static map."""

    def tiled_box_pushes(register_stationary: bool) -> list[str]:
        result = _tiled_episode("arm_head_pan", 8, register_stationary)
        pushed = [
            i.hypothesis
            for i in result.interactions
            if i.kind == "push" and i.object == "tiled_box"
        ]
        first = next(k for k, h in enumerate(pushed) if ":" not in h)  # pushed as its map
        return pushed[first + 1 :]

    kept = tiled_box_pushes(True)
    assert kept and all(":" not in h for h in kept)
    held = tiled_box_pushes(False)
    assert held and all(":" in h for h in held)
