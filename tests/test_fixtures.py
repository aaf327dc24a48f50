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
