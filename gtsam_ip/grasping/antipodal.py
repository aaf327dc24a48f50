"""Geometric grasp proposals on a point cloud, in the spirit of GPD's candidate generator
(ten Pas et al., IJRR 2017), ranked by an antipodal score instead of a learned classifier.

1. The cloud is voxelised (``voxel_m``), its isolated points removed (open3d's radius
   outlier removal: fewer than ``outlier_min_neighbours`` others within
   ``outlier_radius_voxels`` voxels; stray depth at silhouettes and the surface of a
   keyframe slightly off, 1-2 cm outside the object, would stop a finger short of its
   widest part, while a sparsely seen face's points lie within a few voxels of each other
   and stay; the statistical removal, ``outlier_neighbours``, is off by default: it thinned
   such faces away) and its normals estimated (open3d, a hybrid radius/k search), each
   turned away from the cloud's centroid (objects are seen from outside).
2. ``samples`` points are drawn (seeded). At each, the neighbours' normals within
   ``frame_radius_m`` give a local frame: the summed outer products' eigenvector of the
   largest eigenvalue is the surface normal, the smallest the axis of minimum curvature
   (a cylinder's axis). Where the neighbourhood is flat (the middle eigenvalue below
   ``flat_ratio`` of the largest: a box face) the axis is undetermined and the cloud's two
   principal directions in the tangent plane are used instead.
3. For ``orientations`` hand rotations about that axis (from -90 to +90 degrees off the
   normal), the hand comes in along its approach direction (starting behind the sample)
   until a finger or the palm would touch the cloud or another object's cloud (with
   ``collision_margin_m``); the candidate is kept when the closing region between the open
   fingers then holds at least ``min_closing_points`` points of the cloud reaching
   ``min_bite_m`` into it and none of another object, and every corner of the hand is
   ``support_clearance_m`` above the support.
4. The antipodal score: of the closing region's points within ``contact_band_m`` of each
   finger (the points the fingers close on), the share whose normal lies inside the
   friction cone (half-angle ``atan(friction)``) of that finger's closing direction; the
   weaker side's share is the score (0 with fewer than ``min_contact_points`` on a side).
   Candidates below ``min_antipodal`` are dropped; the rest are ranked by the score, less
   ``centring_weight`` times how far the closing region's middle is off the hand's centre
   (as a share of half the opening), less ``tilt_weight`` times the contacts' mean normal
   component along the fingers' width (a grasp off a cylinder's axis), plus
   ``top_down_weight`` times the downward part of the approach, and thinned so that no two
   are within ``nms_distance_m`` and ``nms_angle_rad`` of each other.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from gtsam_ip.config import ConfigSection, bounded
from gtsam_ip.errors import ConfigError
from gtsam_ip.grasping.base import GraspCandidate, GraspDetector
from gtsam_ip.grasping.gripper import GripperGeometry
from gtsam_ip.mapping.model import voxel_downsample
from gtsam_ip.robot.push import SupportRect


@dataclass(frozen=True)
class GraspConfig(ConfigSection):
    """Geometric grasp proposals (gtsam_ip.grasping.antipodal); GPD's published settings
    where it has one."""

    voxel_m: float = bounded(0.004, 0.0005, 0.05, doc="Voxel size the cloud is thinned to (m).")
    outlier_radius_voxels: float = bounded(
        2.5,
        0.0,
        100.0,
        doc="Radius outlier removal on the thinned cloud (open3d): a point with fewer than "
        "outlier_min_neighbours others within this many voxels (voxel_m) goes. Stray depth "
        "1-2 cm outside an object (a keyframe slightly off, mixed pixels at a silhouette) "
        "stands alone and would stop a finger short of the object's widest part; a sparsely "
        "seen face's points lie within a few voxels of each other and stay (measured on "
        "three_objects' models, seed 0: every point of the three objects' surfaces kept, "
        "where the statistical removal took 23-40 % of the cereal box's end faces). 0 keeps "
        "every point.",
    )
    outlier_min_neighbours: int = bounded(
        2, 1, 1000, doc="... the others a point needs within that radius to stay."
    )
    outlier_neighbours: int = bounded(
        0,
        0,
        1000,
        doc="Statistical outlier removal after it (open3d): neighbours of each point's mean "
        "distance; 0 (the default) skips it: relative to a cloud whose faces the camera "
        "saw head-on, a sparsely seen side face's points look like outliers and went, and "
        "with them the grasps across that face.",
    )
    outlier_std_ratio: float = bounded(
        2.0,
        0.1,
        100.0,
        doc="... a point whose mean distance is this many standard deviations above the "
        "cloud's mean goes.",
    )
    normal_radius_m: float = bounded(
        0.015, 0.002, 0.1, doc="Search radius of the normal estimation (m)."
    )
    normal_neighbours: int = bounded(30, 3, 500, doc="Most neighbours of the normal estimation.")
    samples: int = bounded(
        100, 1, 10000, doc="Surface points a candidate is built at (GPD: 100-500)."
    )
    frame_radius_m: float = bounded(
        0.012,
        0.002,
        0.1,
        doc="Neighbourhood of a sample whose normals give its local frame (m; GPD: about 1 cm).",
    )
    flat_ratio: float = bounded(
        0.05,
        0.0,
        1.0,
        doc="A neighbourhood whose middle eigenvalue is below this share of the largest is "
        "flat: its curvature axis is taken from the cloud's principal directions.",
    )
    orientations: int = bounded(
        8, 1, 64, doc="Hand rotations about the curvature axis per sample (GPD: 8)."
    )
    collision_margin_m: float = bounded(
        0.003, 0.0, 0.05, doc="Clearance of the fingers and palm from every cloud (m)."
    )
    min_closing_points: int = bounded(
        150,
        1,
        100000,
        doc="Points of the cloud (at voxel_m spacing) the closing region must hold: 150 "
        "points at 4 mm are about 24 cm2 of seen surface between the fingers. Fewer, and "
        "the fingers close on a corner or a sliver of one view that does not hold the "
        "object: over 334 executed grasps in the closed-loop benchmark (20 scenes, two "
        "policies), 1 of the 13 with fewer than 150 points lifted its object, against "
        "86-97 % above. GPD counts such points too; its threshold is for its own density.",
    )
    min_bite_m: float = bounded(
        0.01, 0.0, 0.2, doc="How deep the cloud must reach into the closing region (m)."
    )
    support_clearance_m: float = bounded(
        0.005, 0.0, 0.2, doc="Every corner of the hand this far above the support (m)."
    )
    max_approach_elevation: float = bounded(
        0.3,
        -1.0,
        1.0,
        doc="Approach directions rising more than this (the cosine of the angle to the "
        "support's normal... its upward component) are dropped: the hand cannot come from "
        "under the table.",
    )
    friction: float = bounded(
        0.5, 0.01, 5.0, doc="Friction coefficient of the antipodal test (cone half-angle atan)."
    )
    contact_band_m: float = bounded(
        0.006, 0.0005, 0.05, doc="Points this close to a finger's side are its contacts (m)."
    )
    min_contact_points: int = bounded(
        3, 1, 1000, doc="Fewer contacts on a side score 0 (that side was not seen)."
    )
    min_antipodal: float = bounded(
        0.5, 0.0, 1.0, doc="Candidates whose antipodal score is below this are dropped."
    )
    centring_weight: float = bounded(
        0.3,
        0.0,
        1.0,
        doc="Score lost by a candidate whose closing region's middle is at a finger "
        "(proportionally less nearer the centre).",
    )
    top_down_weight: float = bounded(
        0.1,
        0.0,
        1.0,
        doc="Score a candidate gains for coming from above (times the downward part of its "
        "approach): on a table, a grasp from above closes on what it sees best.",
    )
    tilt_weight: float = bounded(
        0.5,
        0.0,
        5.0,
        doc="Score lost per unit of the contacts' mean normal component along the fingers' "
        "width (the hand's z axis): off a cylinder's axis both fingers close on surfaces "
        "sloping the same way, which squeeze the object out of the hand; on a flat face, or "
        "across the axis, the component averages out.",
    )
    nms_distance_m: float = bounded(0.01, 0.0, 0.5, doc="Two candidates closer than this (m) ...")
    nms_angle_rad: float = bounded(
        0.3, 0.0, 3.2, doc="... and turned less than this from each other: the lower goes."
    )
    max_candidates: int = bounded(50, 1, 10000, doc="Most candidates returned.")


class AntipodalGrasps(GraspDetector):
    """Geometric grasp candidates ranked by an antipodal score (module docstring)."""

    name = "antipodal"

    def __init__(self, config: GraspConfig | None = None):
        self.config = config or GraspConfig()
        #: Why the last proposal's hand rotations were dropped, by reason (and how many kept).
        self.last_stats: dict[str, int] = {}
        import open3d  # noqa: F401 - loaded now (about 1 s), not in the first proposal

    def propose(
        self,
        points_base: np.ndarray,
        support: SupportRect,
        gripper: GripperGeometry,
        obstacle_points: np.ndarray | None = None,
        seed: int = 0,
        accept: Callable[[GraspCandidate], bool] | None = None,
    ) -> list[GraspCandidate]:
        cfg = self.config
        points = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(points)):
            raise ConfigError("grasp proposals: the cloud has non-finite points")
        if len(points) == 0:
            return []
        cloud, _ = voxel_downsample(points, np.zeros((len(points), 3), np.uint8), cfg.voxel_m)
        cloud = _without_isolated(
            cloud, cfg.outlier_radius_voxels * cfg.voxel_m, cfg.outlier_min_neighbours
        )
        cloud = _without_outliers(cloud, cfg.outlier_neighbours, cfg.outlier_std_ratio)
        if len(cloud) < max(cfg.min_closing_points, 3):
            return []
        normals = _normals(cloud, cfg.normal_radius_m, cfg.normal_neighbours)
        obstacles = np.zeros((0, 3))
        if obstacle_points is not None and len(obstacle_points):
            obstacles = np.asarray(obstacle_points, dtype=np.float64).reshape(-1, 3)
            obstacles, _ = voxel_downsample(
                obstacles, np.zeros((len(obstacles), 3), np.uint8), cfg.voxel_m
            )
        rng = np.random.default_rng(seed)
        n_samples = min(cfg.samples, len(cloud))
        picks = np.sort(rng.choice(len(cloud), n_samples, replace=False))
        tree = cKDTree(cloud)
        principal = _principal_axes(cloud)
        reach = gripper.max_opening / 2 + gripper.finger_width + gripper.finger_length
        reach = math.hypot(reach, gripper.palm_half_width + gripper.palm_x_max - gripper.palm_x_min)
        near_obstacles = None
        if len(obstacles):
            centre = cloud.mean(axis=0)
            radius = float(np.max(np.linalg.norm(cloud - centre, axis=1))) + reach
            near_obstacles = obstacles[np.linalg.norm(obstacles - centre, axis=1) <= radius]
        thetas = np.linspace(-math.pi / 2, math.pi / 2, cfg.orientations, endpoint=False)
        if cfg.orientations == 1:
            thetas = np.zeros(1)
        found: list[GraspCandidate] = []
        stats: dict[str, int] = {}
        hands = _Hands(thetas, support, gripper, gripper.corners(), cfg, stats)
        for i in picks:
            # Only the points a hand at this sample can reach matter to it (as offsets from
            # the sample).
            d = cloud - cloud[i]
            near = np.einsum("ij,ij->i", d, d) <= reach * reach
            obs = None
            if near_obstacles is not None and len(near_obstacles):
                obs = near_obstacles - cloud[i]
                obs = obs[np.linalg.norm(obs, axis=1) <= reach]
            for n, axis in _frames(i, cloud, normals, tree, principal, cfg):
                found += _evaluate(cloud[i], n, axis, (d, near, normals), obs, hands)
        if accept is not None:  # before the cut to max_candidates (GraspDetector.propose)
            accepted = [c for c in found if accept(c)]
            stats["not accepted"] = len(found) - len(accepted)
            found = accepted
        found.sort(key=lambda c: (-c.score, -c.points, tuple(c.sample)))
        self.last_stats = dict(stats, kept=len(found))
        return _suppress(found, cfg)[: cfg.max_candidates]


# ------------------------------------------------------------------------------ pieces


def _without_isolated(cloud: np.ndarray, radius: float, min_neighbours: int) -> np.ndarray:
    """open3d's radius outlier removal: points with fewer than ``min_neighbours`` others
    within ``radius`` go (stray depth standing apart from the surface); ``radius`` 0 keeps
    all."""
    if radius <= 0 or not len(cloud):
        return cloud
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    # open3d keeps a point with at least nb_points others within the radius.
    _, keep = pcd.remove_radius_outlier(nb_points=min_neighbours, radius=radius)
    return cloud[np.sort(np.asarray(keep, dtype=np.int64))]


def _without_outliers(cloud: np.ndarray, k: int, std_ratio: float) -> np.ndarray:
    """open3d's statistical outlier removal: points whose mean distance to their ``k``
    nearest neighbours is more than ``std_ratio`` standard deviations above the cloud's
    mean go (stray depth at silhouettes, a keyframe slightly off); ``k`` 0 keeps all."""
    if k <= 0 or len(cloud) <= k:
        return cloud
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    _, keep = pcd.remove_statistical_outlier(nb_neighbors=k, std_ratio=std_ratio)
    return cloud[np.sort(np.asarray(keep, dtype=np.int64))]


def _normals(cloud: np.ndarray, radius: float, k: int) -> np.ndarray:
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=k))
    normals = np.asarray(pcd.normals).copy()
    outward = np.einsum("ij,ij->i", normals, cloud - cloud.mean(axis=0)) < 0
    normals[outward] *= -1
    return normals


def _principal_axes(cloud: np.ndarray) -> np.ndarray:
    """(3, 3) the cloud's principal directions as columns, largest spread first."""
    d = cloud - cloud.mean(axis=0)
    _, v = np.linalg.eigh(d.T @ d)
    return v[:, ::-1]


def _frames(i, cloud, normals, tree, principal, cfg):
    """The sample's (normal, curvature axis) pairs: one, or two on a flat neighbourhood."""
    nbr = tree.query_ball_point(cloud[i], cfg.frame_radius_m)
    nn = normals[nbr]
    w, v = np.linalg.eigh(nn.T @ nn)
    n = v[:, 2] if v[:, 2] @ normals[i] >= 0 else -v[:, 2]
    if w[2] > 0 and w[1] >= cfg.flat_ratio * w[2]:
        return [(n, v[:, 0])]
    out = []
    for k in range(3):
        a = principal[:, k] - n * (principal[:, k] @ n)
        if np.linalg.norm(a) > 0.3:
            out.append((n, a / np.linalg.norm(a)))
        if len(out) == 2:
            break
    return out


@dataclass(frozen=True)
class _Hands:
    """What every sample's hands share: the rotations about the axis, the support, the
    jaw and its corners (:meth:`GripperGeometry.corners`), the settings, and the counts of
    why hands were dropped (filled in)."""

    thetas: np.ndarray
    support: SupportRect
    gripper: GripperGeometry
    corners: np.ndarray
    config: GraspConfig
    stats: dict[str, int]


def _evaluate(p, n, axis, local, do, hands: _Hands) -> list[GraspCandidate]:
    """Candidates at sample ``p`` with normal ``n`` and curvature axis ``axis`` for each hand
    rotation about the axis (module docstring, steps 3-4), all rotations at once.
    ``local`` is ``(d, near, normals)``: the cloud's points as offsets from ``p``, which of
    them a hand at ``p`` can reach, and their normals; ``do`` the obstacles' points within
    reach as offsets (None without obstacles)."""
    d, near, normals = local
    thetas, support, g, cfg, stats = (
        hands.thetas,
        hands.support,
        hands.gripper,
        hands.config,
        hands.stats,
    )
    b = _cross(n, axis)
    half_gap = g.max_opening / 2
    m = cfg.collision_margin_m
    cone = math.cos(math.atan(cfg.friction))
    up = support.normal
    xs = -np.cos(thetas)[:, None] * n + np.sin(thetas)[:, None] * b  # (T, 3) approaches
    keep = xs @ up <= cfg.max_approach_elevation
    if not keep.all():
        stats["approach from below"] = stats.get("approach from below", 0) + int((~keep).sum())
    xs = xs[keep]
    if not len(xs):
        return []
    ys = _cross(axis, xs)  # the closing directions; the hands' z is the axis
    # Every rotation turns the hand about the same axis, its z: a point's height along it
    # is the same in every hand, and one farther along it than the fingers and the palm
    # reach touches none of them. Only the slab of points the hand can touch is transformed
    # (a third or less of an object's cloud).
    slab = max(g.finger_height / 2, g.palm_half_height) + m
    z = d @ axis
    within = np.flatnonzero(near & (np.abs(z) <= slab))
    d, z, normals = d.take(within, axis=0), z.take(within), normals.take(within, axis=0)
    x, y = _in_hands(d, xs, ys)  # (T, N) each
    az = np.abs(z)
    s = _advance(x, np.abs(y), az, g, m)
    xo = yo = azo = None
    if do is not None and len(do):
        zo = do @ axis
        near_o = np.abs(zo) <= slab
        if near_o.any():
            xo, yo = _in_hands(do[near_o], xs, ys)
            yo, azo = np.abs(yo), np.abs(zo[near_o])
            s = np.minimum(s, _advance(xo, yo, azo, g, m))
    # The closing region of every rotation at once; only those that hold enough go on.
    sc = np.where(np.isfinite(s), s, -np.inf)[:, None]
    closing = (
        (x >= sc - g.finger_length)
        & (x <= sc)
        & (np.abs(y) < half_gap - m)
        & (az <= g.finger_height / 2)[None, :]
    )
    counts = closing.sum(axis=1)
    out = []

    def drop(why: str) -> None:
        stats[why] = stats.get(why, 0) + 1

    for t in range(len(s)):
        if not np.isfinite(s[t]) or counts[t] < cfg.min_closing_points:
            drop("closing region empty")
            continue
        st, inside = float(s[t]), closing[t]
        count = int(counts[t])
        if st - x[t, inside].min() < cfg.min_bite_m:
            drop("bite")
            continue
        if xo is not None and np.any(
            (xo[t] >= st - g.finger_length)
            & (xo[t] <= st)
            & (yo[t] < half_gap)
            & (azo <= g.finger_height / 2)
        ):
            drop("another object between the fingers")
            continue
        R = np.stack([xs[t], ys[t], axis], axis=1)  # noqa: N806 - base <- hand axes
        origin = p + R[:, 0] * (st - g.fingertip_x)  # the hand frame's origin (gripper_link)
        if np.min(support.heights(origin + hands.corners @ R.T)) < cfg.support_clearance_m:
            drop("the hand below the support")
            continue
        yc = y[t, inside]
        n_in = normals[inside]
        ny = n_in @ R[:, 1]
        lo, hi = yc.min(), yc.max()
        left, right = yc <= lo + cfg.contact_band_m, yc >= hi - cfg.contact_band_m
        if left.sum() < cfg.min_contact_points or right.sum() < cfg.min_contact_points:
            drop("a side without contacts")
            continue
        antipodal = float(min(np.mean(ny[left] <= -cone), np.mean(ny[right] >= cone)))
        if antipodal < cfg.min_antipodal:
            drop("not antipodal")
            continue
        # The contacts' normals off the closing line, on average over both sides: along z
        # off a cylinder's axis, along x (towards the palm) short of its widest part.
        mean_n = n_in[left | right].mean(axis=0)
        tilt = float(math.hypot(mean_n @ R[:, 0], mean_n @ R[:, 2]))
        offset = abs((lo + hi) / 2) / half_gap
        T = np.eye(4)  # noqa: N806
        T[:3, :3], T[:3, 3] = R, origin
        out.append(
            GraspCandidate(
                T_base_hand=T,
                score=antipodal
                - cfg.centring_weight * min(offset, 1.0)
                - cfg.tilt_weight * tilt
                + cfg.top_down_weight * max(0.0, -float(R[:, 0] @ up)),
                antipodal=antipodal,
                points=count,
                width=float(hi - lo),
                sample=p.copy(),
                details={"depth_m": st, "theta_rad": float(thetas[keep][t]), "tilt": tilt},
            )
        )
    return out


def _in_hands(d: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The offsets ``d`` (N, 3) along each hand's approach ``xs`` and closing direction
    ``ys`` (T, 3 each): two (T, N) arrays, one product each."""
    return xs @ d.T, ys @ d.T


def _advance(x: np.ndarray, ay: np.ndarray, az: np.ndarray, g: GripperGeometry, m: float):
    """Per hand rotation, how far (along the approach, from the sample) the fingertips can
    come before a finger or the palm meets one of the points: ``x`` and ``ay`` (T, N) their
    position along each hand's approach and distance from its closing plane, ``az`` (N,)
    their distance from the fingers' mid-plane (the same in every hand); inf where nothing
    is in the way."""
    band = (
        (ay >= g.max_opening / 2 - m)
        & (ay <= g.max_opening / 2 + g.finger_width + m)
        & (az <= g.finger_height / 2 + m)[None, :]
    )
    palm = (ay <= g.palm_half_width + m) & (az <= g.palm_half_height + m)[None, :]
    s_finger = np.min(x, axis=1, where=band, initial=np.inf) - m
    s_palm = np.min(x, axis=1, where=palm, initial=np.inf) + g.finger_length - m
    return np.minimum(s_finger, s_palm)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors (either may be (T, 3)), without its overhead on small
    arrays (it was a tenth of a proposal's time)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _suppress(cands: list[GraspCandidate], cfg: GraspConfig) -> list[GraspCandidate]:
    kept: list[GraspCandidate] = []
    for c in cands:
        close = False
        for k in kept:
            if np.linalg.norm(c.T_base_hand[:3, 3] - k.T_base_hand[:3, 3]) > cfg.nms_distance_m:
                continue
            R = k.T_base_hand[:3, :3].T @ c.T_base_hand[:3, :3]  # noqa: N806
            angle = math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2)))
            # The jaw is symmetric: a half turn about the approach is the same grasp.
            flip = math.acos(max(-1.0, min(1.0, (np.trace(np.diag([1, -1, -1]) @ R) - 1) / 2)))
            if min(angle, flip) < cfg.nms_angle_rad:
                close = True
                break
        if not close:
            kept.append(c)
        if len(kept) >= cfg.max_candidates:
            break
    return kept
