"""Final refinement of the non-keyframe poses of a map on its final landmarks.

After the last optimisation every non-keyframe pose is solved again on its own registration
inliers against the final landmark estimate, so that all frames of a map refer to one
landmark estimate. A frame's inliers are kept per map (a few kB per frame); after a split
the children inherit them and use the inliers whose landmarks they still hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.config import RegistrationConfig
from gtsam_ip.registration.ransac import refine_on_inliers
from gtsam_ip.registration.types import RegistrationResult


@dataclass
class FrameInliers:
    """A frame's registration inliers against one map."""

    p_cam: np.ndarray  # (I, 3) inlier point measurements
    point_landmarks: np.ndarray  # (I,) their landmark ids
    planes_cam: np.ndarray  # (Q, 4) inlier plane measurements
    plane_landmarks: np.ndarray  # (Q,) their plane landmark ids
    focal_px: float

    @classmethod
    def of(cls, meas: FrameMeasurements, reg: RegistrationResult) -> FrameInliers:
        planes = [meas.planes[int(i)].plane_cam for i in reg.inlier_planes]
        return cls(
            p_cam=meas.points.p_cam[reg.inlier_points].copy(),
            point_landmarks=np.asarray(reg.inlier_point_landmarks, dtype=np.int64).copy(),
            planes_cam=np.array(planes, dtype=float).reshape(-1, 4),
            plane_landmarks=np.asarray(reg.inlier_plane_landmarks, dtype=np.int64).copy(),
            focal_px=0.5 * (meas.intrinsics.fx + meas.intrinsics.fy),
        )


def refine_frames(
    m: ObjectMap,
    inliers: dict[int, tuple[int, FrameInliers]],
    config: RegistrationConfig,
    min_inliers: int,
) -> int:
    """Re-solve the recorded non-keyframe poses of ``m`` on their inliers; returns how many.

    A frame keeps its pose when its inliers that still observe landmarks of ``m`` score
    below ``min_inliers`` (points + ``plane_score_weight`` x planes, as registration scores).
    """
    view = m.landmarks()
    point_row = {int(j): i for i, j in enumerate(view.point_ids)}
    plane_row = {int(j): i for i, j in enumerate(view.plane_ids)}
    T_now = {i: T for i, _, T in m.trajectory()}  # noqa: N806
    keyframe_frames = {kf.frame_index for kf in m.keyframes}
    refined = 0
    for frame_index, (ts, inl) in sorted(inliers.items()):
        if frame_index not in T_now or frame_index in keyframe_frames:
            continue
        keep = [k for k, j in enumerate(inl.point_landmarks) if int(j) in point_row]
        pl_keep = [k for k, j in enumerate(inl.plane_landmarks) if int(j) in plane_row]
        if len(keep) + config.plane_score_weight * len(pl_keep) < min_inliers:
            continue
        rows = [point_row[int(inl.point_landmarks[k])] for k in keep]
        planes_map = view.planes_map[[plane_row[int(inl.plane_landmarks[k])] for k in pl_keep]]
        planes_cam = inl.planes_cam[pl_keep]
        T0 = T_now[frame_index]  # noqa: N806
        # Align plane signs under the current pose (registration may match either side).
        if len(planes_cam):
            flip = np.einsum("ij,nj,ni->n", T0[:3, :3], planes_cam[:, :3], planes_map[:, :3])
            planes_map = planes_map * np.where(flip < 0, -1.0, 1.0)[:, None]
        T = refine_on_inliers(  # noqa: N806
            T0,
            inl.p_cam[keep],
            view.p_map[rows],
            planes_cam,
            planes_map,
            config,
            inl.focal_px,
        )
        if T is not None:
            m.record_frame(frame_index, ts, T)
            refined += 1
    return refined


def replay_fusion(
    m: ObjectMap,
    links: dict[int, tuple[int, np.ndarray, float]],
    sigma_dense_m: float,
) -> int:
    """Run the dense fusion again over the map's final poses; returns the frames changed.

    ``links[frame] = (reference frame, T_ref_cur, sparse sigma)`` are the dense steps the
    frame loop measured (:mod:`gtsam_ip.registration.dense`); the final sparse poses (the
    optimised keyframes, the refined frames) take the place of the per-frame ones, so that
    every frame's pose rests on the final landmarks and the dense chain between frames.
    """
    from gtsam_ip.registration.dense import fuse

    traj = m.trajectory()
    out: dict[int, np.ndarray] = {}
    changed = 0
    for i, ts, T in traj:  # noqa: N806 - in frame order
        link = links.get(i)
        if link is not None and link[0] in out:
            ref, T_ref_cur, sigma = link  # noqa: N806
            out[i] = fuse(out[ref] @ T_ref_cur, T, sigma, sigma_dense_m)
            m.record_frame(i, ts, out[i])
            changed += 1
        else:
            out[i] = T
    return changed
