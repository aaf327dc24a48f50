"""Depth evidence (management/evidence.py), the split's tests (motion_test.py) and the
classification they extend, on constructed depth images with known motion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gtsam_ip.frontend.measurements import FrameMeasurements, PointMeasurements, Segment
from gtsam_ip.geometry import make_T
from gtsam_ip.management.classify import classify_frame
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.management.evidence import MotionFit, SegmentEvidence, agreement, compare
from gtsam_ip.management.motion_test import (
    Confirmation,
    chi2_threshold,
    dense_confirmation,
    motion_chi2,
)
from gtsam_ip.registration.dense import DenseImage
from gtsam_ip.registration.types import RegistrationResult, SegmentCounts
from gtsam_ip.types import FETCH_HEAD_CAMERA

H, W = 240, 320  # the dense stage's resolution of a 640 x 480 frame
K = np.array([[277.0, 0.0, 159.5], [0.0, 277.0, 119.5], [0.0, 0.0, 1.0]])
CFG = ManagementConfig()


def sigma(z):
    return 0.0012 + 0.0019 * (np.asarray(z) - 0.4) ** 2


def image(depth: np.ndarray, grey: np.ndarray | None = None) -> DenseImage:
    grey = np.full(depth.shape, 0.5, np.float32) if grey is None else grey.astype(np.float32)
    return DenseImage(np.dstack([grey] * 3), depth.astype(np.float32), K, 2)


def scene(box_cols: tuple[int, int], box_z: float = 0.9) -> np.ndarray:
    """A wall at 1 m with a box 10 cm in front of it."""
    depth = np.full((H, W), 1.0, np.float32)
    depth[100:140, box_cols[0] : box_cols[1]] = box_z
    return depth


def measurements(labels_dense: np.ndarray, points: dict[int, int] | None = None):
    """Measurements whose segments are the labels (at the dense resolution, upsampled)."""
    labels = np.repeat(np.repeat(labels_dense, 2, axis=0), 2, axis=1).astype(np.int32)
    points = points or {}
    segments = [
        Segment(
            id=int(s),
            kind="plane" if s == 0 else "cluster",
            num_pixels=int((labels == s).sum()),
            num_points=points.get(int(s), 100),
            centroid_cam=np.zeros(3),
            plane=0 if s == 0 else None,
            ignored=points.get(int(s), 100) < 20,
        )
        for s in np.unique(labels)
        if s >= 0
    ]
    return FrameMeasurements(
        0, 0, FETCH_HEAD_CAMERA, PointMeasurements.empty(), [], segments, labels
    )


def box_labels(cols: tuple[int, int]) -> np.ndarray:
    labels = np.zeros((H, W), np.int32)
    labels[100:140, cols[0] : cols[1]] = 1
    return labels


def test_a_box_that_moved_changed_and_the_wall_it_left_is_gone_there():
    ref, cur = image(scene((100, 140))), image(scene((180, 220)))
    meas = measurements(box_labels((180, 220)))
    ev = compare(meas, cur, ref, np.eye(4), CFG, sigma)
    assert ev.valid and ev.agreement > 0.9
    box, wall = ev.segments[1], ev.segments[0]
    # The box's points now occupy space the reference saw free (the wall behind).
    assert box.occupied / box.informed > 0.95 and ev.changed(1, CFG)
    # Where the box stood the wall is seen again: the reference's box points are gone.
    assert wall.gone > 0 and not ev.changed(0, CFG)
    assert ev.own_map(1, CFG) and not ev.agrees(1, CFG)


def test_a_box_that_stayed_agrees_and_is_registered_by_depth_when_keypoint_poor():
    ref = image(scene((100, 140)))
    meas = measurements(box_labels((100, 140)), points={0: 100, 1: 4})
    ev = compare(meas, ref, ref, np.eye(4), CFG, sigma)
    assert ev.agrees(1, CFG) and not ev.changed(1, CFG) and not ev.own_map(1, CFG)
    # Algorithm 1 ignores the box (4 keypoints): the depth registers it.
    reg = RegistrationResult(success=True, reason=None, T_map_cam=np.eye(4))
    classes = classify_frame(meas, "m0", reg, CFG, ev)
    assert 1 in classes.registered and classes.dense == {1}
    assert classify_frame(meas, "m0", reg, CFG, None).registered == set()
    off = dataclasses.replace(CFG, evidence=False)
    assert classify_frame(meas, "m0", reg, off, ev).registered == set()


def test_a_map_tracked_by_depth_alone_keeps_the_segments_that_agree_with_it():
    # The static map's keypoints failed on the frame (a plain table, a textured object
    # pushed) but the dense step tracked it: its wall, where it saw it, is still its own,
    # not a novel segment for an object map to take; the box that moved is not.
    ref, cur = image(scene((100, 140))), image(scene((180, 220)))
    meas = measurements(box_labels((180, 220)), points={0: 100, 1: 100})
    ev = compare(meas, cur, ref, np.eye(4), CFG, sigma)
    failed = RegistrationResult.failure("too few inliers")
    failed.per_segment = {0: SegmentCounts(100, 0, 4), 1: SegmentCounts(100, 0, 3)}
    classes = classify_frame(meas, "m0", failed, CFG, ev)
    assert classes.registered == {0} and classes.dense == {0}
    assert classes.unmatched == {1} and 1 in classes.changed
    # Without evidence (no pose of the frame), a failed map registers nothing.
    assert classify_frame(meas, "m0", failed, CFG, None).registered == set()


def test_a_wrong_pose_disagrees_with_everything_and_gives_no_evidence():
    ref = image(scene((100, 140)))
    meas = measurements(box_labels((100, 140)))
    ev = compare(meas, ref, ref, make_T(t=(0.0, 0.0, 0.06)), CFG, sigma)
    assert ev.agreement < CFG.evidence_min_agreement and not ev.valid
    assert not ev.changed(1, CFG) and not ev.own_map(1, CFG)
    # The robot's kinematics know the pose: the evidence counts however little agrees.
    assert compare(meas, ref, ref, make_T(t=(0.0, 0.0, 0.06)), CFG, sigma, pose_known=True).valid


def test_a_few_pixels_of_misregistration_on_a_slanted_surface_are_not_change():
    # A floor seen at a grazing angle: depth grows by 8 mm a row down the image (0.6-2.5 m).
    rows = np.arange(H, dtype=np.float32)[:, None]
    depth = np.broadcast_to(0.6 + 0.008 * rows, (H, W)).astype(np.float32).copy()
    ref = image(depth)
    # Four rows (8 full-resolution px) of misregistration: 3.2 cm of depth, beyond the 2 cm
    # gate, so only the window keeps it from counting as change (measured: 0.012 changed
    # with the default window of 2 rows, 0.55 with 1, 0.69 with none).
    cur = image(np.vstack([depth[4:], depth[-4:]]))
    meas = measurements(np.zeros((H, W), np.int32))
    assert CFG.evidence_window_px == 2
    assert compare(meas, cur, ref, np.eye(4), CFG, sigma).segments[0].changed_fraction < 0.05
    exact = dataclasses.replace(CFG, evidence_window_px=0)  # no window: change
    assert compare(meas, cur, ref, np.eye(4), exact, sigma).segments[0].changed_fraction > 0.5


def test_the_split_confirmation_compares_the_two_motions():
    ref, cur = image(scene((100, 140))), image(scene((180, 220)))
    meas = measurements(box_labels((180, 220)))
    shift = 80 * 0.9 / K[0, 0]  # the box moved 80 px at 0.9 m: +x in the camera
    T_group = make_T(t=(-shift, 0.0, 0.0))  # noqa: N806 - the camera as the box sees it
    conf = dense_confirmation(meas, cur, ref, np.eye(4), np.eye(4), T_group, [1], CFG, sigma, 16)
    assert conf.confirmed and conf.by == "depth"
    assert conf.at_group.depth.agree_fraction > 0.95 > 0.05 > conf.at_map.depth.agree_fraction
    # A segment whose own motion explains it worse than the map's has not moved.
    wrong = dense_confirmation(meas, cur, ref, np.eye(4), T_group, np.eye(4), [1], CFG, sigma, 16)
    assert wrong.confirmed is False
    fit = agreement(meas, cur, ref, np.eye(4), [1], CFG, sigma)
    assert fit.depth.agree_fraction < 0.05


def test_a_plane_slid_along_itself_is_confirmed_by_intensity_only_with_a_still_camera():
    rng = np.random.default_rng(0)
    grey = rng.random((H, W)).astype(np.float32)
    grey = (grey + np.roll(grey, 1, 1) + np.roll(grey, 1, 0)) / 3  # a texture
    wall = np.full((H, W), 1.0, np.float32)
    ref = cur = image(wall, grey)
    meas = measurements(np.zeros((H, W), np.int32))
    # The map followed something that slid 3.6 cm along the wall; the wall's own motion is
    # none: depth cannot tell the two apart, intensity can.
    slid = make_T(t=(0.036, 0.0, 0.0))
    conf = dense_confirmation(meas, cur, ref, np.eye(4), slid, np.eye(4), [0], CFG, sigma, 16)
    assert conf.confirmed and conf.by == "intensity"
    assert conf.at_group.photometric < 0.1 * conf.at_map.photometric
    # The same with the camera moving 5 px (1.8 cm) down the wall between the two frames (a
    # hand-held camera's frames blur and shear): no intensity evidence, unless the robot's
    # kinematics know the camera's pose.
    moved = make_T(t=(0.0, 5 / K[1, 1], 0.0))
    cur = image(wall, np.vstack([grey[5:], grey[-5:]]))
    args = (meas, cur, ref, np.eye(4), moved @ slid, moved, [0], CFG, sigma, 16)
    assert dense_confirmation(*args).confirmed is False
    known = dense_confirmation(*args, camera_known=True)
    assert known.confirmed and known.by == "intensity"


def test_a_rejected_group_is_explained_at_the_map_when_no_test_would_confirm_it():
    rng = np.random.default_rng(0)
    grey = rng.random((H, W)).astype(np.float32)
    grey = (grey + np.roll(grey, 1, 1) + np.roll(grey, 1, 0)) / 3  # a texture
    ref, cur = image(scene((100, 140)), grey), image(scene((180, 220)), grey)
    meas = measurements(box_labels((180, 220)))
    shift = 80 * 0.9 / K[0, 0]
    T_group = make_T(t=(-shift, 0.0, 0.0))  # noqa: N806 - the box's own (true) motion
    # The box moved: the map's motion explains none of its depth.
    moved = dense_confirmation(meas, cur, ref, np.eye(4), np.eye(4), T_group, [1], CFG, sigma, 16)
    assert moved.confirmed and not moved.explained_at_map(CFG)
    # The group's keypoints claim a motion its depth rejects: the map's pose explains it.
    wrong = dense_confirmation(meas, cur, ref, np.eye(4), T_group, np.eye(4), [1], CFG, sigma, 16)
    assert wrong.confirmed is False and wrong.explained_at_map(CFG)

    # ... unless too little of it agrees at the map's pose (dense_registered_fraction).
    def fit(agree: int) -> MotionFit:
        return MotionFit(SegmentEvidence(100, agree, 100 - agree, 0), None)

    assert Confirmation(False, fit(90), fit(70)).explained_at_map(CFG)
    assert not Confirmation(False, fit(80), fit(70)).explained_at_map(CFG)
    assert not Confirmation(False, fit(90), fit(95)).explained_at_map(CFG)  # its own fits better
    # A textured wall slid along itself, the camera moving against it (an object's map that
    # was pushed): depth cannot tell the two motions apart and the moving camera keeps the
    # intensities from confirming the slide; but they fit it far better than the map's, so
    # the wall is not explained at the map's pose.
    wall = np.full((H, W), 1.0, np.float32)
    whole = measurements(np.zeros((H, W), np.int32))
    slid, down = make_T(t=(0.036, 0.0, 0.0)), make_T(t=(0.0, 5 / K[1, 1], 0.0))
    shifted = image(wall, np.vstack([grey[5:], grey[-5:]]))
    args = (whole, shifted, image(wall, grey), np.eye(4), down @ slid, down, [0], CFG, sigma, 16)
    fits_its_own = dense_confirmation(*args)
    assert fits_its_own.confirmed is False
    assert fits_its_own.at_group.photometric < 0.7 * fits_its_own.at_map.photometric
    assert not fits_its_own.explained_at_map(CFG)
    # The same slide on a wall whose intensities cannot tell either (a period of the slide's
    # length: a tile off): explained at the map's pose.
    period = 10  # pixels: 3.6 cm at 1 m
    tiles = np.tile(grey[:, :period], (1, W // period + 1))[:, :W]
    shifted = image(wall, np.vstack([tiles[5:], tiles[-5:]]))
    slid = make_T(t=(period / K[0, 0], 0.0, 0.0))
    args = (whole, shifted, image(wall, tiles), np.eye(4), down @ slid, down, [0], CFG, sigma, 16)
    a_tile_off = dense_confirmation(*args)
    assert a_tile_off.confirmed is False and a_tile_off.explained_at_map(CFG)
    # Uninformed: never.
    assert not dataclasses.replace(a_tile_off, confirmed=None).explained_at_map(CFG)


def test_the_significance_test_weighs_the_difference_against_both_covariances():
    assert chi2_threshold(0.999) == pytest.approx(22.458, abs=1e-3)
    assert chi2_threshold(0.95) == pytest.approx(12.592, abs=1e-3)
    cov = np.diag([1e-6] * 3 + [1e-6] * 3)  # 1 mrad, 1 mm
    assert motion_chi2(np.eye(4), cov, np.eye(4), cov) == pytest.approx(0.0)
    x2 = motion_chi2(np.eye(4), cov, make_T(t=(0.01, 0.0, 0.0)), cov)
    assert x2 == pytest.approx(0.01**2 / 2e-6, rel=1e-6)  # 10 mm against sqrt(2) mm
    loose = np.diag([1e-6] * 3 + [1e-4] * 3)  # a group registered on a few points: 1 cm
    assert motion_chi2(np.eye(4), cov, make_T(t=(0.01, 0.0, 0.0)), loose) < chi2_threshold(0.999)


def test_the_segment_labels_are_looked_up_in_the_frames_own_labels():
    """The subsampled labels are cached per label array; a cache entry made for another array
    that had the same id (an undone division's labels, freed) is not taken for this one's."""
    from gtsam_ip.management.evidence import motion_fits

    ref, cur = image(scene((100, 140))), image(scene((180, 220)))
    meas = measurements(box_labels((180, 220)))
    stale = np.zeros((H // 2, W // 2), np.int32)  # no pixel of segment 1
    cur.cache[("labels", id(meas.segment_labels))] = (np.zeros_like(meas.segment_labels), stale)
    fits = motion_fits(meas, cur, ref, [np.eye(4)], [1], CFG, sigma)
    assert len(fits.u) > 0  # the box's samples, from its own labels
    # At the map's motion (none) the moved box's depth does not agree with the reference.
    assert fits.agree.shape == (1, len(fits.u)) and fits.agree.mean() < 0.05
