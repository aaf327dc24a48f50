"""Graph regression: re-run the pipeline on the committed sequence, compare with the fixture.

Tolerances (the issue's): the same keyframes and variable keys, factor counts per type,
poses within 1 mm and 0.05 degrees, landmarks within 2 mm. A failure here is a behaviour
change: run ``python tools/regen_fixtures.py`` to see it, ``--write`` to accept it.
"""

from pathlib import Path

import pytest

from gtsam_ip.fixtures import compare_fixture, load_manifest, run_fixture
from gtsam_ip.mapping.compare import Tolerances, compare_maps
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.mapping.persistence import load_map

FIXTURE = Path(__file__).parent / "fixtures" / "moving_camera"


@pytest.fixture(scope="module")
def rerun():
    return run_fixture(load_manifest(FIXTURE))


def test_pipeline_reproduces_the_fixture_graph(rerun):
    diffs = compare_fixture(FIXTURE, rerun)
    assert not diffs, "graph regression (see tools/regen_fixtures.py):\n" + "\n".join(diffs)


def test_the_comparison_sees_a_moved_pose_and_a_changed_graph(rerun):
    import gtsam

    saved = load_map(FIXTURE / "maps" / "m0")
    assert compare_maps(saved, saved) == []
    m = rerun[0]
    assert compare_maps(saved, m) == []
    # A keyframe pose moved by 3 mm fails the 1 mm pose tolerance.
    state = m.export_state()
    key = gtsam.symbol("x", 1)
    values = gtsam.Values(state.values)
    values.update(key, values.atPose3(key).compose(gtsam.Pose3(gtsam.Rot3(), [0.003, 0, 0])))
    state.values = values
    moved = ObjectMap.from_state(state)
    diffs = compare_maps(saved, moved)
    assert any("keyframe poses differ" in d for d in diffs), diffs
    loose = Tolerances(pose_translation_m=0.01, landmark_m=0.01)
    assert not any("keyframe poses" in d for d in compare_maps(saved, moved, loose))
    # A graph with one keyframe fewer differs in keyframes, keys and factor counts.
    shorter = run_fixture({**load_manifest(FIXTURE), "max_frames": 20})[0]
    diffs = compare_maps(saved, shorter)
    assert any(d.startswith("keyframes at frames") for d in diffs)
    assert any(d.startswith("factor counts") for d in diffs)
    assert any(d.startswith("missing variables x") for d in diffs)


MULTI = Path(__file__).parent / "fixtures" / "three_objects"


@pytest.fixture(scope="module")
def rerun_multi():
    return run_fixture(load_manifest(MULTI))


def test_the_multi_map_fixture_is_reproduced(rerun_multi):
    assert [m.id for m in rerun_multi] == ["m0", "m1", "m2", "m3", "m4"]
    diffs = compare_fixture(MULTI, rerun_multi)
    assert not diffs, "graph regression (see tools/regen_fixtures.py):\n" + "\n".join(diffs)
    for m in rerun_multi:
        m.validate()


def test_the_comparison_sees_a_factor_joining_other_keys(rerun_multi):
    saved = load_map(MULTI / "maps" / "m2")
    m = next(mm for mm in rerun_multi if mm.id == "m2")
    assert compare_maps(saved, m) == []
    state = m.export_state()
    i = next(k for k, r in enumerate(state.factors) if r.kind == "point")
    j = next(
        r.landmark
        for r in state.factors
        if r.kind == "point" and r.landmark != state.factors[i].landmark
    )
    state.factors[i].landmark = j  # the same counts, one factor on another landmark
    diffs = compare_maps(saved, ObjectMap.from_state(state))
    assert any(d.startswith("factors join other keys") for d in diffs), diffs
