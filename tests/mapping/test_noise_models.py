"""Point and plane noise models: depth-dependent sigma and what the stereo factor encodes."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import L, X

from gtsam_ip.errors import ConfigError
from gtsam_ip.mapping import noise_models as nm
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.types import FETCH_HEAD_CAMERA

K = FETCH_HEAD_CAMERA


def test_depth_sigma_follows_nguyen_model():
    cfg = MapConfig()
    assert nm.depth_sigma_m(0.4, cfg) == pytest.approx(0.0012)
    assert nm.depth_sigma_m(1.4, cfg) == pytest.approx(0.0012 + 0.0019)
    assert nm.depth_sigma_m(2.4, cfg) == pytest.approx(0.0012 + 0.0019 * 4)
    z = np.array([0.5, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(nm.depth_sigma_m(z, cfg), 0.0012 + 0.0019 * (z - 0.4) ** 2)
    # z0 = 0 gives the plain a + b z^2 form.
    plain = MapConfig(depth_sigma_z0_m=0.0, depth_sigma_a_m=0.001, depth_sigma_b_per_m=0.002)
    assert nm.depth_sigma_m(2.0, plain) == pytest.approx(0.001 + 0.002 * 4)


def test_stereo_measurement_matches_gtsam_projection():
    cfg = MapConfig()
    p = np.array([[0.1, -0.2, 0.9], [-0.3, 0.1, 2.5]])
    camera = gtsam.StereoCamera(gtsam.Pose3(), nm.stereo_calibration(K, cfg))
    expected = [camera.project(q).vector() for q in p]
    np.testing.assert_allclose(nm.stereo_measurement(p, K, cfg.virtual_baseline_m), expected)


@pytest.mark.parametrize("baseline", [0.02, 0.075, 0.3])
@pytest.mark.parametrize(
    "p_cam", [[0.0, 0.0, 0.5], [0.0, 0.0, 1.5], [0.3, -0.2, 1.0], [-0.6, 0.4, 3.0]]
)
def test_single_observation_gives_the_sensor_covariance(p_cam, baseline):
    """One stereo factor (pose held fixed) reproduces the RGB-D point covariance exactly."""
    cfg = MapConfig(virtual_baseline_m=baseline, pixel_sigma_px=1.3)
    p_cam = np.array(p_cam)
    uL, uR, v = nm.stereo_measurement(p_cam, K, baseline)[0]  # noqa: N806
    graph = gtsam.NonlinearFactorGraph()
    graph.add(
        gtsam.PriorFactorPose3(X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-9))
    )
    graph.add(
        gtsam.GenericStereoFactor3D(
            gtsam.StereoPoint2(uL, uR, v),
            nm.robust_gaussian(nm.stereo_covariance(p_cam[2], K.fx, cfg), cfg.huber_k),
            X(0),
            L(0),
            nm.stereo_calibration(K, cfg),
        )
    )
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3())
    values.insert(L(0), p_cam)
    cov = gtsam.Marginals(graph, values).marginalCovariance(L(0))
    expected = nm.point_covariance_cam(p_cam, K, cfg)
    np.testing.assert_allclose(cov, expected, rtol=1e-5, atol=1e-14)
    # On the optical axis the axial sigma is the depth model's, the lateral one z * px / f.
    if p_cam[0] == 0 and p_cam[1] == 0:
        assert np.sqrt(cov[2, 2]) == pytest.approx(nm.depth_sigma_m(p_cam[2], cfg), rel=1e-5)
        assert np.sqrt(cov[0, 0]) == pytest.approx(p_cam[2] * 1.3 / K.fx, rel=1e-5)


def test_stereo_covariance_is_not_isotropic_and_grows_with_depth():
    cfg = MapConfig()
    near, far = nm.stereo_covariance(0.6, K.fx, cfg), nm.stereo_covariance(2.0, K.fx, cfg)
    for c in (near, far):
        np.testing.assert_allclose(c, c.T)
        assert np.all(np.linalg.eigvalsh(c) > 0)
        assert c[0, 0] == c[2, 2] == cfg.pixel_sigma_px**2 == c[0, 1]
    # uR carries the depth noise: its variance exceeds the pixel variance.
    assert near[1, 1] > near[0, 0]
    # In metres, the axial sigma grows with depth as the model says.
    axial = [np.sqrt(nm.point_covariance_cam(np.array([0, 0, z]), K, cfg)[2, 2]) for z in (0.6, 2)]
    assert axial[1] > axial[0]


def test_huber_kernel_is_configurable():
    cov = nm.stereo_covariance(1.0, K.fx, MapConfig())
    robust = nm.robust_gaussian(cov, 2.0)
    assert isinstance(robust, gtsam.noiseModel.Robust)
    assert robust.robust().weight(1.0) == pytest.approx(1.0)
    assert robust.robust().weight(10.0) == pytest.approx(0.2)
    plain = nm.robust_gaussian(cov, 0.0)
    assert isinstance(plain, gtsam.noiseModel.Gaussian)
    assert not isinstance(plain, gtsam.noiseModel.Robust)


def test_plane_noise():
    cfg = MapConfig(plane_sigma_normal_rad=0.02, plane_sigma_distance_m=0.004)
    np.testing.assert_allclose(
        nm.diagonal_noise(nm.plane_sigmas(cfg)).sigmas(), [0.02, 0.02, 0.004]
    )


def test_config_is_validated():
    with pytest.raises(ConfigError, match="min_point_depth_m"):
        MapConfig(min_point_depth_m=5.0, max_point_depth_m=4.0)
    with pytest.raises(ConfigError, match="descriptor_policy"):
        MapConfig(descriptor_policy="random")
    with pytest.raises(ConfigError, match="optimizer"):
        MapConfig.from_dict({"optimizer": "dogleg"})
    with pytest.raises(ConfigError, match="unknown"):
        MapConfig.from_dict({"keyframe_distance": 0.1})
    with pytest.raises(ConfigError, match="below its minimum"):
        MapConfig(pixel_sigma_px=0.0)
    cfg = MapConfig.from_dict({"optimizer": "isam2", "huber_k": 0})
    assert cfg.optimizer == "isam2" and cfg.huber_k == 0.0
    assert MapConfig.from_dict(cfg.to_dict()) == cfg
