"""The structured-light sensor noise model against its own published statistics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError
from gtsam_ip.sim.noise import NoiseConfig, SensorNoise
from gtsam_ip.types import FETCH_HEAD_CAMERA

F = FETCH_HEAD_CAMERA.fx


def _noise(**overrides) -> SensorNoise:
    return SensorNoise(NoiseConfig(**overrides), F)


def _plane(z: float, shape=(300, 300)) -> np.ndarray:
    return np.full(shape, z, dtype=np.float32)


@pytest.mark.parametrize("z", [0.8, 2.0])
def test_axial_noise_matches_model_std_and_is_unbiased(z):
    noise = _noise()
    out = noise.apply_depth(_plane(z), np.random.default_rng(7))
    err = out[np.isfinite(out)].astype(np.float64) - z
    assert err.size > 0.99 * 300 * 300 - 300  # only the random dropout is missing
    expected = float(noise.axial_sigma(z))
    # Nguyen et al.: sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2 m, quantisation included.
    assert expected == pytest.approx(0.0012 + 0.0019 * (z - 0.4) ** 2)
    assert err.std() == pytest.approx(expected, rel=0.2)
    assert abs(err.mean()) < 0.5e-3


def test_noise_grows_with_distance():
    noise = _noise()
    stds = []
    for z in (0.6, 1.2, 2.4):
        out = noise.apply_depth(_plane(z), np.random.default_rng(3))
        stds.append(np.nanstd(out))
    assert stds[0] < stds[1] < stds[2]
    assert stds[2] > 5 * stds[0]


def test_quantised_depth_sits_on_disparity_levels():
    noise = _noise()
    z = 1.5
    out = noise.apply_depth(_plane(z), np.random.default_rng(0))
    levels = np.unique(out[np.isfinite(out)]).astype(np.float64)
    assert levels.size >= 3  # noise spreads the plane over several levels
    fb = F * NoiseConfig().baseline_m
    n = 8.0 * fb / levels  # 1/8-pixel disparity units
    np.testing.assert_allclose(n, np.rint(n), atol=1e-3)
    spacing = np.diff(levels)
    near = np.abs(levels[:-1] - z) < 0.03
    np.testing.assert_allclose(spacing[near], noise.quantisation_step(z), rtol=0.05)
    assert noise.quantisation_step(z) == pytest.approx(z**2 / (8 * fb))


def test_noise_free_ramp_becomes_a_staircase_with_quadratic_steps():
    noise = _noise(sigma_a_m=0.0, sigma_b_per_m=0.0, dropout_fraction=0.0, edge_jump_rel=0.0)
    for z0 in (0.7, 2.5):
        ramp = np.linspace(z0, z0 + 0.1, 4000, dtype=np.float32).reshape(40, 100)
        out = noise.apply_depth(ramp, np.random.default_rng(0))
        levels = np.unique(out)
        assert np.all(np.abs(out - ramp) <= noise.quantisation_step(z0 + 0.1) / 2 + 1e-6)
        step = np.median(np.diff(levels))
        assert step == pytest.approx(noise.quantisation_step(z0 + 0.05), rel=0.1)


def test_step_edge_pixels_are_invalidated():
    noise = _noise(shadow=False, edge_dilation_prob=0.0, dropout_fraction=0.0)
    depth = np.full((60, 80), 1.0, dtype=np.float32)
    depth[:, 40:] = 1.3
    out = noise.apply_depth(depth, np.random.default_rng(0))
    assert np.all(np.isnan(out[:, 39:41]))
    assert np.all(np.isfinite(out[:, :39]))
    assert np.all(np.isfinite(out[:, 41:]))


def test_small_slopes_keep_their_depth():
    noise = _noise(shadow=False, dropout_fraction=0.0)
    v = np.arange(120, dtype=np.float32)[:, None]
    tilted = np.repeat(0.9 + 0.004 * v, 100, axis=1)  # ~65 deg incidence at 554 px focal
    assert np.isfinite(noise.apply_depth(tilted, np.random.default_rng(0))).all()


def test_edge_rim_is_dropped_at_random():
    noise = _noise(shadow=False, edge_dilation_prob=0.5, dropout_fraction=0.0)
    depth = np.full((200, 80), 1.0, dtype=np.float32)
    depth[:, 40:] = 1.3
    out = noise.apply_depth(depth, np.random.default_rng(0))
    rim = np.isnan(out[:, [38, 41]]).mean()
    assert 0.4 < rim < 0.6
    assert np.isfinite(out[:, :38]).all() and np.isfinite(out[:, 42:]).all()


@pytest.mark.parametrize("side", ["right", "left"])
def test_projector_shadow_falls_beside_occluders(side):
    noise = _noise(edge_dilation_prob=0.0, dropout_fraction=0.0, projector_side=side)
    depth = np.full((40, 200), 1.0, dtype=np.float32)
    depth[:, 90:110] = 0.7  # a post in front of a wall
    out = noise.apply_depth(depth, np.random.default_rng(0))
    fb = F * NoiseConfig().baseline_m
    width = fb * (1 / 0.7 - 1 / 1.0)  # disparity gap = shadow width in pixels, ~18 px
    w_lo, w_hi = int(np.floor(width - 0.5)) - 1, int(np.ceil(width)) + 1
    shadow_cols = np.isnan(out).all(axis=0)
    if side == "right":  # projector at +x: the shadow is on the occluder's left
        assert shadow_cols[90 - w_lo : 90].all()
        assert not shadow_cols[: 90 - w_hi].any()
        assert not shadow_cols[111:].any()  # only the 1-pixel edge rim on the lit side
    else:
        assert shadow_cols[110 : 110 + w_lo].all()
        assert not shadow_cols[110 + w_hi :].any()
        assert not shadow_cols[:89].any()
    assert np.isfinite(out[:, 91:109]).all()  # the occluder itself is measured


def test_out_of_range_is_invalid():
    noise = _noise()
    rng = np.random.default_rng(0)
    assert np.isnan(noise.apply_depth(_plane(0.3, (50, 50)), rng)).all()
    assert np.isnan(noise.apply_depth(_plane(4.0, (50, 50)), rng)).all()
    assert np.isfinite(noise.apply_depth(_plane(1.0, (50, 50)), rng)).mean() > 0.98
    narrow = _noise(min_range_m=1.0, max_range_m=1.5)
    assert np.isnan(narrow.apply_depth(_plane(0.9, (50, 50)), rng)).all()


def test_invalid_input_stays_invalid():
    noise = _noise(edge_jump_rel=0.0, shadow=False, dropout_fraction=0.0)
    rng = np.random.default_rng(1)
    depth = _plane(1.0, (100, 100))
    holes = rng.random(depth.shape) < 0.1
    depth[holes] = np.nan
    depth[0, :5] = [0.0, -1.0, np.inf, -np.inf, np.nan]
    out = noise.apply_depth(depth, rng)
    assert out.dtype == np.float32
    assert np.isnan(out[holes]).all()
    assert np.isnan(out[0, :5]).all()
    assert np.isfinite(out[~holes & (np.arange(100) >= 5)[None, :]]).all()


def test_disabled_is_identity_and_copies():
    noise = _noise(enabled=False)
    rng = np.random.default_rng(0)
    depth = _plane(1.0, (20, 30))
    depth[3, 4] = np.nan
    out = noise.apply_depth(depth, rng)
    np.testing.assert_array_equal(out, depth)
    assert out is not depth and not np.shares_memory(out, depth)
    rgb = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    out_rgb = noise.apply_rgb(rgb, rng)
    np.testing.assert_array_equal(out_rgb, rgb)
    assert not np.shares_memory(out_rgb, rgb)


def test_same_seed_same_output_other_seed_differs():
    noise = _noise()
    v = np.arange(120, dtype=np.float32)[:, None]
    depth = np.repeat(0.8 + 0.002 * v, 160, axis=1)
    depth[40:80, 60:100] -= 0.2
    rgb = np.full((120, 160, 3), 128, dtype=np.uint8)

    def run(seed):
        rng = np.random.default_rng(seed)
        return noise.apply_depth(depth, rng), noise.apply_rgb(rgb, rng)

    d1, c1 = run(5)
    d2, c2 = run(5)
    d3, c3 = run(6)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(c1, c2)
    assert not np.array_equal(d1, d3, equal_nan=True)
    assert not np.array_equal(c1, c3)


def test_rgb_noise_has_configured_sigma_and_is_clipped():
    noise = _noise(rgb_sigma=3.0)
    rng = np.random.default_rng(0)
    grey = np.full((200, 200, 3), 100, dtype=np.uint8)
    out = noise.apply_rgb(grey, rng)
    assert out.dtype == np.uint8
    diff = out.astype(float) - 100
    # rounding a N(0, 3^2) adds ~1/12 of variance
    assert diff.std() == pytest.approx(np.sqrt(9 + 1 / 12), rel=0.03)
    assert abs(diff.mean()) < 0.05
    assert not np.array_equal(out[..., 0], out[..., 1])  # channels independent
    dark = noise.apply_rgb(np.zeros((50, 50, 3), np.uint8), rng)
    bright = noise.apply_rgb(np.full((50, 50, 3), 255, np.uint8), rng)
    assert dark.min() == 0 and dark.max() > 0
    assert bright.max() == 255 and bright.min() < 255


def test_config_validation_and_description():
    with pytest.raises(ConfigError, match="min_range_m"):
        NoiseConfig(min_range_m=2.0, max_range_m=1.0)
    with pytest.raises(ConfigError, match="subpixel_steps"):
        NoiseConfig(subpixel_steps=-1)
    with pytest.raises(ConfigError, match="projector_side"):
        NoiseConfig(projector_side="up")
    with pytest.raises(ConfigError, match="unknown"):
        NoiseConfig.from_dict({"sigma": 1.0})
    with pytest.raises(ConfigError, match="focal_px"):
        SensorNoise(NoiseConfig(), 0.0)
    cfg = NoiseConfig.from_dict({"rgb_sigma": 1, "enabled": False})
    assert cfg.rgb_sigma == 1.0 and cfg.enabled is False
    desc = json.loads(json.dumps(_noise().describe()))
    assert desc["enabled"] is True
    assert desc["parameters"] == NoiseConfig().to_dict()
    assert desc["focal_px"] == F
    assert any("Nguyen" in s for s in desc["sources"])


def test_bad_shapes_are_rejected():
    noise = _noise()
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="depth"):
        noise.apply_depth(np.ones(10, np.float32), rng)
    with pytest.raises(ValueError, match="rgb"):
        noise.apply_rgb(np.ones((4, 4), np.uint8), rng)
