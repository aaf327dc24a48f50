"""The benchmark's discovery figures (interaction/bench.py): when each object was discovered,
the pushes two policies need for the same discovery, the discovery curve."""

from __future__ import annotations

import json

import numpy as np

from gtsam_ip.interaction.bench import (
    comparisons,
    discovery_curve,
    discovery_pushes,
    first_frame_share,
    format_comparison,
    same_discovery,
)


def _episode(folder, events, interactions):
    folder.mkdir(parents=True)
    (folder / "events.jsonl").write_text("".join(json.dumps(e) + "\n" for e in events))
    (folder / "interactions.jsonl").write_text("".join(json.dumps(d) + "\n" for d in interactions))


def test_an_object_counts_the_pushes_made_before_its_map_began(tmp_path):
    """Pushes at frames 0, 1 (refused: nothing moved), 1, 2 and a grasp at 3; map m2 began
    at frame 2 (after two pushes), m5 at frame 4 (after three), m1 is not a discovery."""
    events = [
        {"frame": 0, "event": "map_created", "map": "m0"},
        {"frame": 2, "event": "map_created", "map": "m1"},
        {"frame": 2, "event": "map_created", "map": "m2"},
        {"frame": 4, "event": "map_created", "map": "m5"},
    ]
    interactions = [
        {"kind": "push", "frame": 0, "outcome": "done"},
        {"kind": "push", "frame": 1, "outcome": "refused"},
        {"kind": "push", "frame": 1, "outcome": "done"},
        {"kind": "push", "frame": 2, "outcome": "done"},
        {"kind": "grasp", "frame": 3, "outcome": "done"},
    ]
    _episode(tmp_path / "e", events, interactions)
    objects = [
        {"map_id": "m5", "discovered": True},
        {"map_id": "m1", "discovered": False},
        {"map_id": "m2", "discovered": True},
        {"map_id": None, "discovered": False},
    ]
    assert discovery_pushes(tmp_path / "e", objects) == [2, 3]


def _row(scene, seed, policy, pushes, objects=3):
    return {
        "scene": scene,
        "seed": seed,
        "policy": policy,
        "objects": objects,
        "discovered": len(pushes),
        "discovery_pushes": pushes,
    }


def test_the_same_discovery_compares_pushes_up_to_the_fewer_objects_either_found():
    rows = [
        _row("a", 0, "ours", [1, 2, 4]),
        _row("a", 0, "random", [3, 7]),  # k = 2: ours 2 pushes, random 7
        _row("a", 1, "ours", [2]),
        _row("a", 1, "random", [1, 5, 6]),  # k = 1: ours 2, random 1
        _row("b", 0, "ours", []),
        _row("b", 0, "random", [2]),  # k = 0: not compared
        _row("b", 1, "ours", [1]),  # random did not run this one
        {"scene": "a", "seed": 2, "policy": "ours", "error": "boom"},
        _row("a", 2, "random", [1]),
    ]
    c = same_discovery(rows, "ours", "random")
    assert c == {
        "policies": ["ours", "random"],
        "episodes": 2,
        "objects": 3,
        "pushes": {"ours": 4, "random": 8},
    }
    assert comparisons(rows, ["none", "random", "ours"]) == [c]
    assert comparisons(rows, ["none", "ours"]) == []
    assert "ours 4 pushes, random 8" in format_comparison(c)


def test_the_discovery_curve_is_the_share_found_by_pushes_per_object():
    rows = [_row("a", 0, "ours", [0, 3], objects=2), _row("a", 1, "ours", [4], objects=2)]
    x, share = discovery_curve(rows + [_row("a", 0, "other", [0, 0])], "ours", step=0.5, stop=2)
    np.testing.assert_allclose(x, [0, 0.5, 1, 1.5, 2])
    # Per object of the scene: ours found one at 0, one at 1.5, one at 2 (of four objects).
    np.testing.assert_allclose(share, [0.25, 0.25, 0.25, 0.5, 0.75])


def test_the_first_frame_baseline_is_counted_once_per_scene_and_seed():
    rows = [
        {**_row("a", 0, "none", []), "baseline_discovered": 1},
        {**_row("a", 0, "ours", [1]), "baseline_discovered": 1},
        {**_row("b", 0, "none", [], objects=2), "baseline_discovered": 2},
        {**_row("b", 0, "ours", [], objects=2), "baseline_discovered": 2},
    ]
    assert first_frame_share(rows) == 3 / 5
    assert first_frame_share([]) is None
