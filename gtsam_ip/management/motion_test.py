"""Is a group's own motion different from its map's, beyond what both estimates allow?

A split divides a map because some of its segments moved differently from the rest. On a
hand-held camera's frames (blur, depth noise, colour-depth offsets) a segment registered on
its own few correspondences lands centimetres away from the map's motion without having
moved. Two tests guard the split, both recorded in ``events.jsonl``:

- **significance** (:func:`motion_chi2`): the difference ``d = Log(inv(T_map) T_group)`` of
  the two registrations of the frame is tested against the uncertainty of both: each pose's
  marginal covariance from GTSAM (:func:`pose_covariance`: a graph of the pose, its inlier
  landmarks held by their marginals in the map's graph, and the frame's virtual-stereo
  observations with the map's own noise model, its covariance scaled up by the
  observations' a-posteriori variance factor when they scatter more than the model says),
  ``chi2 = d^T (S_group + Ad S_map Ad^T)^-1 d`` on 6 degrees of freedom at
  ``split_confidence``;
- **dense confirmation** (:func:`dense_confirmation`): the group's pixels, moved into the
  map's latest frame, must agree better at the group's own motion than at the map's, by
  ``split_confirm_margin`` (:mod:`gtsam_ip.management.evidence`), or, as well in depth
  (a plane sliding along itself, the table when the map followed a pushed box), clearly
  better in intensity (``split_confirm_intensity_ratio``; only where the camera held still
  between the two frames by the group's motion, ``still_camera_m`` / ``_rad``). A group
  that disagrees at the map's motion but even more at its own has not shown a motion of its
  own: the map's pose of the frame is off.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X
from scipy.special import chdtri

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.geometry import inv_T, pose_delta
from gtsam_ip.management.config import ManagementConfig
from gtsam_ip.management.evidence import MotionFit, agreement
from gtsam_ip.mapping import noise_models
from gtsam_ip.mapping.factors import pose3
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.dense import DenseImage, DepthSigma
from gtsam_ip.registration.types import RegistrationResult


def pose_covariance(
    m: ObjectMap, meas: FrameMeasurements, reg: RegistrationResult
) -> np.ndarray | None:
    """The 6x6 marginal covariance (GTSAM's Pose3 tangent: rotation, then translation) of
    ``reg.T_map_cam`` given its point inliers and the map's landmark marginals (module
    docstring); None with fewer than three point inliers."""
    idx = np.asarray(reg.inlier_points, dtype=np.int64)
    lms = np.asarray(reg.inlier_point_landmarks, dtype=np.int64)
    if len(idx) < 3:
        return None
    cfg = m.config
    view = m.landmarks()
    row = {int(j): i for i, j in enumerate(view.point_ids)}
    graph = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    pose = pose3(reg.T_map_cam)
    values.insert(X(0), pose)
    cal = noise_models.stereo_calibration(meas.intrinsics, cfg)
    p_cam = meas.points.p_cam[idx]
    stereo = noise_models.stereo_measurement(p_cam, meas.intrinsics, cfg.virtual_baseline_m)
    measurement_factors = []
    seen: set[int] = set()
    for k, j in enumerate(lms.tolist()):
        if j in seen or int(j) not in row:
            continue
        seen.add(j)
        key = L(int(j))
        values.insert(key, np.asarray(view.p_map[row[int(j)]], dtype=float))
        graph.add(
            gtsam.PriorFactorPoint3(
                key,
                np.asarray(view.p_map[row[int(j)]], dtype=float),
                gtsam.noiseModel.Gaussian.Covariance(m.landmark_covariance(int(j))),
            )
        )
        noise = gtsam.noiseModel.Gaussian.Covariance(
            noise_models.stereo_covariance(float(p_cam[k, 2]), meas.intrinsics.fx, cfg)
        )
        f = gtsam.GenericStereoFactor3D(gtsam.StereoPoint2(*stereo[k]), noise, X(0), key, cal)
        graph.add(f)
        measurement_factors.append(f)
    n = len(measurement_factors)
    if n < 3:
        return None
    try:
        cov = gtsam.Marginals(graph, values).marginalCovariance(X(0))
    except RuntimeError:  # indeterminate: degenerate inliers
        return None
    # The observations' scatter against the model: on real frames they scatter more
    # (blur, colour-depth offsets), and the pose is that much less certain.
    whitened = 2.0 * sum(f.error(values) for f in measurement_factors)
    dof = max(3 * n - 6, 1)
    return cov * max(1.0, whitened / dof)


def motion_chi2(
    T_map: np.ndarray,  # noqa: N803
    cov_map: np.ndarray,
    T_group: np.ndarray,  # noqa: N803
    cov_group: np.ndarray,
) -> float:
    """``d^T S^-1 d`` of the difference of two poses of one camera (module docstring),
    covariances in GTSAM's Pose3 tangent (right perturbations)."""
    a, b = pose3(T_map), pose3(T_group)
    D = a.between(b)  # noqa: N806 - inv(T_map) T_group
    d = gtsam.Pose3.Logmap(D)
    ad = D.inverse().AdjointMap()
    S = np.asarray(cov_group) + ad @ np.asarray(cov_map) @ ad.T  # noqa: N806
    try:
        return float(d @ np.linalg.solve(S, d))
    except np.linalg.LinAlgError:
        return float("inf")


def chi2_threshold(confidence: float, dof: int = 6) -> float:
    """The ``confidence`` quantile of chi-square with ``dof`` degrees of freedom."""
    return float(chdtri(dof, 1.0 - confidence))


@dataclass(frozen=True)
class Confirmation:
    """The dense confirmation of a group's split (module docstring)."""

    confirmed: bool | None  # None: the reference tells too little about the group
    at_map: MotionFit  # the group's pixels at the map's motion
    at_group: MotionFit  # ... at its own
    by: str | None = None  # "depth" or "intensity"

    def explained_at_map(self, config: ManagementConfig) -> bool:
        """Not confirmed, and no test would confirm it even with the camera held still: the
        map's motion explains the group's depth on at least ``dense_registered_fraction``
        of it and at least as well as the group's own motion, and the intensity test (the
        group's own motion fitting within ``split_confirm_intensity_ratio`` of the map's)
        would not pass either. (A self-similar texture's keypoints matched a tile off: the
        group's own motion is that tile, which depth cannot see.)"""
        at_map, at_group = self.at_map, self.at_group
        gain = at_group.depth.agree_fraction - at_map.depth.agree_fraction
        ph_map, ph_group = at_map.photometric, at_group.photometric
        by_intensity = (
            gain > -config.split_confirm_margin
            and ph_map is not None
            and ph_group is not None
            and ph_group < ph_map  # (not a tie: both fitting perfectly tell nothing)
            and ph_group <= config.split_confirm_intensity_ratio * ph_map
        )
        return (
            self.confirmed is False
            and at_map.depth.agree_fraction >= config.dense_registered_fraction
            and gain <= 0.0
            and not by_intensity
        )

    def to_dict(self) -> dict:
        def grey(fit: MotionFit):
            return None if fit.photometric is None else round(255 * fit.photometric, 2)

        return {
            "confirmed": self.confirmed,
            "by": self.by,
            "agree_at_map": round(self.at_map.depth.agree_fraction, 3),
            "agree_at_group": round(self.at_group.depth.agree_fraction, 3),
            "grey_at_map": grey(self.at_map),
            "grey_at_group": grey(self.at_group),
            "informed": self.at_map.depth.informed,
        }


def dense_confirmation(
    meas: FrameMeasurements,
    cur: DenseImage,
    ref: DenseImage,
    T_map_ref: np.ndarray,  # noqa: N803 - the reference frame's pose in the map
    T_map_cam: np.ndarray,  # noqa: N803 - the map's (dominant) pose of the frame
    T_group_cam: np.ndarray,  # noqa: N803 - the group's own
    segments: list[int],
    config: ManagementConfig,
    depth_sigma: DepthSigma,
    pixels_per_sample: int,
    camera_known: bool = False,
) -> Confirmation:
    """Whether the group's pixels say it moved (module docstring); ``camera_known``: the
    frame's pose comes from the robot's kinematics (intensity counts however it moved)."""
    at_map = agreement(meas, cur, ref, inv_T(T_map_cam) @ T_map_ref, segments, config, depth_sigma)
    at_group = agreement(
        meas, cur, ref, inv_T(T_group_cam) @ T_map_ref, segments, config, depth_sigma
    )
    if at_map.depth.informed * pixels_per_sample < config.evidence_min_pixels:
        return Confirmation(None, at_map, at_group)
    gain = at_group.depth.agree_fraction - at_map.depth.agree_fraction
    if gain >= config.split_confirm_margin:
        return Confirmation(True, at_map, at_group, "depth")
    ph_map, ph_group = at_map.photometric, at_group.photometric
    # Intensities compare only where the camera held still (by the group's own account):
    # a moving real camera's colour images blur and shear (rolling shutter), and a segment's
    # intensities then fit some other motion better (measured on TUM fr1_rpy's fast part).
    still_t, still_r = pose_delta(T_map_ref, T_group_cam)
    still = camera_known or (
        still_t <= config.still_camera_m and still_r <= config.still_camera_rad
    )
    if (
        still
        and gain > -config.split_confirm_margin
        and ph_map is not None
        and ph_group is not None
        and ph_group <= config.split_confirm_intensity_ratio * ph_map
    ):
        return Confirmation(True, at_map, at_group, "intensity")
    return Confirmation(False, at_map, at_group)
