"""Depth-only relocalisation of an object that moved: its points in a reference frame aligned
by ICP onto a segment of the current frame near where it was.

A keypoint-poor object pushed a few centimetres loses its map: too few keypoints for the
sparse registration, and a motion beyond the dense step's basin when started from rest. Its
reference points (the map's latest frame, masked to the map) and the current frame's
segment clouds say where it went. Each segment whose centroid lies within ``radius_m`` of
the reference points' centroid (the object at rest) is a candidate, nearest first; the
reference points, shifted onto the segment's centroid, are aligned to its cloud by open3d's
point-to-plane ICP, first at ``coarse_m`` then at ``fine_m`` correspondence distance, and
the candidate is kept when at least ``min_fitness`` of them find a correspondence at the
fine distance and at least ``min_coverage`` of the segment's points find one among them (the
segment is that object, not a larger one it fits into). The caller checks each candidate's
motion against the map's depth evidence before taking one: the test here only says that
the shapes fit.

Plain arrays in and out; no frame loop state.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthRelocalisation:
    """One candidate: segment ``segment`` of the current frame, the rigid motion ``M_cur``
    (4x4, in the current camera) that carries the reference points (at rest) onto it, the
    share of those points that found a correspondence at the fine distance, and their RMSE."""

    segment: int
    M_cur: np.ndarray  # noqa: N815
    fitness: float
    rmse_m: float


def relocalise(
    p_rest: np.ndarray,
    clouds: Iterable[tuple[int, np.ndarray]],
    *,
    radius_m: float,
    coarse_m: float,
    fine_m: float,
    min_fitness: float,
    min_coverage: float,
    voxel_m: float,
    max_candidates: int,
    threads: int = 1,
) -> list[DepthRelocalisation]:
    """Candidates for where an object went (module docstring), best fitness first.
    ``p_rest``: its reference points (N, 3) in the current camera, where they would be had it
    not moved; ``clouds``: (segment id, (K, 3) points in the current camera) of the frame's
    segments that may hold it. ``threads``: open3d's (0: its default); 1 repeats bit for bit
    (its reductions sum in a thread-dependent order)."""
    import open3d as o3d

    if threads > 0:
        o3d.utility.set_max_threads(threads)
    p_rest = np.asarray(p_rest, dtype=np.float64).reshape(-1, 3)
    if len(p_rest) < 10:
        return []
    centre = p_rest.mean(axis=0)
    near = []
    for sid, cloud in clouds:
        cloud = np.asarray(cloud, dtype=np.float64).reshape(-1, 3)
        cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
        if len(cloud) < 10:
            continue
        d = float(np.linalg.norm(cloud.mean(axis=0) - centre))
        if d <= radius_m:
            near.append((d, int(sid), cloud))
    near.sort(key=lambda x: (x[0], x[1]))
    source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p_rest))
    if voxel_m > 0:
        source = source.voxel_down_sample(voxel_m)
    icp = o3d.pipelines.registration
    out = []
    for _, sid, cloud in near[:max_candidates]:
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
        if voxel_m > 0:
            target = target.voxel_down_sample(voxel_m)
        if len(target.points) < 10:
            continue
        target.estimate_normals(
            o3d.geometry.KDTreeSearchParamHybrid(radius=max(3 * voxel_m, 0.01), max_nn=30)
        )
        M = np.eye(4)  # noqa: N806
        M[:3, 3] = np.asarray(target.get_center()) - np.asarray(source.get_center())
        for distance in (coarse_m, fine_m):
            M = icp.registration_icp(  # noqa: N806
                source,
                target,
                distance,
                M,
                icp.TransformationEstimationPointToPlane(),
                icp.ICPConvergenceCriteria(max_iteration=30),
            ).transformation
        fit = icp.evaluate_registration(source, target, fine_m, M)
        # ... and the segment is the object, not a larger one it fits into.
        back = icp.evaluate_registration(target, source, fine_m, np.linalg.inv(M))
        if fit.fitness >= min_fitness and back.fitness >= min_coverage:
            out.append(
                DepthRelocalisation(sid, np.asarray(M), float(fit.fitness), float(fit.inlier_rmse))
            )
    out.sort(key=lambda c: (-c.fitness, c.segment))
    return out
