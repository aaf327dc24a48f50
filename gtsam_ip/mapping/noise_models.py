"""Named noise models of the map's factors and the depth-dependent point noise.

Point observations are GTSAM ``GenericStereoFactor3D`` factors on a *virtual* stereo
measurement ``(uL, uR, v) = (u, u - fx b / z, v)``, as ORB-SLAM2 does for RGB-D, rather
than ``BearingRangeFactor3D``. Why: an RGB-D point is measured as a pixel plus a depth,
and the virtual stereo triple is a linear function of (u, v, 1/z), so the sensor's own
error model (pixel noise on u, v; axial noise on z) propagates exactly, to first order, into
a 3x3 covariance of the triple (:func:`stereo_covariance`); bearing-range would need the
pixel noise mapped onto the unit sphere and the depth noise onto the range, an extra
approximation that couples the axes. The covariance is full, not isotropic (api_notes: an
isotropic model doubled the landmark error), and the virtual baseline cancels out to first
order.

Depth noise follows Nguyen et al. (3DIMPVT 2012) for PrimeSense-like sensors:
``sigma_z(z) = a + b (z - z0)^2`` with a = 1.2 mm, b = 1.9 mm/m^2, z0 = 0.4 m.
"""

from __future__ import annotations

import gtsam
import numpy as np

from gtsam_ip.depth_model import axial_sigma_m
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.types import Intrinsics


def depth_sigma_m(z: np.ndarray | float, config: MapConfig) -> np.ndarray | float:
    """Axial depth sigma (m) at depth ``z`` (m) in the camera frame; ``z`` may be an array."""
    return axial_sigma_m(
        z, config.depth_sigma_a_m, config.depth_sigma_b_per_m, config.depth_sigma_z0_m
    )


def stereo_calibration(intrinsics: Intrinsics, config: MapConfig) -> gtsam.Cal3_S2Stereo:
    """The virtual stereo rig of a camera: its pinhole intrinsics plus the virtual baseline."""
    return gtsam.Cal3_S2Stereo(
        intrinsics.fx, intrinsics.fy, 0.0, intrinsics.cx, intrinsics.cy, config.virtual_baseline_m
    )


def stereo_measurement(p_cam: np.ndarray, intrinsics: Intrinsics, baseline_m: float) -> np.ndarray:
    """``(N, 3)`` virtual stereo triples ``(uL, uR, v)`` of ``(N, 3)`` camera-frame points.

    The pixel is the projection of ``p_cam`` (not the keypoint's ``uv``), so the factor's
    measurement and the landmark's initial position agree exactly.
    """
    p_cam = np.atleast_2d(np.asarray(p_cam, dtype=float))
    z = p_cam[:, 2]
    u = intrinsics.fx * p_cam[:, 0] / z + intrinsics.cx
    v = intrinsics.fy * p_cam[:, 1] / z + intrinsics.cy
    return np.stack([u, u - intrinsics.fx * baseline_m / z, v], axis=1)


def stereo_covariance(z: float, fx: float, config: MapConfig) -> np.ndarray:
    """3x3 covariance (px^2) of a virtual stereo triple of a point at depth ``z`` (m).

    ``uL = u`` and ``v`` carry the pixel noise; ``uR = u - fx b / z`` carries the same pixel
    noise (hence the uL-uR covariance) plus the depth noise through d uR / d z = fx b / z^2.
    """
    s2 = config.pixel_sigma_px**2
    disparity_sigma = fx * config.virtual_baseline_m * depth_sigma_m(z, config) / z**2
    return np.array([[s2, s2, 0.0], [s2, s2 + disparity_sigma**2, 0.0], [0.0, 0.0, s2]])


def robust_gaussian(covariance: np.ndarray, huber_k: float) -> gtsam.noiseModel.Base:
    """A full Gaussian noise model, Huber-wrapped when ``huber_k > 0`` (point observations)."""
    base = gtsam.noiseModel.Gaussian.Covariance(np.asarray(covariance, dtype=float))
    if huber_k <= 0.0:
        return base
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(huber_k), base)


def point_covariance_cam(
    p_cam: np.ndarray, intrinsics: Intrinsics, config: MapConfig
) -> np.ndarray:
    """3x3 covariance (m^2) of a back-projected point ``p_cam``: the model the factor encodes.

    Back-projection ``(u, v, z) -> (z (u - cx) / fx, z (v - cy) / fy, z)`` with independent
    pixel noise on u, v and ``sigma_z(z)`` on z, propagated to first order.
    """
    x, y, z = np.asarray(p_cam, dtype=float)
    A = np.array(  # noqa: N806 - Jacobian d(x, y, z) / d(u, v, z)
        [[z / intrinsics.fx, 0.0, x / z], [0.0, z / intrinsics.fy, y / z], [0.0, 0.0, 1.0]]
    )
    S = np.diag([config.pixel_sigma_px**2, config.pixel_sigma_px**2, depth_sigma_m(z, config) ** 2])  # noqa: N806
    return A @ S @ A.T


def plane_sigmas(config: MapConfig) -> np.ndarray:
    """Sigmas of an OrientedPlane3Factor residual: (normal, normal) in rad, offset in m."""
    return np.array(
        [
            config.plane_sigma_normal_rad,
            config.plane_sigma_normal_rad,
            config.plane_sigma_distance_m,
        ]
    )


def diagonal_noise(sigmas: np.ndarray) -> gtsam.noiseModel.Diagonal:
    """Diagonal noise: plane observations (GTSAM takes no robust kernel on them: gate
    instead) and pose priors (rad x3, then m x3)."""
    return gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigmas, dtype=float))
