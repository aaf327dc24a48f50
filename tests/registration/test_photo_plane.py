"""The project's own dense alignment (photometric + point-to-plane, Gauss-Newton) on images
with known motion: an analytic textured plane moved by a fraction of a pixel, rendered
frames of the simulator, and its pyramid's normals and masks."""

from __future__ import annotations

import numpy as np
import pytest

from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.geometry import inv_T, make_T, pose_delta
from gtsam_ip.io import open_sequence
from gtsam_ip.paths import SEQUENCES_DIR
from gtsam_ip.registration import photo_plane
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.dense import dense_image, levels

CFG = RegistrationConfig()
SIGMA = FrontendConfig().depth_sigma_m
K = np.array([[260.0, 0.0, 159.5], [0.0, 260.0, 119.5], [0.0, 0.0, 1.0]])


def _plane_image(t_x: float, t_y: float, z: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel plane at depth ``z`` with a smooth texture, seen by a camera moved
    by (t_x, t_y) in its plane: rgb (240, 320, 3) in [0, 1] and depth."""
    v, u = np.mgrid[0:240, 0:320].astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z + t_x
    y = (v - K[1, 2]) / K[1, 1] * z + t_y
    grey = 0.5 + 0.2 * np.sin(2 * np.pi * x / 0.11) * np.cos(2 * np.pi * y / 0.083)
    grey += 0.1 * np.sin(2 * np.pi * (x - 0.6 * y) / 0.061)
    rgb = np.repeat(grey[..., None], 3, axis=2).astype(np.float32)
    return rgb, np.full((240, 320), z, np.float32)


def _pyr(rgb, depth, n=2):
    return photo_plane.pyramid(rgb, depth, K, n, 0.03, geometric_level=1)


def test_a_shift_of_a_fraction_of_a_pixel_is_recovered():
    """0.15 px across the image: a method looking intensities up at whole pixels cannot see
    it; bilinear lookups recover it to a few per cent."""
    t = np.array([0.15 / K[0, 0], -0.1 / K[1, 1], 0.0])  # metres at z = 1 m
    ref = _pyr(*_plane_image(0.0, 0.0))
    cur = _pyr(*_plane_image(*t[:2]))
    result = photo_plane.align(ref, cur, np.eye(4), SIGMA, 20, 0.03)
    assert result is not None
    # Points of the reference in the current camera: the camera moved by t, points by -t.
    np.testing.assert_allclose(result.T_cur_ref[:3, 3], -t, atol=0.05 * abs(t[0]))
    assert pose_delta(np.eye(4), result.T_cur_ref)[1] < 1e-5
    assert result.photometric > 1000 and result.geometric > 1000


def test_a_plane_pyramid_has_unit_normals_facing_the_camera():
    rgb, depth = _plane_image(0.0, 0.0, z=1.3)
    pyr = _pyr(rgb, depth)
    assert pyr[0].geo is None  # the point-to-plane term is taken at level 1
    geo = pyr[1].geo
    normals = geo[2:-2, 2:-2, 3:]
    np.testing.assert_allclose(normals.reshape(-1, 3) - [0.0, 0.0, -1.0], 0.0, atol=1e-5)
    np.testing.assert_allclose(geo[2:-2, 2:-2, 2], 1.3, atol=1e-6)
    np.testing.assert_allclose(pyr[1].K[0, 0], K[0, 0] / 2)


def test_masked_levels_keep_depth_only_inside_the_mask():
    pyr = _pyr(*_plane_image(0.0, 0.0))
    mask = np.zeros((240, 320), bool)
    mask[40:121, 60:201] = True
    out = photo_plane.masked(pyr, mask)
    assert np.array_equal(out[0].depth > 0, mask)
    # At the coarser level a block counts only when all of it is inside.
    coarse = out[1].depth > 0
    assert coarse[20:60, 30:100].all() and coarse.sum() == 40 * 70
    assert out[0].photo is pyr[0].photo  # intensities untouched


@pytest.fixture(scope="module")
def rendered():
    with open_sequence(SEQUENCES_DIR / "moving_camera.mcap") as seq:
        return [seq[i] for i in range(3)]


def test_a_rendered_motion_is_recovered_to_a_fraction_of_a_millimetre(rendered):
    a, b = rendered[0], rendered[2]
    T_true = inv_T(b.ground_truth.T_world_cam) @ a.ground_truth.T_world_cam  # noqa: N806
    guess = T_true @ make_T(t=[0.004, -0.003, 0.003])
    ia = dense_image(a, CFG.dense_stride, CFG.dense_depth_edge_m)
    ib = dense_image(b, CFG.dense_stride, CFG.dense_depth_edge_m)
    args = (levels(ia, CFG), levels(ib, CFG), guess, SIGMA, CFG.dense_iterations, 0.03)
    result = photo_plane.align(*args)
    assert result is not None
    t_err, r_err = pose_delta(T_true, result.T_cur_ref)
    assert t_err < 0.0005 and np.degrees(r_err) < 0.02, (t_err, np.degrees(r_err))
    # Deterministic: the same inputs give the same pose, bit for bit.
    assert np.array_equal(photo_plane.align(*args).T_cur_ref, result.T_cur_ref)
    # Either term alone still aligns; together they are at least as good as the worse one.
    for weight in (0.0, 100.0):
        alone = photo_plane.align(*args, photometric_weight=weight)
        assert alone is not None and pose_delta(T_true, alone.T_cur_ref)[0] < 0.002


def test_no_overlap_or_too_few_pixels_is_no_result(rendered):
    ia = dense_image(rendered[0], CFG.dense_stride, CFG.dense_depth_edge_m)
    pyr = levels(ia, CFG)
    away = make_T(t=[0.0, 0.0, -5.0])  # every point behind the camera
    assert photo_plane.align(pyr, pyr, away, SIGMA, 5, 0.03) is None
    empty = photo_plane.masked(pyr, np.zeros(ia.depth.shape, bool))
    assert photo_plane.align(empty, pyr, np.eye(4), SIGMA, 5, 0.03) is None
