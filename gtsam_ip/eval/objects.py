"""Object-level metrics against ground truth: masks, surfaces, motions (plain arrays in, numbers
out; no I/O).

Frames: a map's trajectory gives ``T_map_cam``; the ground truth gives ``T_world_cam`` and
``T_world_obj``, hence the object's pose seen from the camera, ``T_obj_cam = inv(T_world_obj)
@ T_world_cam``. A map that tracks object o rigidly has ``T_map_cam = T_map_obj @ T_obj_cam``
with ``T_map_obj`` constant, so its relative motions equal the object's and its model, moved
by ``T_obj_map``, lies on the object's surface (the mesh, in the object frame).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gtsam_ip.geometry import inv_T, rotation_angle, transform_points


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks (0 when both are empty)."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return float(np.count_nonzero(a & b) / union) if union else 0.0


class Surface:
    """A triangle mesh's surface (object frame): exact point distances and area samples.

    Distances come from open3d's ``RaycastingScene`` (unsigned distance to the nearest
    triangle).
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray):
        import open3d as o3d

        self.vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
        self.triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        if len(self.triangles) == 0:
            raise ValueError("a surface needs at least one triangle")
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(self.vertices.astype(np.float32)),
            o3d.core.Tensor(self.triangles.astype(np.uint32)),
        )
        tri = self.vertices[self.triangles]
        self.areas = 0.5 * np.linalg.norm(
            np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1
        )

    @property
    def area_m2(self) -> float:
        return float(self.areas.sum())

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) unsigned distance (m) of object-frame points to the surface."""
        import open3d as o3d

        points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        if len(points) == 0:
            return np.zeros(0)
        return self._scene.compute_distance(o3d.core.Tensor(points)).numpy().astype(float)

    def sample(self, spacing_m: float, rng: np.random.Generator) -> np.ndarray:
        """Points spread uniformly over the surface, about one per ``spacing_m``^2."""
        n = max(int(np.ceil(self.area_m2 / spacing_m**2)), 1)
        tri = rng.choice(len(self.triangles), n, p=self.areas / self.areas.sum())
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        a, b, c = (self.vertices[self.triangles[tri, i]] for i in range(3))
        return (1 - s)[:, None] * a + (s * (1 - r2))[:, None] * b + (s * r2)[:, None] * c


def object_in_camera(
    T_world_cam: Mapping[int, np.ndarray],  # noqa: N803
    T_world_obj: Mapping[int, np.ndarray],  # noqa: N803
) -> dict[int, np.ndarray]:
    """Frame -> ``T_obj_cam`` where both poses are known."""
    return {
        i: inv_T(T_world_obj[i]) @ T_world_cam[i]
        for i in sorted(set(T_world_cam) & set(T_world_obj))
    }


def mean_pose(poses: list[np.ndarray]) -> np.ndarray:
    """The chordal mean of rigid transforms (rotation by SVD of the summed rotations)."""
    if not poses:
        raise ValueError("no pose to average")
    R_sum = np.sum([T[:3, :3] for T in poses], axis=0)  # noqa: N806
    U, _, Vt = np.linalg.svd(R_sum)  # noqa: N806
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])  # noqa: N806
    T = np.eye(4)  # noqa: N806
    T[:3, :3] = U @ D @ Vt
    T[:3, 3] = np.mean([T[:3, 3] for T in poses], axis=0)
    return T


def map_to_object(
    T_map_cam: Mapping[int, np.ndarray],  # noqa: N803
    T_obj_cam: Mapping[int, np.ndarray],  # noqa: N803
    frames: list[int] | None = None,
) -> np.ndarray | None:
    """``T_obj_map`` averaged over ``frames`` (default: every frame both know), or None."""
    common = sorted(set(T_map_cam) & set(T_obj_cam)) if frames is None else list(frames)
    common = [i for i in common if i in T_map_cam and i in T_obj_cam]
    if not common:
        return None
    return mean_pose([T_obj_cam[i] @ inv_T(T_map_cam[i]) for i in common])


def motion_errors(
    T_map_cam: Mapping[int, np.ndarray],  # noqa: N803
    T_obj_cam: Mapping[int, np.ndarray],  # noqa: N803
    pairs: list[tuple[int, int]],
) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and rotation (rad) errors of the map's motions against the object's
    over frame ``pairs``.

    With ``X_i = T_obj_cam(i) @ inv(T_map_cam(i))`` (the map frame seen from the object,
    constant when the map follows the object exactly), the error of the motion from a to b
    is ``X_b @ inv(X_a)``: the drift of the map against the object between the two frames,
    its translation measured at the object's origin. (The error of the relative camera
    motions, ``inv(gt_rel) @ est_rel``, has the same rotation but measures translation at the
    camera, adding the camera distance times the rotation error.) No alignment is fitted.
    """
    t, r = [], []
    for a, b in pairs:
        if a not in T_map_cam or b not in T_map_cam or a not in T_obj_cam or b not in T_obj_cam:
            continue
        x_a = T_obj_cam[a] @ inv_T(T_map_cam[a])
        x_b = T_obj_cam[b] @ inv_T(T_map_cam[b])
        e = x_b @ inv_T(x_a)
        t.append(float(np.linalg.norm(e[:3, 3])))
        r.append(rotation_angle(e[:3, :3]))
    return np.asarray(t), np.asarray(r)


def camera_motion_errors(
    T_map_cam: Mapping[int, np.ndarray],  # noqa: N803
    T_obj_cam: Mapping[int, np.ndarray],  # noqa: N803
    pairs: list[tuple[int, int]],
) -> np.ndarray:
    """Translation errors (m) of the relative camera motions in the object frame,
    ``inv(gt_rel) @ est_rel`` with ``rel = inv(T_a) @ T_b`` (evo's RPE on ``T_obj_cam``)."""
    t = []
    for a, b in pairs:
        if a not in T_map_cam or b not in T_map_cam or a not in T_obj_cam or b not in T_obj_cam:
            continue
        est = inv_T(T_map_cam[a]) @ T_map_cam[b]
        gt = inv_T(T_obj_cam[a]) @ T_obj_cam[b]
        t.append(float(np.linalg.norm((inv_T(gt) @ est)[:3, 3])))
    return np.asarray(t)


def model_scores(
    points_map: np.ndarray,
    T_obj_map: np.ndarray,  # noqa: N803
    surface: Surface,
    surface_samples: np.ndarray,
    purity_tol_m: float,
    completeness_tol_m: float,
) -> dict[str, float]:
    """Purity, accuracy and completeness of a model against one object's surface.

    purity: share of model points within ``purity_tol_m`` of the surface; accuracy: mean
    model-to-surface distance (m) over all model points; completeness: share of
    ``surface_samples`` within ``completeness_tol_m`` of a model point.
    """
    from scipy.spatial import cKDTree

    points_map = np.asarray(points_map, dtype=float).reshape(-1, 3)
    if len(points_map) == 0:
        return {"purity": 0.0, "accuracy_m": float("nan"), "completeness": 0.0, "points": 0}
    p_obj = transform_points(T_obj_map, points_map)
    d = surface.distance(p_obj)
    near, _ = cKDTree(p_obj).query(surface_samples, distance_upper_bound=completeness_tol_m)
    return {
        "purity": float(np.mean(d <= purity_tol_m)),
        "accuracy_m": float(np.mean(d)),
        "completeness": float(np.mean(np.isfinite(near))),
        "points": int(len(points_map)),
    }


def surface_gap(
    a: np.ndarray,
    b: np.ndarray,
) -> float:
    """The smallest distance (m) between two point sets (e.g. surface samples in the world)."""
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return float("inf")
    return float(cKDTree(b).query(a)[0].min())
