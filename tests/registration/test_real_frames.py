"""The dense stage on real Kinect frames in CI: three consecutive frames of TUM fr1_rpy
(``tests/data/tum_fr1_rpy_3``, 2 MB, CC BY 4.0) with motion-capture ground truth, read as the
benchmark publishes them. The whole 40-frame piece is measured by tools/bench_odometry.py
and tests/registration/test_dense.py when ../shared is there."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gtsam_ip.eval.trajectory import relative_pose_error
from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.geometry import inv_T, make_T, pose_delta
from gtsam_ip.io import open_sequence
from gtsam_ip.io.cameras import camera_intrinsics
from gtsam_ip.io.source import ReadOptions
from gtsam_ip.pipeline import run_sequence
from gtsam_ip.registration import dense
from gtsam_ip.registration.config import RegistrationConfig

PIECE = Path(__file__).resolve().parents[1] / "data" / "tum_fr1_rpy_3"
CFG = RegistrationConfig()
SIGMA = FrontendConfig().depth_sigma_m


@pytest.fixture(scope="module")
def frames():
    options = ReadOptions(intrinsics=camera_intrinsics("tum-fr1"))
    with open_sequence(PIECE, options=options) as seq:
        out = [seq[i] for i in range(len(seq))]
    assert len(out) == 3 and all(f.ground_truth is not None for f in out)
    return out


def test_real_frames_are_aligned_to_a_few_millimetres_from_a_rough_guess(frames):
    imgs = [
        dense.dense_image(
            f, CFG.dense_stride, CFG.dense_depth_edge_m, SIGMA, CFG.dense_depth_edge_sigmas
        )
        for f in frames
    ]
    for k in range(len(frames) - 1):
        a, b, ia, ib = frames[k], frames[k + 1], imgs[k], imgs[k + 1]
        T_true = inv_T(b.ground_truth.T_world_cam) @ a.ground_truth.T_world_cam  # noqa: N806
        guess = make_T(t=[0.004, -0.003, 0.003]) @ T_true  # a sparse pose's typical error
        T = dense.align(ia, ib, guess, CFG, SIGMA)  # noqa: N806
        assert T is not None
        t_err, r_err = pose_delta(T_true, T)
        # The ground truth itself is good to about a millimetre between frames.
        assert t_err < 2.5e-3 and t_err < 0.4 * pose_delta(T_true, guess)[0], t_err
        assert np.degrees(r_err) < 0.35, np.degrees(r_err)


def test_the_pipeline_tracks_the_real_frames(frames):
    result = run_sequence(frames)
    assert result.frames_registered == 3
    est = {i: T for i, _, T in result.final_maps[0].trajectory()}
    gt = {f.index: f.ground_truth.T_world_cam for f in frames}
    rpe = relative_pose_error(est, gt).summary()
    assert rpe["pairs"] == 2 and rpe["trans_max_mm"] < 5.0 and rpe["rot_max_deg"] < 0.5, rpe
