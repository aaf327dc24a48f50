"""The episode's memory on constructed scene estimates: every executed push is noted, the
paper's (no hand start of the policy's) too; a push that moved nothing is remembered for the
map or static map it pushed, not for a cluster id that holds only for one frame; a map with
no segment in the frame is not grasped."""

from __future__ import annotations

import dataclasses

import numpy as np

from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.perception import CLUSTER, MAP, Hypothesis, SceneEstimate
from gtsam_ip.interaction.policies import Memory

CFG = InteractionConfig()


def cluster(segment: int, centre, static: str = "m0") -> Hypothesis:
    points = np.asarray(centre, dtype=float) + np.random.default_rng(segment).normal(
        0.0, 0.01, (50, 3)
    )
    return Hypothesis(f"{static}:s{segment}", static, CLUSTER, points, (segment,))


def a_map(map_id: str, centre, keyframes: int = 1, segments=(1,)) -> Hypothesis:
    points = np.asarray(centre, dtype=float) + np.random.default_rng(7).normal(0.0, 0.01, (50, 3))
    return Hypothesis(map_id, map_id, MAP, points, tuple(segments), keyframes=keyframes)


def scene(frame: int, *hypotheses: Hypothesis) -> SceneEstimate:
    return SceneEstimate(frame, np.eye(4), None, list(hypotheses), static_map="m0")


def test_a_push_splitting_a_map_off_makes_a_grasp_due_on_it():
    cfg = InteractionConfig(grasp_after_every_push=True)
    memory = Memory()
    pushed = cluster(2, [0.6, 0.0, 0.8])
    memory.see(scene(0, pushed), cfg)
    memory.pushed(pushed, np.array([0.5, 0.0, 0.8]), 0.0)
    split = a_map("m2", [0.68, 0.0, 0.8])
    memory.see(scene(1, split), cfg)
    assert memory.maps["m2"].grasp_due and memory.singulated(split, cfg)


def test_a_map_without_a_segment_in_the_frame_is_not_grasped():
    # A map that registered the frame by its keypoints while the frame's segment of its
    # object went to another hypothesis: not grasped (its model is not what the frame shows
    # there, and a grasp of it would be scored on no segment), by either rule.
    for cfg in (InteractionConfig(), InteractionConfig(grasp_after_every_push=True)):
        memory = Memory()
        memory.see(scene(0, a_map("m2", [0.6, 0.0, 0.8], keyframes=1)), cfg)
        memory.maps["m2"].grasp_due = True
        ready = a_map("m2", [0.6, 0.0, 0.8], keyframes=4)
        assert memory.singulated(ready, cfg)
        unseen = a_map("m2", [0.6, 0.0, 0.8], keyframes=4, segments=())
        assert not memory.singulated(unseen, cfg)


def test_a_push_that_moved_a_cluster_nothing_is_remembered_across_frames():
    memory = Memory()
    start, angle = np.array([0.5, 0.0, 0.8]), 0.3
    pushed = cluster(2, [0.6, 0.0, 0.8])
    memory.see(scene(0, pushed), CFG)
    memory.pushed(pushed, start, angle)
    # The next frame: the same object, now cluster 5, where it was.
    memory.see(scene(1, cluster(5, [0.6, 0.005, 0.8])), CFG)
    # Frames later it is cluster 7; a push like that one still looks as if it moved nothing.
    later = cluster(7, [0.6, 0.0, 0.8])
    assert memory.looks_ineffective(later, start + 0.01, angle + 0.1, CFG)
    assert not memory.looks_ineffective(later, start, angle + 1.5, CFG)  # another direction
    assert not memory.looks_ineffective(later, start + 0.2, angle, CFG)  # another start
    assert not memory.looks_ineffective(a_map("m3", [0.6, 0.0, 0.8]), start, angle, CFG)


def test_a_push_that_moved_its_target_is_not_remembered_as_ineffective():
    memory = Memory()
    start = np.array([0.5, 0.0, 0.8])
    pushed = a_map("m2", [0.6, 0.0, 0.8])
    memory.see(scene(0, pushed), CFG)
    memory.pushed(pushed, start, 0.0)
    memory.see(scene(1, a_map("m2", [0.68, 0.0, 0.8])), CFG)
    assert memory.ineffective == []
    assert not memory.looks_ineffective(pushed, start, 0.0, CFG)


def test_after_a_failed_grasp_the_map_waits_for_a_new_keyframe():
    memory = Memory()
    memory.see(scene(0, a_map("m2", [0.6, 0.0, 0.8], keyframes=1)), CFG)
    ready = a_map("m2", [0.6, 0.0, 0.8], keyframes=3)
    assert memory.singulated(ready, CFG)
    memory.maps["m2"].grasp_failed(3)  # what EpisodeRunner._grasp records
    assert not memory.singulated(ready, CFG)
    assert memory.singulated(a_map("m2", [0.6, 0.0, 0.8], keyframes=4), CFG)


def test_a_map_touching_another_hypothesis_is_not_grasped():
    memory = Memory()
    first = scene(0, a_map("m2", [0.6, 0.0, 0.8], keyframes=1))
    memory.see(first, CFG)
    ready = a_map("m2", [0.6, 0.0, 0.8], keyframes=3)
    other = cluster(3, [0.6, 0.09, 0.8])
    apart = scene(1, ready, other)
    assert [h.id for h in memory.ready_to_grasp(apart, CFG)] == ["m2"]
    touching = SceneEstimate(
        1, np.eye(4), None, [ready, other], touching=frozenset({frozenset({"m2", other.id})})
    )
    assert memory.ready_to_grasp(touching, CFG) == []
    paper = InteractionConfig(grasp_needs_clearance=False)
    assert [h.id for h in memory.ready_to_grasp(touching, paper)] == ["m2"]


def test_a_map_pushed_twice_without_a_new_keyframe_is_grasped_all_the_same():
    """A keypoint-poor object's map, tracked by depth, adds no keyframe however often it is
    pushed: after ``grasp_stalled_pushes`` pushes it counts as singulated; a new keyframe
    starts the count again, and so does a failed grasp. 0: the keyframe rule alone."""

    def pushed_then_seen(memory, h, frame, cfg):
        memory.pushed(h, np.array([0.5, 0.0, 0.8]), 0.0)
        memory.maps[h.id].pushes_since_keyframe += 1  # what EpisodeRunner._push records
        memory.see(scene(frame, h), cfg)

    poor = a_map("m2", [0.6, 0.0, 0.8], keyframes=1)
    for cfg, expected in ((CFG, True), (InteractionConfig(grasp_stalled_pushes=0), False)):
        memory = Memory()
        memory.see(scene(0, poor), cfg)
        pushed_then_seen(memory, poor, 1, cfg)
        assert not memory.singulated(poor, cfg)
        pushed_then_seen(memory, poor, 2, cfg)
        assert memory.singulated(poor, cfg) is expected
    memory = Memory()
    memory.see(scene(0, poor), CFG)
    pushed_then_seen(memory, poor, 1, CFG)
    pushed_then_seen(memory, a_map("m2", [0.6, 0.0, 0.8], keyframes=2), 2, CFG)
    assert memory.maps["m2"].pushes_since_keyframe == 0  # it gained a keyframe
    pushed_then_seen(memory, a_map("m2", [0.6, 0.0, 0.8], keyframes=2), 3, CFG)
    pushed_then_seen(memory, a_map("m2", [0.6, 0.0, 0.8], keyframes=2), 4, CFG)
    stalled = a_map("m2", [0.6, 0.0, 0.8], keyframes=2)
    assert memory.singulated(stalled, CFG)
    memory.maps["m2"].grasp_failed(2)
    assert not memory.singulated(stalled, CFG)


def test_a_pushed_objects_new_map_goes_on_counting_its_pushes_without_a_keyframe():
    """A keypoint-poor object's map is lost when the object moves, and its new place starts
    another map: that map, the nearest new one to where the pushed target was, inherits the
    pushes without a keyframe. A map made by a split (the target retired, not lost), or too
    far away, starts from 0."""

    def after_push(memory, target, frame, *new, lost=True):
        memory.pushed(target, np.array([0.5, 0.0, 0.8]), 0.0)
        memory.maps[target.id].pushes_since_keyframe += 1  # what EpisodeRunner records
        est = dataclasses.replace(
            scene(frame, *new),
            lost_maps=frozenset({target.id} if lost else ()),
            new_maps=frozenset(h.id for h in new),
        )
        memory.see(est, CFG)

    poor = a_map("m2", [0.6, 0.0, 0.8])
    memory = Memory()
    memory.see(scene(0, poor), CFG)
    after_push(memory, poor, 1, a_map("m3", [0.68, 0.0, 0.8]), a_map("m4", [0.6, 0.4, 0.8]))
    assert memory.maps["m3"].pushes_since_keyframe == 1
    assert memory.maps["m4"].pushes_since_keyframe == 0  # beyond reborn_radius_m
    after_push(memory, a_map("m3", [0.68, 0.0, 0.8]), 2, a_map("m5", [0.76, 0.0, 0.8]))
    assert memory.maps["m5"].pushes_since_keyframe == 2
    assert memory.singulated(a_map("m5", [0.76, 0.0, 0.8]), CFG)  # grasp_stalled_pushes

    memory = Memory()
    memory.see(scene(0, poor), CFG)
    after_push(memory, poor, 1, a_map("m3", [0.68, 0.0, 0.8]), lost=False)  # a split
    assert memory.maps["m3"].pushes_since_keyframe == 0


def test_a_cluster_pushed_without_a_split_counts_its_fruitless_pushes_where_it_went():
    memory = Memory()
    first = cluster(3, [0.7, 0.0, 0.8])
    memory.see(scene(0, first), CFG)
    memory.pushed(first, np.array([0.6, 0.0, 0.8]), 0.0)
    moved = cluster(5, [0.75, 0.0, 0.8])  # the same object, 5 cm on, a new segment id
    memory.see(scene(1, moved), CFG)
    assert memory.fruitless_pushes(moved, CFG) == 1
    assert memory.fruitless_pushes(cluster(6, [0.7, 0.3, 0.8]), CFG) == 0  # elsewhere
    memory.pushed(moved, np.array([0.65, 0.0, 0.8]), 0.0)
    again = cluster(2, [0.8, 0.0, 0.8])
    memory.see(scene(2, again), CFG)
    assert memory.fruitless_pushes(again, CFG) == 2
    # A push that splits a map off is not fruitless.
    memory.pushed(again, np.array([0.7, 0.0, 0.8]), 0.0)
    split = a_map("m4", [0.85, 0.0, 0.8])
    rest = cluster(4, [0.6, 0.2, 0.8])
    memory.see(dataclasses.replace(scene(3, split, rest), new_maps=frozenset({"m4"})), CFG)
    assert memory.fruitless_pushes(rest, CFG) == 0
