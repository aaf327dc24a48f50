"""SIFT detection, depth lookup at keypoints and back-projection."""

from __future__ import annotations

import numpy as np

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.features import (
    SiftDetector,
    backproject,
    depth_at_keypoints,
    fit_keypoint_depth,
    pixel_rays,
    undistort_pixels,
)
from gtsam_ip.frontend.planes import organized_cloud
from gtsam_ip.io.cameras import CAMERAS
from gtsam_ip.types import FETCH_HEAD_CAMERA, Intrinsics

from .synthetic import Scene, distort_normalized, render, table_scene, undistort_normalized

#: The TUM benchmark's freiburg1 Kinect: k1 = 0.26, several pixels at the image corners.
FR1 = CAMERAS["tum-fr1"].intrinsics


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


def _project(p_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Pixels of camera-frame points through a distorted camera (the test's own model)."""
    xd, yd = distort_normalized(
        p_cam[:, 0] / p_cam[:, 2], p_cam[:, 1] / p_cam[:, 2], intr.distortion
    )
    return np.column_stack([intr.fx * xd + intr.cx, intr.fy * yd + intr.cy])


def test_the_independent_inverse_distortion_converges():
    # Over the whole recorded image, corners included.
    u, v = np.meshgrid(np.linspace(0, 639, 41), np.linspace(0, 479, 31))
    xd, yd = (u - FR1.cx) / FR1.fx, (v - FR1.cy) / FR1.fy
    x, y = undistort_normalized(xd, yd, FR1.distortion)
    bx, by = distort_normalized(x, y, FR1.distortion)
    assert max(np.abs(bx - xd).max(), np.abs(by - yd).max()) < 1e-12
    assert np.hypot(x - xd, y - yd).max() * FR1.fx > 5  # several pixels at the corners


def test_backproject_undoes_lens_distortion():
    rng = np.random.default_rng(3)
    # Points all over the image (corners included), 0.5-4 m away.
    z = rng.uniform(0.5, 4.0, 400)
    x = rng.uniform(-0.6, 0.6, 400) * z
    y = rng.uniform(-0.47, 0.47, 400) * z
    p_true = np.column_stack([x, y, z])
    uv = _project(p_true, FR1)
    inside = (uv >= 0).all(axis=1) & (uv[:, 0] <= 639) & (uv[:, 1] <= 479)
    uv, p_true = uv[inside], p_true[inside]
    assert len(uv) > 300 and np.abs(uv - [319.5, 239.5]).max() > 250  # near the corners too
    np.testing.assert_allclose(backproject(uv, p_true[:, 2], FR1), p_true, atol=1e-9)
    # Ignoring the distortion puts the corner points centimetres off.
    pinhole = backproject(uv, p_true[:, 2], FR1.pinhole())
    assert np.linalg.norm(pinhole - p_true, axis=1).max() > 0.02
    ideal = undistort_pixels(uv, FR1)
    np.testing.assert_allclose(
        ideal, p_true[:, :2] / p_true[:, 2:] * [FR1.fx, FR1.fy] + [FR1.cx, FR1.cy], atol=1e-7
    )


def test_zero_distortion_is_the_plain_pinhole_bit_for_bit():
    zero = Intrinsics(517.3, 516.5, 318.6, 255.3, 640, 480, (0.0, 0.0, 0.0, 0.0, 0.0))
    assert zero.distortion is None and zero == FR1.pinhole() and hash(zero) == hash(FR1.pinhole())
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [640, 480], (50, 2))
    assert undistort_pixels(uv, zero) is uv
    depth = rng.uniform(0.5, 3.0, (480, 640)).astype(np.float32)
    a, b = organized_cloud(depth, zero, 2), organized_cloud(depth, FR1.pinhole(), 2)
    assert a.tobytes() == b.tobytes()


def test_organized_cloud_back_projects_along_undistorted_rays():
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 3.0, (480, 640)).astype(np.float32)
    depth[::7, ::5] = np.nan
    for stride in (1, 4):
        cloud = organized_cloud(depth, FR1, stride)
        z = depth[::stride, ::stride]
        assert cloud.shape == (*z.shape, 3)
        np.testing.assert_array_equal(cloud[..., 2], z)
        ok = np.isfinite(z)
        rows, cols = np.nonzero(ok)
        uv = _project(cloud[ok].astype(np.float64), FR1)
        # float32 rays: 1e-7 relative, a few thousandths of a pixel.
        np.testing.assert_allclose(uv, np.column_stack([cols, rows]) * stride, atol=5e-3)
    rays = pixel_rays(FR1)
    assert rays.shape == (480, 640, 2) and rays.dtype == np.float32 and not rays.flags.writeable
    assert pixel_rays(FR1) is rays  # computed once per camera
