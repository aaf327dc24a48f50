"""Algorithm 1 (classification), eq. 5 (the contamination guard) and III-F (novel segments)
on constructed inputs: every outcome and condition."""

from __future__ import annotations

import numpy as np
import pytest

from gtsam_ip.management.classify import (
    MATCHED,
    REGISTERED,
    UNMATCHED,
    SegmentClasses,
    classify_frame,
    classify_segment,
)
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.management.contamination import (
    find_contamination,
    maps_at_risk,
    resolve_by_coverage,
)
from gtsam_ip.management.evidence import MapEvidence, SegmentEvidence
from gtsam_ip.management.novel import assign_novel, novel_segments
from gtsam_ip.registration.types import RegistrationResult, SegmentCounts

try:
    from .synthetic import Tabletop
except ImportError:  # pragma: no cover - rootdir-relative imports
    from synthetic import Tabletop

CFG = ManagementConfig()
PAPER = ManagementConfig(registered_denominator="segment")


@pytest.mark.parametrize(
    "counts, plane, config, expected",
    [
        # 40 of 50 matched points are inliers: 0.8 > 0.7 over |S ∩ J|.
        (SegmentCounts(100, 40, 50), False, CFG, REGISTERED),
        # ... but only 0.4 over the paper's |S|: not registered; 50 matches > 10: matched.
        (SegmentCounts(100, 40, 50), False, PAPER, MATCHED),
        (SegmentCounts(100, 80, 85), False, PAPER, REGISTERED),
        # A ratio of 1 from two inliers is not enough (min_registered_inliers = 5).
        (SegmentCounts(30, 2, 2), False, CFG, UNMATCHED),
        (SegmentCounts(30, 5, 5), False, CFG, REGISTERED),
        # Matched but not following: the paper's alpha_m = 10 is strict (> 10).
        (SegmentCounts(100, 2, 11), False, CFG, MATCHED),
        (SegmentCounts(100, 2, 10), False, CFG, UNMATCHED),
        (SegmentCounts(100, 0, 0), False, CFG, UNMATCHED),
        # The ratio must exceed delta_r, not equal it.
        (SegmentCounts(100, 7, 10), False, CFG, UNMATCHED),
        # A plane segment: its plane is an inlier and its matched points agree.
        (SegmentCounts(50, 30, 32, plane_inlier=True), True, CFG, REGISTERED),
        (SegmentCounts(0, 0, 0, plane_inlier=True), True, CFG, REGISTERED),
        # The plane is an inlier (an in-plane motion keeps it one) but its points moved.
        (SegmentCounts(50, 1, 40, plane_inlier=True), True, CFG, MATCHED),
        # Its points decide when they can: a plane missed by its landmark's gates but whose
        # texture follows is registered; three inliers alone are too few without the plane.
        (SegmentCounts(50, 30, 32, plane_inlier=False), True, CFG, REGISTERED),
        (SegmentCounts(50, 3, 3, plane_inlier=False), True, CFG, UNMATCHED),
        (SegmentCounts(50, 3, 3, plane_inlier=True), True, CFG, REGISTERED),
        (SegmentCounts(0, 0, 0, plane_inlier=False), True, CFG, UNMATCHED),
    ],
)
def test_each_classification_outcome(counts, plane, config, expected):
    assert classify_segment(counts, plane, config) == expected


def test_a_frame_is_partitioned_and_a_failed_map_registers_nothing():
    scene = Tabletop(seed=3)
    scene.add_box("a", (-0.12, 0.9))
    scene.add_box("b", (0.12, 0.9))
    meas = scene.measure(0)
    per_segment = {
        0: SegmentCounts(150, 140, 145, plane_inlier=True),
        1: SegmentCounts(90, 85, 88),
        2: SegmentCounts(90, 0, 60),
    }
    ok = RegistrationResult(True, None, np.eye(4), per_segment=per_segment)
    c = classify_frame(meas, "m0", ok, CFG)
    assert (c.registered, c.matched, c.unmatched) == ({0, 1}, {2}, set())
    active = {s.id for s in meas.segments if not s.ignored}
    assert c.registered | c.matched | c.unmatched == active
    assert c.of(2) == MATCHED and c.of(99) is None
    failed = RegistrationResult.failure("no consensus")
    failed.per_segment = per_segment
    c = classify_frame(meas, "m0", failed, CFG)
    assert c.registered == set() and c.matched == {0, 1, 2}


def classes(map_id, registered=(), matched=(), unmatched=()):
    return SegmentClasses(map_id, set(registered), set(matched), set(unmatched))


@pytest.mark.parametrize(
    "a, b, condition, shared",
    [
        (classes("m1", registered=[3]), classes("m2", registered=[3]), "a", (3,)),
        (classes("m1", matched=[4]), classes("m2", matched=[4]), "b", (4,)),
        (classes("m1", registered=[5]), classes("m2", matched=[5]), "c", (5,)),
        (classes("m1", matched=[5]), classes("m2", registered=[5]), "c", (5,)),
    ],
)
def test_each_contamination_condition(a, b, condition, shared):
    (c,) = find_contamination([a, b, classes("m3", registered=[1], unmatched=[3, 4, 5])])
    assert c.maps == ("m1", "m2") and c.condition == condition and c.segments == shared
    assert maps_at_risk([c]) == {"m1", "m2"}


def test_maps_sharing_nothing_or_only_unmatched_segments_are_safe():
    a = classes("m1", registered=[1], matched=[2], unmatched=[3, 4])
    b = classes("m2", registered=[3], matched=[4], unmatched=[1, 2])
    assert find_contamination([a, b]) == []
    assert maps_at_risk([]) == set()


def test_a_pair_can_be_at_risk_under_several_conditions():
    a = classes("m1", registered=[1], matched=[2])
    b = classes("m2", registered=[1], matched=[2, 5])
    found = {c.condition: c.segments for c in find_contamination([a, b])}
    assert found == {"a": (1,), "b": (2,)}


def test_a_novel_segment_goes_to_the_map_whose_registered_segments_are_nearest():
    scene = Tabletop(seed=4, table_points=60)
    scene.add_box("a", (-0.2, 0.9))
    scene.add_box("b", (0.2, 0.9))
    scene.add_box("c", (0.2, 1.05))  # behind b: nearer to b than to a
    meas = scene.measure(0)
    cls = [
        classes("m1", registered=[1], unmatched=[0, 2, 3]),
        classes("m2", registered=[2], unmatched=[0, 1, 3]),
    ]
    assert novel_segments(meas, cls) == [0, 3]
    (table, box_c) = assign_novel(meas, [0, 3], {"m1": [1], "m2": [2]})
    assert box_c.segment == 3 and box_c.target == "m2"
    assert 0.02 < box_c.distance_m < 0.15
    assert table.target in ("m1", "m2")
    # Without candidates a novel segment stays unassigned.
    (lone,) = assign_novel(meas, [3], {})
    assert lone.target is None and lone.distance_m == np.inf


def test_a_contested_segment_goes_to_the_map_that_saw_it_and_an_ignored_one_to_no_class():
    # Segment 1 carries keypoints, segment 2 too few (registered by depth alone): both are
    # claimed by the static map m0 and by the object map m1, whose latest frame saw them.
    static = SegmentClasses("m0", registered={1, 2}, dense={2})
    obj = SegmentClasses("m1", registered={1, 2}, dense={2})
    little, most = SegmentEvidence(100, 10, 0, 0), SegmentEvidence(100, 95, 0, 0)
    evidence = {
        "m0": MapEvidence("m0", 0, 0.9, 1000, {1: little, 2: little}),
        "m1": MapEvidence("m1", 0, 0.9, 1000, {1: most, 2: most}),
    }
    given_up = resolve_by_coverage([static, obj], evidence, CFG)
    assert [(g["segment"], g["kept_by"], g["given_up_by"]) for g in given_up] == [
        (1, ["m1"], ["m0"]),
        (2, ["m1"], ["m0"]),
    ]
    assert obj.registered == {1, 2} and obj.dense == {2}
    assert static.registered == set() and static.dense == set()
    assert static.of(1) == UNMATCHED  # a keypoint segment given up: unmatched
    assert static.of(2) is None and static.unmatched == {1}  # an ignored one: no class
    assert find_contamination([static, obj]) == []


def test_two_object_maps_of_one_object_leave_its_segment_to_the_senior():
    # m4 and m5 both hold segment 2 by keypoints and both saw its surface where it is now
    # (m4 lost its object for a frame, and the object started m5), and their models stand
    # in one place: two maps of one object. The guard alone would hold both back on every
    # frame; the senior (more keyframes) keeps the segment, the other holds it as
    # unmatched. The static map never takes part.
    def claims():
        return [
            SegmentClasses("m3", registered={0}, matched={2}),
            SegmentClasses("m4", registered={2}),
            SegmentClasses("m5", registered={2}),
        ]

    seen = SegmentEvidence(100, 88, 0, 0)
    evidence = {
        "m3": MapEvidence("m3", 0, 0.9, 1000, {2: SegmentEvidence(100, 12, 80, 0)}),
        "m4": MapEvidence("m4", 0, 0.9, 1000, {2: seen}),
        "m5": MapEvidence("m5", 0, 0.9, 1000, {2: SegmentEvidence(100, 87, 0, 0)}),
    }
    seniority = {"m4": (-2, 2, "m4"), "m5": (-1, 5, "m5")}
    static, m4, m5 = claims()
    together = lambda a, b: True  # noqa: E731
    given_up = resolve_by_coverage([static, m4, m5], evidence, CFG, seniority, together)
    assert [(g["segment"], g["kept_by"], g["given_up_by"]) for g in given_up] == [
        (2, ["m4"], ["m3", "m5"])
    ]
    assert m4.registered == {2} and m5.unmatched == {2} and m5.registered == set()
    assert find_contamination([static, m4, m5]) == []
    # Models apart (two touching objects at rest in one segment: each map's latest frame
    # agrees with all of it), no seniority, or the rule off: both keep it, the guard holds
    # both.
    off = ManagementConfig(duplicate_claims_to_senior=False)
    for cfg, rank, same in (
        (CFG, seniority, lambda a, b: False),
        (CFG, None, together),
        (off, seniority, together),
    ):
        static, m4, m5 = claims()
        resolve_by_coverage([static, m4, m5], evidence, cfg, rank, same)
        assert maps_at_risk(find_contamination([static, m4, m5])) == {"m4", "m5"}
    # One that saw the surface where it is now on under duplicate_min_agreement (0.8) of
    # the segment is no duplicate (the coverage rule alone, which keeps both here).
    static, m4, m5 = claims()
    apart = dict(evidence, m5=MapEvidence("m5", 0, 0.9, 1000, {2: SegmentEvidence(100, 60, 0, 0)}))
    resolve_by_coverage([static, m4, m5], apart, CFG, seniority, together)
    assert 2 in m4.registered and 2 in m5.registered
