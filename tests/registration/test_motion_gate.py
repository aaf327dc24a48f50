"""The push's motion gate on a pushed object map's registration: constructed matches of an
object and its unmoved identical twin (the twin's consensus the larger); the gate admits the
poses a push can have produced, RANSAC then finds the pushed object, and without an
admissible consensus the registration fails rather than fall back to a pose."""

from __future__ import annotations

import numpy as np

from gtsam_ip.geometry import inv_T, make_T, pose_delta, rpy_to_R, transform_points
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.ransac import Correspondences, ransac_register
from gtsam_ip.registration.types import MotionGate, PosePrior

# The object's map frame is the camera frame it was first seen in; the camera looks along
# +z at the object 0.9 m away; the push goes along the camera's +x (8 cm).
T_MAP_CAM_BEFORE = np.eye(4)
PIVOT = np.array([0.0, 0.0, 0.9])
PUSH = np.array([1.0, 0.0, 0.0])


def gate(distance=0.08, turn=1.0):
    return MotionGate(T_MAP_CAM_BEFORE, PIVOT, PUSH, distance, 0.03, 0.04, turn)


def moved(t_cam, yaw=0.0):
    """T_map_cam after the object moved by ``t_cam`` (camera frame), turned ``yaw`` about
    the camera's y axis through its pivot."""
    R = rpy_to_R(0.0, yaw, 0.0)  # noqa: N806
    T_cam_map = make_T(R, PIVOT + t_cam - R @ PIVOT)  # noqa: N806
    return inv_T(T_cam_map)


def test_the_gate_admits_what_the_push_can_have_done():
    poses = [
        moved(np.zeros(3)),  # not moved
        moved(0.05 * PUSH),  # along the push
        moved(0.10 * PUSH),  # a little beyond its end (within the 3 cm margin)
        moved(0.05 * PUSH + [0.0, 0.0, 0.03]),  # 3 cm to the side
        moved(0.05 * PUSH, yaw=0.5),  # turned 0.5 rad
        moved(0.15 * PUSH),  # far beyond the push
        moved(-0.05 * PUSH),  # backwards
        moved(np.array([0.0, 0.0, 0.12])),  # 12 cm to the side: the twin
        moved(0.04 * PUSH, yaw=np.pi),  # turned half round (a self-similar texture)
    ]
    assert gate().admits(np.stack(poses)).tolist() == [True] * 5 + [False] * 4
    assert gate().admits(poses[1]) is True
    # Its guess is halfway along the push.
    assert pose_delta(gate().T_map_cam, moved(0.04 * PUSH))[0] < 1e-12


def twins(seed=0):
    """Matches of the map's landmarks to the pushed object (moved 6 cm along the push) and
    to its unmoved twin 12 cm to the side, the twin's the more numerous."""
    rng = np.random.default_rng(seed)
    p_map = PIVOT + rng.uniform(-0.04, 0.04, (300, 3))
    right, wrong = moved(0.06 * PUSH), moved(np.array([0.0, 0.0, 0.12]))
    landmark = np.arange(300)
    p_cam = np.vstack(
        [
            transform_points(inv_T(right), p_map[:120]),
            transform_points(inv_T(wrong), p_map[120:]),
        ]
    )
    p_cam += rng.normal(scale=0.001, size=p_cam.shape)
    corr = Correspondences(p_cam, p_map[landmark], landmark, np.zeros((0, 4)), np.zeros((0, 4)))
    return corr, right, wrong


def test_ransac_kept_to_the_gate_finds_the_pushed_twin():
    corr, right, wrong = twins()
    cfg = RegistrationConfig()
    free = ransac_register(corr, cfg, np.random.default_rng(0))
    assert free.success and pose_delta(free.T_map_cam, wrong)[0] < 0.005  # the bigger one
    gated = ransac_register(corr, cfg, np.random.default_rng(0), prior=gate())
    assert gated.success and pose_delta(gated.T_map_cam, right)[0] < 0.005
    assert len(gated.point_inliers) >= 100


def test_without_an_admissible_consensus_the_gate_fails_the_registration():
    corr, _, _ = twins()
    cfg = RegistrationConfig()
    short = gate(distance=0.0)  # a push that moves nothing: neither copy is admitted
    assert not ransac_register(corr, cfg, np.random.default_rng(0), prior=short).success
    # A kinematic prior at the same pose falls back to the inliers there instead.
    prior = PosePrior(short.T_map_cam, 0.002, 0.002, 5.0)
    fallback = ransac_register(corr, cfg, np.random.default_rng(0), prior=prior)
    assert pose_delta(fallback.T_map_cam, short.T_map_cam)[0] < 1e-9
