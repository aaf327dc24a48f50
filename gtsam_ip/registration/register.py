"""Frame-to-map registration entry points (method.md, "Registration", eq. 1).

:func:`register_frame` is frame-based registration: every point match of the frame's
non-ignored segments and every (frame plane, map plane) pair go into one RANSAC,
which gives the dominant motion ``T_map_cam``. :func:`register_segment` is the
segment-based step of multi-group registration: the same on one segment's
correspondences only, which gives that segment's own motion.

Both return a :class:`~gtsam_ip.registration.types.RegistrationResult` holding the
inlier set I, the matched set J (appearance only: every point measurement of the
frame that passed the ratio test, whatever its segment) and per-segment counts for
every segment of the frame, failures included (J does not depend on the pose).
Poor data gives a failed result with a reason, never an exception.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from gtsam_ip.errors import InputError
from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.registration.config import DEFAULT_CONFIG, RegistrationConfig
from gtsam_ip.registration.matching import PointMatches, match_descriptors
from gtsam_ip.registration.ransac import Correspondences, pose_inliers, ransac_register
from gtsam_ip.registration.types import (
    LandmarkView,
    MotionGate,
    PosePrior,
    RegistrationResult,
    SegmentCounts,
)

log = logging.getLogger(__name__)


def _check_view(view: LandmarkView) -> None:
    """Reject a malformed LandmarkView with a message naming the array."""
    L, K = len(view.point_ids), len(view.descriptors)
    problems = []
    if view.p_map.reshape(-1, 3).shape[0] != L:
        problems.append(f"p_map has {view.p_map.shape} rows for {L} point_ids")
    if K and view.descriptors.ndim != 2:
        problems.append(f"descriptors have shape {view.descriptors.shape}")
    if len(view.descriptor_owner) != K:
        problems.append(
            f"descriptor_owner has {len(view.descriptor_owner)} entries for {K} descriptors"
        )
    elif K and (view.descriptor_owner.min() < 0 or view.descriptor_owner.max() >= L):
        problems.append(f"descriptor_owner holds rows outside 0..{L - 1}")
    if view.planes_map.reshape(-1, 4).shape[0] != len(view.plane_ids):
        problems.append(
            f"planes_map has {view.planes_map.shape} for {len(view.plane_ids)} plane_ids"
        )
    if problems:
        raise InputError(None, "LandmarkView: " + "; ".join(problems))


def match_frame(
    meas: FrameMeasurements, view: LandmarkView, config: RegistrationConfig = DEFAULT_CONFIG
) -> PointMatches:
    """Ratio-test matches of all the frame's point measurements to the map's landmarks."""
    _check_view(view)
    desc = meas.points.descriptors
    if len(desc) and view.descriptors.size and desc.shape[1] != view.descriptors.shape[1]:
        raise InputError(
            None,
            f"frame {meas.frame_index}: descriptors of length "
            f"{desc.shape[1]} cannot match the map's {view.descriptors.shape[1]}",
        )
    return match_descriptors(desc, view.descriptors, view.descriptor_owner, config, view.cache)


def register_frame(
    meas: FrameMeasurements,
    view: LandmarkView,
    config: RegistrationConfig = DEFAULT_CONFIG,
    *,
    seed: int = 0,
    T_map_cam_guess: np.ndarray | None = None,
    matches: PointMatches | None = None,
    prior: PosePrior | MotionGate | None = None,
) -> RegistrationResult:
    """Frame-based registration of ``meas`` to the map ``view``: the dominant motion.

    Uses the points and planes of the non-ignored segments. ``T_map_cam_guess`` (e.g. the
    previous pose) is scored as an extra hypothesis; ``matches`` from :func:`match_frame`
    avoids matching again; ``prior`` (the robot's kinematics) bounds the hypotheses
    (:func:`~gtsam_ip.registration.ransac.ransac_register`).
    """
    active = {s.id for s in meas.segments if not s.ignored}
    planes = [i for i, pl in enumerate(meas.planes) if pl.segment in active]
    return _register(
        meas,
        view,
        config,
        seed,
        T_map_cam_guess,
        matches,
        lambda seg: np.isin(seg, list(active)),
        planes,
        "frame",
        prior,
    )


def register_segment(
    meas: FrameMeasurements,
    view: LandmarkView,
    segment_id: int,
    config: RegistrationConfig = DEFAULT_CONFIG,
    *,
    seed: int = 0,
    matches: PointMatches | None = None,
    T_map_cam_guess: np.ndarray | None = None,
) -> RegistrationResult:
    """Segment-based registration: ``segment_id``'s own points and plane against the map.

    The inlier set I holds only that segment's measurements; J and the per-segment
    counts still cover the whole frame. Raises InputError for an unknown segment id.
    """
    return register_segments(
        meas,
        view,
        [segment_id],
        config,
        seed=seed,
        matches=matches,
        T_map_cam_guess=T_map_cam_guess,
    )


def register_segments(
    meas: FrameMeasurements,
    view: LandmarkView,
    segment_ids: list[int] | tuple[int, ...] | set[int],
    config: RegistrationConfig = DEFAULT_CONFIG,
    *,
    seed: int = 0,
    matches: PointMatches | None = None,
    T_map_cam_guess: np.ndarray | None = None,
) -> RegistrationResult:
    """:func:`register_segment` on the union of several segments (one rigid motion)."""
    wanted = sorted({int(s) for s in segment_ids})
    known = {s.id for s in meas.segments}
    unknown = [s for s in wanted if s not in known]
    if not wanted:
        raise InputError(None, f"frame {meas.frame_index}: no segment given")
    if unknown:
        raise InputError(
            None,
            f"frame {meas.frame_index}: no segment with id "
            f"{', '.join(map(str, unknown))} (segments: {sorted(known)})",
        )
    planes = [i for i, pl in enumerate(meas.planes) if pl.segment in wanted]
    scope = f"segment {wanted[0]}" if len(wanted) == 1 else f"segments {wanted}"
    return _register(
        meas,
        view,
        config,
        seed,
        T_map_cam_guess,
        matches,
        lambda seg: np.isin(seg, wanted),
        planes,
        scope,
    )


def register_at_pose(
    meas: FrameMeasurements,
    view: LandmarkView,
    T_map_cam: np.ndarray,  # noqa: N803
    config: RegistrationConfig = DEFAULT_CONFIG,
    *,
    matches: PointMatches | None = None,
    segment_ids: list[int] | set[int] | None = None,
) -> RegistrationResult:
    """The frame's inliers against the map at a given pose ``T_map_cam`` (kept as it is, no
    refinement): what frame-based registration would return had its hypothesis been that
    pose, e.g. one the dense stage found where RANSAC chose a wrong consensus. Fails like
    registration when the inliers score below ``min_inliers``. ``segment_ids``: only these
    segments' points and planes (default: every segment not ignored)."""
    if segment_ids is None:
        active = {s.id for s in meas.segments if not s.ignored}
    else:
        active = {int(s) for s in segment_ids}
    planes = [i for i, pl in enumerate(meas.planes) if pl.segment in active]
    t0 = time.perf_counter()
    matches = _checked_matches(meas, view, config, matches)
    used, corr, plane_idx = _correspondences(
        meas, view, matches, lambda seg: np.isin(seg, list(active)), planes
    )
    rr = pose_inliers(corr, np.asarray(T_map_cam, dtype=float), config)
    scope = "frame" if segment_ids is None else f"segments {sorted(active)}"
    return _result(meas, view, rr, matches, used, plane_idx, f"{scope} at a given pose", 0, t0, t0)


def _checked_matches(meas, view, config, matches):
    if matches is None:
        return match_frame(meas, view, config)
    _check_view(view)
    if len(matches) and (
        matches.meas_idx.max() >= len(meas.points)
        or matches.landmark_row.max() >= len(view.point_ids)
    ):
        raise InputError(
            None,
            f"frame {meas.frame_index}: precomputed matches index "
            "outside the frame's points or the map's landmarks",
        )
    return matches


def _correspondences(meas, view, matches, point_filter, plane_idx):
    keep = point_filter(meas.points.segment[matches.meas_idx])
    used = matches.subset(keep)
    plane_idx = np.asarray(plane_idx, dtype=np.int64)
    planes_cam = (
        np.stack([meas.planes[i].plane_cam for i in plane_idx]).astype(float)
        if len(plane_idx)
        else np.zeros((0, 4))
    )
    corr = Correspondences(
        p_cam=meas.points.p_cam[used.meas_idx].reshape(-1, 3).astype(float),
        p_map=view.p_map.reshape(-1, 3)[used.landmark_row].astype(float),
        landmark=used.landmark_row,
        planes_cam=planes_cam,
        planes_map=view.planes_map.reshape(-1, 4).astype(float),
        focal_px=0.5 * (meas.intrinsics.fx + meas.intrinsics.fy),
    )
    return used, corr, plane_idx


def _register(
    meas, view, config, seed, T_guess, matches, point_filter, plane_idx, scope, prior=None
):
    t0 = time.perf_counter()
    matches = _checked_matches(meas, view, config, matches)
    t1 = time.perf_counter()
    used, corr, plane_idx = _correspondences(meas, view, matches, point_filter, plane_idx)
    rr = ransac_register(corr, config, np.random.default_rng(seed), T_guess, prior)
    return _result(meas, view, rr, matches, used, plane_idx, scope, seed, t0, t1)


def _result(meas, view, rr, matches, used, plane_idx, scope, seed, t0, t1):
    t2 = time.perf_counter()

    diag = dict(rr.diagnostics)
    diag.update(
        scope=scope,
        seed=seed,
        num_matches=len(matches),
        num_matches_used=len(used),
        matching_ms=(t1 - t0) * 1e3,
        ransac_ms=(t2 - t1) * 1e3,
        total_ms=(t2 - t0) * 1e3,
    )
    if rr.success:
        result = RegistrationResult(
            success=True,
            reason=None,
            T_map_cam=rr.T_map_cam,
            inlier_points=used.meas_idx[rr.point_inliers],
            inlier_point_landmarks=view.point_ids[used.landmark_row[rr.point_inliers]],
            inlier_planes=plane_idx[rr.plane_inliers[:, 0]],
            inlier_plane_landmarks=view.plane_ids[rr.plane_inliers[:, 1]],
        )
    else:
        result = RegistrationResult.failure(rr.reason)
        log.debug("frame %d, %s: registration failed: %s", meas.frame_index, scope, rr.reason)
    result.matched_points = matches.meas_idx.copy()
    result.matched_point_landmarks = view.point_ids[matches.landmark_row]
    result.per_segment = segment_counts(meas, result)
    result.diagnostics = diag
    return result


def segment_counts(meas: FrameMeasurements, result: RegistrationResult) -> dict[int, SegmentCounts]:
    """|S|, |S ∩ I|, |S ∩ J| and the plane's inlier flag for every segment of the frame."""
    seg = meas.points.segment
    ids = np.array([s.id for s in meas.segments], dtype=np.int64)

    def tally(idx: np.ndarray) -> dict[int, int]:
        labels = seg[idx]
        return {int(i): int(np.count_nonzero(labels == i)) for i in ids}

    n_all = tally(np.arange(len(seg)))
    n_inl = tally(result.inlier_points)
    n_mat = tally(result.matched_points)
    plane_inliers = set(result.inlier_planes.tolist())
    return {
        s.id: SegmentCounts(
            num_points=n_all[s.id],
            num_inliers=n_inl[s.id],
            num_matched=n_mat[s.id],
            plane_inlier=None if s.plane is None else s.plane in plane_inliers,
        )
        for s in meas.segments
    }
