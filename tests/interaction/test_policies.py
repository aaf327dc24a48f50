"""The singulate policy's order on constructed scene estimates: a cluster of the static map
(never moved) comes before a fresh map pushed again for its keyframes; a hypothesis of
several proposals is pushed whole too (the proposals may be one object's parts), first only
when each proposal pushed alone is blocked by the others; a map that moved as one body has
no several-objects urgency left; a map whose grasps are used up comes last, and one whose
pushes moved nothing falls back."""

from __future__ import annotations

import numpy as np

from gtsam_ip.interaction.config import InteractionConfig
from gtsam_ip.interaction.perception import CLUSTER, MAP, Hypothesis, SceneEstimate
from gtsam_ip.interaction.policies import (
    MapMemory,
    Memory,
    _footprint,
    _free_distance,
    make_policy,
)
from gtsam_ip.robot.push import SupportRect

TABLE_Z = 0.75


def support() -> SupportRect:
    T_base_top = np.eye(4)  # noqa: N806
    T_base_top[:3, 3] = [0.85, 0.0, TABLE_Z]
    return SupportRect(T_base_top, (0.6, 1.0))


def block(centre_xy, size=(0.06, 0.06, 0.1), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([centre_xy[0] - size[0] / 2, centre_xy[1] - size[1] / 2, TABLE_Z])
    return lo + rng.uniform(0.0, 1.0, (400, 3)) * np.asarray(size)


def estimate(*hypotheses: Hypothesis) -> SceneEstimate:
    return SceneEstimate(0, np.eye(4), support(), list(hypotheses), static_map="m0")


def test_a_cluster_that_never_moved_comes_before_a_fresh_map():
    fresh = Hypothesis("m2", "m2", MAP, block((0.8, 0.25)), (1,), keyframes=2)
    unmoved = Hypothesis("m0:s3", "m0", CLUSTER, block((0.8, -0.25), seed=1), (3,))
    memory = Memory(maps={"m2": MapMemory(1, 2, keyframes_seen=2)})
    d = make_policy("singulate").decide(estimate(fresh, unmoved), memory, np.random.default_rng(0))
    assert d.pushes[0].hypothesis == "m0:s3"
    # With the fresh map's weight for the cluster (the order before), the map came first.
    even = make_policy("singulate", InteractionConfig(unmoved_weight=0.5))
    d = even.decide(estimate(fresh, unmoved), memory, np.random.default_rng(0))
    assert d.pushes[0].hypothesis == "m2"


def test_several_proposals_are_pushed_whole_too_and_first_only_when_each_alone_is_blocked():
    # A duck: its head a proposal of its own (a step in height) over its body; each pushed
    # alone runs into the other in every direction, the whole has free space.
    body = block((0.8, 0.0), (0.08, 0.08, 0.05), seed=1)
    head = block((0.8, 0.0), (0.03, 0.03, 0.09), seed=2)
    duck = Hypothesis("m0:s3", "m0", CLUSTER, np.vstack([body, head]), (3,), parts=(body, head))
    d = make_policy("singulate").decide(estimate(duck), Memory(), np.random.default_rng(0))
    own = [p for p in d.pushes if p.start_base is not None]
    assert {p.part for p in own} == {None, 0, 1}
    assert own[0].part is None and "whole" in own[0].reason
    # Two boxes side by side: one pushed alone, away from the other, comes first.
    a, b = block((0.8, -0.035), seed=3), block((0.8, 0.035), seed=4)
    pair = Hypothesis("m0:s4", "m0", CLUSTER, np.vstack([a, b]), (4,), parts=(a, b))
    d = make_policy("singulate").decide(estimate(pair), Memory(), np.random.default_rng(0))
    own = [p for p in d.pushes if p.start_base is not None]
    assert None in {p.part for p in own} and own[0].part is not None


def test_a_map_that_moved_as_one_body_has_no_several_objects_urgency():
    policy = make_policy("singulate")
    parts = (block((0.8, 0.0), seed=1), block((0.8, 0.06), seed=2))
    # Two keyframes: not singulated yet (grasp_min_keyframes 3).
    duck = Hypothesis("m2", "m2", MAP, np.vstack(parts), (1,), keyframes=2, parts=parts)
    moved = Memory(maps={"m2": MapMemory(1, 1, keyframes_seen=2)})  # a keyframe since
    fresh = Memory(maps={"m2": MapMemory(1, 2, keyframes_seen=2)})
    s = estimate(duck)
    cfg = policy.config
    assert policy._several_objects(duck, s, moved) == 0.0
    assert policy._several_objects(duck, s, fresh) == (
        cfg.several_objects_weight + cfg.unconfirmed_weight
    )


def test_a_map_whose_grasps_are_used_up_is_pushed_last():
    policy = make_policy("singulate")
    done = Hypothesis("m2", "m2", MAP, block((0.8, 0.25)), (1,), keyframes=2)
    other = Hypothesis("m3", "m3", MAP, block((0.8, -0.25), seed=1), (2,), keyframes=2)
    memory = Memory(
        maps={
            "m2": MapMemory(1, 1, keyframes_seen=2, grasps_failed=2),
            "m3": MapMemory(1, 1, keyframes_seen=2),
        }
    )
    s = estimate(done, other)
    assert policy._several_objects(done, s, memory) == policy._several_objects(other, s, memory) - 3
    d = policy.decide(s, memory, np.random.default_rng(0))
    assert d.pushes[0].hypothesis == "m3"


def test_a_map_whose_pushes_moved_nothing_falls_back():
    policy = make_policy("singulate")
    stuck = Hypothesis("m2", "m2", MAP, block((0.8, 0.25), seed=1), (1,), keyframes=2)
    other = Hypothesis("m3", "m3", MAP, block((0.8, -0.25), seed=1), (2,), keyframes=2)
    # m2 has not moved as one body yet (unconfirmed), m3 has: m2 first.
    maps = {"m2": MapMemory(1, 2, keyframes_seen=2), "m3": MapMemory(1, 1, keyframes_seen=2)}
    s = estimate(stuck, other)
    first = policy.decide(s, Memory(maps=maps), np.random.default_rng(0)).pushes[0]
    assert first.hypothesis == "m2"
    # Two pushes of m2, from two sides, moved nothing: m3 first.
    memory = Memory(maps=maps)
    for start, angle in (([0.7, 0.25, TABLE_Z], 0.0), ([0.8, 0.4, TABLE_Z], -1.57)):
        memory.ineffective.append(("m2", np.array(start), angle))
    assert memory.ineffective_pushes(stuck) == 2 and memory.ineffective_pushes(other) == 0
    fresh = policy._several_objects(stuck, s, Memory(maps=maps))
    weight = policy.config.ineffective_push_weight
    assert policy._several_objects(stuck, s, memory) == fresh - 2 * weight
    assert policy.decide(s, memory, np.random.default_rng(0)).pushes[0].hypothesis == "m3"


def test_a_neighbour_touching_the_back_of_a_part_is_left_behind_not_in_its_path():
    # A box turned 45 degrees, its corner 12 mm into the face of a long box beside it (models
    # are not exact): pushed away from it, the part has the table ahead; pushed into it, none.
    cfg = InteractionConfig()
    rect = support()
    rng = np.random.default_rng(0)
    long_box = block((0.8, 0.0), (0.14, 0.07, 0.18), seed=5)
    u = rng.uniform(-0.04, 0.04, (400, 2))
    turn = np.array([[1, -1], [1, 1]]) / np.sqrt(2)
    half_diagonal = 0.04 * np.sqrt(2)
    turned = (u @ turn.T) + [0.8, 0.035 + half_diagonal - 0.012]
    turned = np.column_stack([turned, np.full(len(turned), TABLE_Z + 0.05)])

    def plane(points):
        return _footprint(rect.to_plane(points), cfg.footprint_cell_m)

    part, others = plane(turned), plane(long_box)
    away, into = np.array([0.0, 1.0]), np.array([0.0, -1.0])
    edge = _free_distance(part, np.zeros((0, 2)), away, rect, cfg)
    assert edge > 0.2
    assert _free_distance(part, others, away, rect, cfg) == edge
    assert _free_distance(part, others, into, rect, cfg) == 0.0
