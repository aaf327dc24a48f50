"""Dividing a segment several maps register between them (management/divide.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gtsam_ip.frontend.measurements import FrameMeasurements, PointMeasurements, Segment
from gtsam_ip.management.divide import MOVED, STILL, divide_by_motion, divide_segment
from gtsam_ip.management.evidence import SampleFits
from gtsam_ip.pipeline import Pipeline, PipelineConfig
from gtsam_ip.sim.recorder import Recorder
from gtsam_ip.types import FETCH_HEAD_CAMERA, RGBDFrame

K = FETCH_HEAD_CAMERA


def _back_project(u, v, z):
    return np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=-1)


def _two_touching_boxes(seed=0):
    """Two box fronts side by side at 0.8 m and 0.85 m depth, touching at x = 0 (u = cx),
    which the depth segmentation shows as one segment (id 1); the models of the left and
    right box (their front faces, in the camera frame)."""
    rng = np.random.default_rng(seed)
    depth = np.zeros((K.height, K.width), np.float32)
    labels = np.full((K.height, K.width), -1, np.int32)
    v0, v1, ul, ur = 200, 300, 230, 400  # left box u in [230, 320), right box [320, 400)
    uc = int(K.cx)
    depth[v0:v1, ul:uc] = 0.80
    depth[v0:v1, uc:ur] = 0.85
    labels[v0:v1, ul:ur] = 1
    vv, uu = np.mgrid[v0:v1, ul:ur]
    pts = _back_project(uu, vv, depth[v0:v1, ul:ur]).reshape(-1, 3)
    left = pts[uu.ravel() < uc]
    right = pts[uu.ravel() >= uc]
    model_left = left[rng.choice(len(left), 300, replace=False)]
    model_right = right[rng.choice(len(right), 300, replace=False)]
    # Keypoints: 40 on each box.
    idx_l = rng.choice(len(left), 40, replace=False)
    idx_r = rng.choice(len(right), 40, replace=False)
    p_kp = np.concatenate([left[idx_l], right[idx_r]])
    uv = np.stack(
        [K.fx * p_kp[:, 0] / p_kp[:, 2] + K.cx, K.fy * p_kp[:, 1] / p_kp[:, 2] + K.cy], axis=1
    )
    points = PointMeasurements(
        p_cam=p_kp,
        uv=uv,
        descriptors=np.zeros((80, 128), np.float32),
        segment=np.full(80, 1, np.int32),
        colors=np.zeros((80, 3), np.uint8),
    )
    rgb = np.zeros((K.height, K.width, 3), np.uint8)
    frame = RGBDFrame(rgb=rgb, depth=depth, intrinsics=K, timestamp_ns=0, index=0)
    segment = Segment(1, "cluster", int((labels == 1).sum()), 80, pts.mean(axis=0))
    meas = FrameMeasurements(
        frame_index=0,
        timestamp_ns=0,
        intrinsics=K,
        points=points,
        planes=[],
        segments=[segment],
        segment_labels=labels,
        segment_clouds={1: (pts[::7].copy(), np.zeros((len(pts[::7]), 3), np.uint8))},
        frame=frame,
    )
    return meas, model_left, model_right, uc


def test_a_segment_two_maps_register_is_divided_by_their_models():
    meas, left, right, uc = _two_touching_boxes()
    d = divide_segment(meas, 1, {"a": left, "b": right}, 0.1, 20)
    assert d is not None
    # The map with the bigger part (the left box: 90 columns against 80) keeps the id.
    assert d.parts == {"a": 1, "b": 2}
    labels = meas.segment_labels
    assert (labels[200:300, 230:uc] == 1).all()
    assert (labels[200:300, uc:400] == 2).all()
    assert d.pixels == {"a": 100 * (uc - 230), "b": 100 * (400 - uc)}
    # Keypoints and cloud points follow their box.
    left_kp = meas.points.p_cam[:, 2] < 0.825  # the left box is the nearer one
    assert (meas.points.segment[left_kp] == 1).all()
    assert (meas.points.segment[~left_kp] == 2).all()
    for sid, z in ((1, 0.80), (2, 0.85)):
        p, rgb = meas.segment_clouds[sid]
        assert len(p) == len(rgb) > 0
        np.testing.assert_allclose(p[:, 2], z, atol=1e-6)
    # The segment list: counts, centroids, the new part.
    seg1, seg2 = meas.segment_by_id(1), meas.segment_by_id(2)
    assert (seg1.num_points, seg2.num_points) == (40, 40)
    assert (seg1.num_pixels, seg2.num_pixels) == (d.pixels["a"], d.pixels["b"])
    assert seg1.centroid_cam[0] < 0 < seg2.centroid_cam[0]
    assert seg2.kind == "cluster" and not seg1.ignored and not seg2.ignored


def test_a_part_with_few_keypoints_is_ignored_as_the_front_end_would():
    meas, left, right, _ = _two_touching_boxes()
    d = divide_segment(meas, 1, {"a": left, "b": right}, 0.1, 41)
    assert d is not None
    assert meas.segment_by_id(1).ignored and meas.segment_by_id(2).ignored


def test_no_division_when_one_part_is_a_sliver():
    meas, left, right, uc = _two_touching_boxes()
    before = meas.segment_labels.copy()
    # A model half a metre behind the segment (a map whose pose is off) is nearer to none
    # of its pixels: there is nothing to divide.
    far = right + np.array([0.0, 0.0, 0.5])
    assert divide_segment(meas, 1, {"a": left, "b": far}, 0.1, 20) is None
    np.testing.assert_array_equal(meas.segment_labels, before)
    assert [s.id for s in meas.segments] == [1]
    assert (meas.points.segment == 1).all()


def test_plane_segments_and_frames_without_depth_are_left_alone():
    meas, left, right, _ = _two_touching_boxes()
    meas.segments[0].kind = "plane"
    assert divide_segment(meas, 1, {"a": left, "b": right}, 0.1, 20) is None
    meas, left, right, _ = _two_touching_boxes()
    meas.frame = None
    assert divide_segment(meas, 1, {"a": left, "b": right}, 0.1, 20) is None


PUSHED_AGAINST = """\
name: pushed_against
description: Boxes a and b each pushed off the table's map, then a against b; then c.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 101, style: wood}
objects:
  - name: a
    kind: box
    size: [0.08, 0.08, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 21}
    pose: {x: -0.05, y: 0.13}
  - name: b
    kind: box
    size: [0.08, 0.08, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 22, style: blobs}
    pose: {x: -0.05, y: 0.0}
  - name: c
    kind: box
    size: [0.08, 0.08, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 23}
    pose: {x: -0.05, y: -0.2}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  - {start: [-0.1, 0.13], direction_deg: 0, distance: 0.06}
  - {start: [-0.1, 0.0], direction_deg: 0, distance: 0.06}
  - {start: [-0.01, 0.18], direction_deg: -90, distance: 0.06}
  - {start: [-0.1, -0.2], direction_deg: 0, distance: 0.08}
"""


@pytest.fixture(scope="module")
def pushed_against(tmp_path_factory):
    """Boxes a and b pushed one at a time (each splits into a map of its own), then a
    pushed against b (the depth segmentation shows them as one segment from then on), then
    a third box pushed on its own."""
    path = tmp_path_factory.mktemp("scene") / "pushed_against.yaml"
    path.write_text(PUSHED_AGAINST)
    with Recorder(path) as rec:
        return list(rec.frames())


def _run(frames, divide):
    base = PipelineConfig()
    cfg = dataclasses.replace(
        base, management=dataclasses.replace(base.management, divide_shared_segments=divide)
    )
    pipe = Pipeline(cfg)
    parts = {}  # frame -> {map: share of its part's pixels on one object, that object}
    for f in frames:
        pipe.process(f)
        meas = pipe.last_measurements
        for e in pipe.events:
            if e["event"] == "segment_divided" and e["frame"] == f.index:
                inst = f.ground_truth.instance_mask
                out = {}
                for k, sid in e["parts"].items():
                    ids, n = np.unique(inst[meas.segment_labels == sid], return_counts=True)
                    out[k] = (n.max() / n.sum(), int(ids[np.argmax(n)]))
                parts[f.index] = out
    return pipe.finish(len(frames)), parts


def test_two_object_maps_that_touch_divide_their_segment_and_go_on(pushed_against):
    result, parts = _run(pushed_against, divide=True)
    kinds = [(e["frame"], e["event"]) for e in result.events]
    assert (3, "contamination_skip") not in kinds and (4, "contamination_skip") not in kinds
    assert sorted(parts) == [3, 4]
    for by_map in parts.values():
        assert len(by_map) == 2
        (share_a, obj_a), (share_b, obj_b) = by_map.values()
        assert obj_a != obj_b  # one object each
        assert min(share_a, share_b) > 0.97
    # Neither map is held back: both may take keyframes and split (a, pushed, took one).
    for i in (3, 4):
        assert not any(m.at_risk for m in result.reports[i].maps.values())
    pushed = {e["map"] for e in result.events if e["event"] == "keyframe_added" and e["frame"] == 3}
    assert pushed & set(parts[3])


def test_without_the_division_the_guard_holds_both_maps_back(pushed_against):
    result, parts = _run(pushed_against, divide=False)
    skips = [e for e in result.events if e["event"] == "contamination_skip"]
    assert [(e["frame"], e["condition"]) for e in skips] == [(3, "a"), (4, "a")]
    assert parts == {}


def test_a_part_no_model_explains_is_its_own_when_a_map_matched_it():
    """Map "b"'s model holds only the upper half of the right box (its lower half did not
    follow b's motion: a piece of b left behind). Where some map's descriptors are seen on
    that lower half, the points more than 1.5 cm from every model become a part of their
    own (map id ""), which b will split off; where none are, they go to the nearest model."""
    meas, left, right, _ = _two_touching_boxes()
    v_right = K.fy * right[:, 1] / right[:, 2] + K.cy
    upper = right[v_right < 250]
    kp_v = meas.points.uv[:, 1]
    lower_kp = (meas.points.p_cam[:, 2] > 0.825) & (kp_v >= 262)  # beyond 1.5 cm (~10 rows)
    matched = lower_kp.copy()
    args = dict(min_part_fraction=0.1, min_measurements=5, max_distance_m=0.015, min_matched=3)
    d = divide_segment(meas, 1, {"a": left, "b": upper}, matched=matched, **args)
    assert d is not None and set(d.parts) == {"a", "b", ""}
    assert (meas.points.segment[lower_kp] == d.parts[""]).all()
    labels = meas.segment_labels
    assert (labels[265:300, 330:400] == d.parts[""]).all()
    assert (labels[200:250, 330:400] == d.parts["b"]).all()

    meas, left, right, _ = _two_touching_boxes()
    d = divide_segment(meas, 1, {"a": left, "b": upper}, matched=np.zeros_like(matched), **args)
    assert d is not None and set(d.parts) == {"a", "b"}
    assert set(np.unique(meas.segment_labels[meas.segment_labels >= 0])) == {1, d.parts["b"]}


# ----------------------------------------------------------------------------------------
# Dividing by motion: a pushed object and the neighbour it touched, one depth segment.


def _fits(meas, stride, at_map, at_group, grey_map=None, grey_group=None):
    """SampleFits on a regular grid of the dense image (``stride`` full-resolution pixels a
    dense pixel) over segment 1, with the agreement (and intensity differences) a function
    of the full-resolution column gives them."""
    v, u = np.mgrid[1 : K.height // stride : 3, 1 : K.width // stride : 3]
    u, v = u.ravel(), v.ravel()
    uf, vf = u * stride, v * stride
    keep = meas.segment_labels[vf, uf] == 1
    u, v, uf = u[keep], v[keep], uf[keep]
    agree = np.stack([at_map(uf), at_group(uf)])
    nan = np.full(len(u), np.nan, np.float32)
    grey = np.stack(
        [
            np.where(agree[0], nan if grey_map is None else grey_map(uf), np.nan),
            np.where(agree[1], nan if grey_group is None else grey_group(uf), np.nan),
        ]
    ).astype(np.float32)
    return SampleFits(u, v, agree, grey)


def test_a_segment_is_divided_where_each_motion_explains_its_depth():
    """The right box moved, the left one held still: the right box's samples agree only at
    the group's motion, the left's only at the map's (with one wrong sample in twenty)."""
    meas, _, _, uc = _two_touching_boxes()
    rng = np.random.default_rng(1)

    def noisy(mask):
        flip = rng.random(len(mask)) < 0.05
        return mask ^ flip

    fits = _fits(meas, 2, lambda u: noisy(u < uc), lambda u: noisy(u >= uc))
    owner = np.full(80, -1)
    owner[:10] = 0  # ten of the left box's keypoints were the map's inliers
    d = divide_by_motion(meas, 1, fits, 2, owner, 0.7, 0.1, 20, 5)
    assert d is not None and set(d.parts) == {STILL, MOVED}
    labels = meas.segment_labels
    # The boundary is where the motions part, to a sample or two (3 dense pixels, 6 px).
    assert (labels[200:300, 230 : uc - 8] == d.parts[STILL]).all()
    assert (labels[200:300, uc + 8 : 400] == d.parts[MOVED]).all()
    assert (meas.points.segment[:40] == d.parts[STILL]).all()
    assert (meas.points.segment[40:] == d.parts[MOVED]).all()
    p_moved = meas.segment_clouds[d.parts[MOVED]][0]
    assert len(p_moved) and np.mean(p_moved[:, 2] > 0.84) > 0.95  # the right box's cloud


def test_where_both_motions_fit_the_depth_the_intensity_decides():
    """A face sliding along itself: every sample's depth agrees at both motions; the right
    box's intensities fit the group's motion, the left's the map's."""
    meas, _, _, uc = _two_touching_boxes()
    both = lambda u: np.ones(len(u), bool)  # noqa: E731
    fits = _fits(
        meas,
        2,
        both,
        both,
        grey_map=lambda u: np.where(u < uc, 0.01, 0.2),
        grey_group=lambda u: np.where(u < uc, 0.2, 0.01),
    )
    d = divide_by_motion(meas, 1, fits, 2, np.full(80, -1), 0.7, 0.1, 20, 5)
    assert d is not None
    assert (meas.segment_labels[200:300, uc + 8 : 400] == d.parts[MOVED]).all()
    # Intensities that tell the motions apart by less than the ratio decide nothing.
    meas, _, _, uc = _two_touching_boxes()
    fits = _fits(
        meas, 2, both, both, grey_map=lambda u: 0.1 + 0 * u, grey_group=lambda u: 0.09 + 0 * u
    )
    assert divide_by_motion(meas, 1, fits, 2, np.full(80, -1), 0.7, 0.1, 20, 5) is None
    assert [s.id for s in meas.segments] == [1]


def test_no_division_by_motion_when_one_part_is_a_sliver():
    meas, _, _, _ = _two_touching_boxes()
    before = meas.segment_labels.copy()
    fits = _fits(meas, 2, lambda u: u < 236, lambda u: u >= 236)
    assert divide_by_motion(meas, 1, fits, 2, np.full(80, -1), 0.7, 0.1, 5, 5) is None
    np.testing.assert_array_equal(meas.segment_labels, before)
    assert (meas.points.segment == 1).all()


SLID_PAST = """\
name: slid_past
description: Two touching boxes side by side; the left one pushed away along the other.
table:
  size: [0.6, 1.0]
  height: 0.72
  friction: 0.5
  texture: {type: procedural, seed: 101, style: wood}
objects:
  - name: pushed
    kind: box
    size: [0.08, 0.08, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 31}
    pose: {x: -0.05, y: 0.041}
  - name: still
    kind: box
    size: [0.08, 0.08, 0.12]
    mass: 0.3
    friction: 0.5
    texture: {type: procedural, seed: 32, style: blobs}
    pose: {x: -0.05, y: -0.041}
robot:
  base: {x: -0.8, y: 0.0, yaw_deg: 0}
  torso_lift: 0.35
  head_pan: 0.0
  head_tilt: 0.75
pushes:
  - {start: [-0.1, 0.045], direction_deg: 0, distance: 0.06}
"""


@pytest.fixture(scope="module")
def slid_past(tmp_path_factory):
    path = tmp_path_factory.mktemp("scene") / "slid_past.yaml"
    path.write_text(SLID_PAST)
    with Recorder(path) as rec:
        return list(rec.frames())


def _run_moved(frames, divide):
    base = PipelineConfig()
    cfg = dataclasses.replace(
        base, management=dataclasses.replace(base.management, divide_moved_segments=divide)
    )
    pipe = Pipeline(cfg)
    for f in frames:
        pipe.process(f)
    return pipe, pipe.finish(len(frames))


def test_a_pushed_box_touching_a_still_one_is_divided_off_and_splits(slid_past):
    after = slid_past[1]
    pipe, result = _run_moved(slid_past, divide=True)
    meas = pipe.last_measurements
    divided = [e for e in result.events if e["event"] == "segment_divided"]
    assert [(e["frame"], e["by"]) for e in divided] == [(1, "motion")]
    splits = [e for e in result.events if e["event"] == "split"]
    assert len(splits) == 1 and splits[0]["frame"] == 1
    (moved,) = splits[0]["moved"]
    # The moved map's segment is the pushed box, and nearly nothing of the other.
    inst = after.ground_truth.instance_mask
    pushed_index = 0  # the scene's first object
    (seg,) = splits[0]["segments"][moved]
    ids, n = np.unique(inst[meas.segment_labels == seg], return_counts=True)
    assert ids[np.argmax(n)] == pushed_index and n.max() / n.sum() > 0.95


def test_without_the_division_by_motion_neither_box_splits_off(slid_past):
    _, result = _run_moved(slid_past, divide=False)
    assert not [e for e in result.events if e["event"] == "split"]
    rejected = [e for e in result.events if e["event"] == "split_rejected"]
    assert rejected and rejected[0]["test"] == "depth evidence"
