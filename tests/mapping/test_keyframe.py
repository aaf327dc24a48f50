"""Keyframe policy thresholds and the keyframe record."""

from __future__ import annotations

import numpy as np
import pytest
from gtsam.symbol_shorthand import X
from scipy.spatial.transform import Rotation

from gtsam_ip.geometry import make_T
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.keyframe import Keyframe, KeyframePolicy
from gtsam_ip.types import FETCH_HEAD_CAMERA

RNG = np.random.default_rng(3)
BASE = make_T(Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix(), [0.4, -0.1, 1.2])


def axis() -> np.ndarray:
    a = RNG.normal(size=3)
    return a / np.linalg.norm(a)


def policy() -> KeyframePolicy:
    cfg = MapConfig()
    return KeyframePolicy(cfg.keyframe_translation_m, cfg.keyframe_rotation_rad)


def test_paper_defaults():
    assert policy() == KeyframePolicy(0.05, 0.087)


@pytest.mark.parametrize(("distance", "expected"), [(0.0, False), (0.049, False), (0.051, True)])
def test_translation_threshold(distance, expected):
    for _ in range(5):
        moved = BASE @ make_T(t=axis() * distance)
        assert policy().is_new_keyframe(BASE, moved) is expected


@pytest.mark.parametrize(("angle", "expected"), [(0.085, False), (0.086, False), (0.089, True)])
def test_rotation_threshold(angle, expected):
    for _ in range(5):
        turned = BASE @ make_T(Rotation.from_rotvec(axis() * angle).as_matrix())
        assert policy().is_new_keyframe(BASE, turned) is expected


def test_either_threshold_suffices_and_none_means_first():
    p = policy()
    both_small = BASE @ make_T(Rotation.from_rotvec([0, 0.08, 0]).as_matrix(), [0.04, 0, 0])
    assert not p.is_new_keyframe(BASE, both_small)
    assert p.is_new_keyframe(None, BASE)
    custom = KeyframePolicy(0.10, 0.2)
    assert not custom.is_new_keyframe(BASE, BASE @ make_T(t=[0.09, 0, 0]))
    assert custom.is_new_keyframe(BASE, BASE @ make_T(t=[0.11, 0, 0]))


def test_keyframe_record():
    kf = Keyframe(
        number=4,
        frame_index=17,
        timestamp_ns=5,
        intrinsics=FETCH_HEAD_CAMERA,
        segment_ids=(1, 2),
        point_landmarks={1: np.array([5, 3]), 2: np.array([3, 9])},
        plane_landmarks={2: np.array([1])},
    )
    assert kf.key == X(4)
    np.testing.assert_array_equal(kf.all_point_landmarks(), [3, 5, 9])
    np.testing.assert_array_equal(kf.all_plane_landmarks(), [1])
    empty = Keyframe(0, 0, 0, FETCH_HEAD_CAMERA, ())
    assert empty.all_point_landmarks().shape == (0,) and empty.all_plane_landmarks().size == 0
