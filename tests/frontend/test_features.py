"""SIFT detection, depth lookup at keypoints and back-projection."""

from __future__ import annotations

import numpy as np

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.features import (
    SiftDetector,
    backproject,
    depth_at_keypoints,
    fit_keypoint_depth,
)
from gtsam_ip.types import FETCH_HEAD_CAMERA

from .synthetic import Scene, render, table_scene


def test_sift_on_texture_is_capped_typed_and_repeatable():
    rgb = render(table_scene(), seed=1).rgb
    sift = SiftDetector(FrontendConfig(max_keypoints=300))
    uv, desc = sift.detect(rgb)
    assert uv.shape == (300, 2) and uv.dtype == np.float64
    assert desc.shape == (300, 128) and desc.dtype == np.float32
    assert (uv[:, 0] >= 0).all() and (uv[:, 0] < 640).all()
    assert (uv[:, 1] >= 0).all() and (uv[:, 1] < 480).all()
    assert np.all(np.diff(uv[:, 1]) >= 0)  # canonical order: by row
    uv2, desc2 = sift.detect(rgb)
    np.testing.assert_array_equal(uv, uv2)
    np.testing.assert_array_equal(desc, desc2)


def test_sift_finds_the_same_points_in_a_shifted_image():
    rgb = render(table_scene(), seed=1).rgb
    sift = SiftDetector(FrontendConfig(max_keypoints=500))
    uv, _ = sift.detect(rgb)
    shifted = np.zeros_like(rgb)
    shifted[:, 10:] = rgb[:, :-10]
    uv2, _ = sift.detect(shifted)
    # Keypoints away from the border move by 10 pixels.
    inner = (uv[:, 0] > 40) & (uv[:, 0] < 590)
    dist = np.linalg.norm(uv[inner, None, :] + [10, 0] - uv2[None, :, :], axis=2).min(axis=1)
    assert np.mean(dist < 0.5) > 0.8


def test_textureless_image_has_no_keypoints():
    rgb = render(Scene(textured=False)).rgb
    uv, desc = SiftDetector(FrontendConfig()).detect(rgb)
    assert uv.shape == (0, 2) and desc.shape == (0, 128) and desc.dtype == np.float32


def test_depth_at_keypoints_rounds_and_rejects_invalid_and_edges():
    depth = np.full((20, 30), 1.0, np.float32)
    depth[:, 15:] = 1.5  # a 50 cm step between columns 14 and 15
    depth[5, 5] = np.nan
    depth[10, 4] = np.nan  # a hole beside a valid pixel: ignored by the spread test
    uv = np.array(
        [
            [2.4, 2.6],  # pixel (2, 3): fine
            [5.2, 4.8],  # rounds to the NaN pixel (5, 5)
            [14.0, 10.0],  # on the step: neighbours at 1.0 and 1.5
            [22.0, 10.0],  # far from the step
            [-0.6, 3.0],  # rounds outside the image
            [5.0, 10.0],  # next to the hole
            [29.4, 19.4],  # bottom-right corner pixel
        ]
    )
    z, ok = depth_at_keypoints(depth, uv, depth_edge_m=0.03)
    np.testing.assert_array_equal(ok, [True, False, False, True, False, True, True])
    np.testing.assert_allclose(z[ok], [1.0, 1.5, 1.0, 1.5])
    _, ok = depth_at_keypoints(depth, uv, depth_edge_m=0.0)
    assert ok[2]  # the discontinuity test is off


def _slanted_plane_depth(h=60, w=80, f=500.0):
    """Depth of the plane z = 1 + 0.3 x (camera frame) seen by a pinhole camera."""
    v, u = np.mgrid[0:h, 0:w].astype(float)
    xn = (u - w / 2) / f
    return (1.0 / (1.0 - 0.3 * xn)).astype(np.float64), xn, f


def test_keypoint_depth_fit_is_exact_on_a_plane_at_sub_pixel_positions():
    depth, _, f = _slanted_plane_depth()
    uv = np.array([[20.3, 30.7], [40.5, 10.2], [61.9, 44.4]])
    z0, ok = depth_at_keypoints(depth, uv, depth_edge_m=0.03)
    z = fit_keypoint_depth(depth, uv, z0, ok, window=5, max_deviation_m=0.03)
    xn = (uv[:, 0] - 40) / f
    np.testing.assert_allclose(z, 1.0 / (1.0 - 0.3 * xn), rtol=1e-9)
    # The nearest pixel's depth is off by the plane's slope times the rounding.
    assert np.max(np.abs(z0 - z)) > 1e-5


def test_keypoint_depth_fit_averages_noise_and_skips_other_surfaces():
    rng = np.random.default_rng(3)
    depth, _, _ = _slanted_plane_depth()
    noisy = depth + rng.normal(0, 0.002, depth.shape)
    uv = rng.uniform([5, 5], [74, 54], size=(400, 2))
    z0, ok = depth_at_keypoints(noisy, uv, depth_edge_m=0.03)
    z = fit_keypoint_depth(noisy, uv, z0, ok, window=5, max_deviation_m=0.03)
    truth = fit_keypoint_depth(depth, uv, z0, ok, window=5, max_deviation_m=0.0)
    err_fit = np.std(z - truth)
    err_raw = np.std(z0 - truth)
    assert err_fit < 0.5 * err_raw  # 25 pixels average the noise down (about 2.5x)
    # A keypoint beside a 20 cm step only uses its own surface.
    step = depth.copy()
    step[:, 42:] += 0.2
    uv1 = np.array([[40.2, 30.0]])
    z0, ok = depth_at_keypoints(step, uv1, depth_edge_m=0.0)
    z = fit_keypoint_depth(step, uv1, z0, ok, window=5, max_deviation_m=0.03)
    np.testing.assert_allclose(z, 1.0 / (1.0 - 0.3 * (0.2 / 500)), rtol=1e-9)
    # Too few valid pixels: NaN, the caller keeps the nearest pixel's depth.
    holes = np.full_like(depth, np.nan)
    holes[30, 40] = 1.0
    z0, ok = depth_at_keypoints(holes, np.array([[40.0, 30.0]]), depth_edge_m=0.0)
    assert np.isnan(fit_keypoint_depth(holes, np.array([[40.0, 30.0]]), z0, ok, 5, 0.03)[0])


def test_backproject_inverts_the_pinhole_projection():
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [640, 480], (50, 2))
    z = rng.uniform(0.5, 3.0, 50)
    p = backproject(uv, z, FETCH_HEAD_CAMERA)
    K = FETCH_HEAD_CAMERA.K
    proj = p @ K.T
    np.testing.assert_allclose(proj[:, :2] / proj[:, 2:], uv, atol=1e-9)
    np.testing.assert_allclose(p[:, 2], z)
