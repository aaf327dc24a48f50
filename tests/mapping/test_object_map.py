"""ObjectMap on a synthetic scene with known ground truth.

The scene (``SyntheticScene``) is a set of 3D points with unique descriptors in two cluster
segments, plus two planes, seen from a known camera trajectory with the depth sensor's noise
model. The test plays the registration's role: inliers are known by construction (the map's
landmarks are associated to scene points by descriptor, as registration would).
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gtsam_ip.frontend.measurements import (
    FrameMeasurements,
    PlaneMeasurement,
    PointMeasurements,
    Segment,
)
from gtsam_ip.geometry import inv_T, make_T, pose_delta, transform_points
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.noise_models import depth_sigma_m
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.registration.types import RegistrationResult
from gtsam_ip.types import FETCH_HEAD_CAMERA, RGBDFrame

K = FETCH_HEAD_CAMERA
CLUSTER_SEGMENTS = (1, 2)
PLANE_SEGMENTS = (3, 4)


def rot(rotvec) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).as_matrix()


def trajectory(n: int) -> list[np.ndarray]:
    """True T_map_cam of frames 0..n-1: ~6-7 cm and ~2 degrees between frames."""
    return [
        make_T(rot(np.array([0.01, -0.03, 0.02]) * k), np.array([0.06, -0.02, 0.03]) * k)
        for k in range(n)
    ]


class SyntheticScene:
    """Points and planes in the map frame (= the camera frame of frame 0)."""

    def __init__(self, seed: int = 0, num_points: int = 300, depth_range=(0.7, 1.3)):
        self.rng = np.random.default_rng(seed)
        # Wider than frame 0's view, so that later frames discover new points.
        u = self.rng.uniform(-150, K.width + 200, num_points)
        v = self.rng.uniform(-40, K.height + 40, num_points)
        z = self.rng.uniform(*depth_range, num_points)
        self.p_map = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=1)
        self.segment = np.where(self.p_map[:, 0] < 0, 1, 2).astype(np.int32)
        self.descriptors = (self.rng.random((num_points, 128)) * 100).astype(np.float32)
        self.colors = self.rng.integers(0, 256, (num_points, 3)).astype(np.uint8)
        n_table = np.array([0.0, -1.0, -0.4]) / np.linalg.norm([0.0, -1.0, -0.4])
        self.planes_map = np.array(
            [
                [0.0, 0.0, -1.0, 1.6],  # a wall at z = 1.6, facing the camera
                [*n_table, -n_table @ np.array([0.0, 0.35, 1.0])],  # a tilted table
            ]
        )
        self.pixel_sigma = 1.0
        self.plane_normal_sigma = 0.0005
        self.plane_offset_sigma = 0.0003

    def measure(
        self, T_map_cam: np.ndarray, frame_index: int, noise: bool = True, config=None
    ) -> tuple[FrameMeasurements, np.ndarray]:
        """A frame seen from ``T_map_cam``; returns it and the scene index of each point."""
        config = config or MapConfig()
        p_cam = transform_points(inv_T(T_map_cam), self.p_map)
        z = p_cam[:, 2]
        u = K.fx * p_cam[:, 0] / z + K.cx
        v = K.fy * p_cam[:, 1] / z + K.cy
        vis = np.flatnonzero((z > 0.3) & (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height))
        u, v, z = u[vis], v[vis], z[vis]
        desc = self.descriptors[vis]
        if noise:
            u = u + self.rng.normal(0, self.pixel_sigma, len(vis))
            v = v + self.rng.normal(0, self.pixel_sigma, len(vis))
            z = z + self.rng.normal(0, 1, len(vis)) * depth_sigma_m(z, config)
            desc = desc + self.rng.normal(0, 1, desc.shape).astype(np.float32)
        p = np.stack([(u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z], axis=1)
        points = PointMeasurements(
            p_cam=p,
            uv=np.stack([u, v], axis=1),
            descriptors=desc.astype(np.float32),
            segment=self.segment[vis].copy(),
            colors=self.colors[vis].copy(),
        )
        planes, clouds, segments = [], {}, []
        for s in CLUSTER_SEGMENTS:
            sel = points.segment == s
            clouds[s] = (p[sel].copy(), points.colors[sel].copy())
            centroid = p[sel].mean(axis=0) if sel.any() else np.zeros(3)
            segments.append(Segment(s, "cluster", int(sel.sum()) * 50, int(sel.sum()), centroid))
        for i, s in enumerate(PLANE_SEGMENTS):
            plane_cam, pts = self._plane_in_camera(self.planes_map[i], T_map_cam, noise)
            planes.append(PlaneMeasurement(plane_cam, pts, 5000, s))
            clouds[s] = (pts.copy(), np.full((len(pts), 3), 128, np.uint8))
            segments.append(Segment(s, "plane", 5000, 0, pts.mean(axis=0), plane=i))
        meas = FrameMeasurements(
            frame_index=frame_index,
            timestamp_ns=1_000_000_000 + frame_index * 100_000_000,
            intrinsics=K,
            points=points,
            planes=planes,
            segments=segments,
            segment_labels=np.full((K.height, K.width), -1, np.int32),
            segment_clouds=clouds,
        )
        return meas, vis

    def _plane_in_camera(self, plane_map, T_map_cam, noise):  # noqa: N803
        R, t = T_map_cam[:3, :3], T_map_cam[:3, 3]  # noqa: N806
        n_cam = R.T @ plane_map[:3]
        d_cam = plane_map[3] + plane_map[:3] @ t
        # Inlier points: rays of a pixel grid cut with the true plane.
        uu, vv = np.meshgrid(np.arange(20, K.width, 40.0), np.arange(20, K.height, 40.0))
        rays = np.stack(
            [(uu.ravel() - K.cx) / K.fx, (vv.ravel() - K.cy) / K.fy, np.ones(uu.size)], 1
        )
        s = -d_cam / (rays @ n_cam)
        pts = rays[s > 0] * s[s > 0, None]
        if noise:
            n_cam = rot(self.rng.normal(0, self.plane_normal_sigma, 3)) @ n_cam
            d_cam = d_cam + self.rng.normal(0, self.plane_offset_sigma)
        return np.array([*n_cam, d_cam]), pts

    # ---- the registration's role
    def association(self, m: ObjectMap) -> tuple[dict[int, int], dict[int, int]]:
        """scene point index -> map point id, scene plane index -> map plane id."""
        view = m.landmarks()
        first = np.unique(view.descriptor_owner, return_index=True)[1]
        d = view.descriptors[first]
        dist = (d**2).sum(1)[:, None] - 2 * d @ self.descriptors.T + (self.descriptors**2).sum(1)
        points = {int(np.argmin(row)): int(view.point_ids[r]) for r, row in enumerate(dist)}
        planes = {}
        for r, pl in enumerate(view.planes_map):
            i = int(np.argmax(self.planes_map[:, :3] @ pl[:3]))
            planes[i] = int(view.plane_ids[r])
        return points, planes

    def registration(self, m: ObjectMap, meas, vis, T_map_cam) -> RegistrationResult:  # noqa: N803
        points, planes = self.association(m)
        idx = [i for i, s in enumerate(vis) if int(s) in points]
        return RegistrationResult(
            success=True,
            reason=None,
            T_map_cam=np.asarray(T_map_cam, float),
            inlier_points=np.array(idx, np.int64),
            inlier_point_landmarks=np.array([points[int(vis[i])] for i in idx], np.int64),
            inlier_planes=np.array(sorted(planes), np.int64),
            inlier_plane_landmarks=np.array([planes[i] for i in sorted(planes)], np.int64),
        )


def perturb(T: np.ndarray, rng, t_sigma=0.01, r_sigma=0.01) -> np.ndarray:  # noqa: N803
    return T @ make_T(rot(rng.normal(0, r_sigma, 3)), rng.normal(0, t_sigma, 3))


def build_map(
    config: MapConfig = MapConfig(),  # noqa: B008
    frames: int = 5,
    seed: int = 0,
    num_points: int = 1000,
    perturb_poses: bool = True,
) -> tuple[ObjectMap, SyntheticScene, list[np.ndarray], dict[int, np.ndarray]]:
    """A map of ``frames`` keyframes; returns it, the scene, true poses and initial guesses."""
    scene = SyntheticScene(seed, num_points)
    truth = trajectory(frames)
    m = ObjectMap("m0", config)
    meas, _ = scene.measure(truth[0], 0, config=config)
    m.initialize(meas)
    guesses = {0: np.eye(4)}
    rng = np.random.default_rng(seed + 100)
    for f in range(1, frames):
        meas, vis = scene.measure(truth[f], f, config=config)
        guess = perturb(truth[f], rng) if perturb_poses else truth[f]
        k = m.add_keyframe(meas, scene.registration(m, meas, vis, guess))
        guesses[k] = guess
    return m, scene, truth, guesses


def pose_errors(poses: dict[int, np.ndarray], truth: list[np.ndarray]) -> tuple[float, float]:
    errs = [pose_delta(truth[k], T) for k, T in poses.items()]
    return max(e[0] for e in errs), max(e[1] for e in errs)


# ---------------------------------------------------------------------- tests
def test_first_keyframe_is_identity_with_prior():
    scene = SyntheticScene(1)
    meas, _ = scene.measure(np.eye(4), 0)
    m = ObjectMap("m0")
    m.initialize(meas)
    assert np.array_equal(m.latest_keyframe_pose(), np.eye(4))
    assert list(m.keyframe_poses()) == [0]
    counts = m.factor_counts()
    assert counts["PriorFactorPose3"] == 1
    assert counts["GenericStereoFactor3D"] == len(meas.points) == m.num_point_landmarks
    assert counts["OrientedPlane3Factor"] == 2 == m.num_plane_landmarks
    view = m.landmarks()
    np.testing.assert_allclose(view.p_map, meas.points.p_cam, atol=1e-12)
    np.testing.assert_allclose(view.planes_map, [normal_form(p.plane_cam) for p in meas.planes])
    assert view.descriptors.shape == (len(meas.points), 128)
    assert m.keyframes[0].frame_index == 0 and m.frames_registered == 1
    with pytest.raises(RuntimeError):
        m.initialize(meas)


def normal_form(plane):
    plane = np.asarray(plane, float) / np.linalg.norm(plane[:3])
    return plane if plane[3] >= 0 else -plane


@pytest.mark.parametrize(
    ("offset", "expected"),
    [
        (make_T(t=[0.049, 0, 0]), False),
        (make_T(t=[0.0, 0.051, 0]), True),
        (make_T(rot([0, 0.085, 0])), False),
        (make_T(rot(np.array([1.0, 1.0, 0]) / np.sqrt(2) * 0.089)), True),
    ],
)
def test_keyframe_policy_against_the_keyframes(offset, expected):
    scene = SyntheticScene(2, num_points=60)
    truth = trajectory(2)
    m = ObjectMap("m0")
    meas, _ = scene.measure(truth[0], 0, noise=False)
    m.initialize(meas)
    meas, vis = scene.measure(truth[1], 1, noise=False)
    m.add_keyframe(meas, scene.registration(m, meas, vis, truth[1]))
    # Relative to the latest keyframe (truth[1]) ...
    assert m.is_new_keyframe(truth[1] @ offset) is expected
    # ... and to every other one: back at the first keyframe's pose adds nothing (the
    # default 'nearest'), while the paper's 'latest' takes it as new.
    assert m.is_new_keyframe(truth[0]) is False
    assert m.is_new_keyframe(truth[0] @ make_T(t=[-0.051, 0, 0])) is True  # away from both
    paper = ObjectMap("m1", MapConfig(keyframe_reference="latest"))
    paper.initialize(scene.measure(truth[0], 0, noise=False)[0])
    paper.add_keyframe(meas, scene.registration(paper, meas, vis, truth[1]))
    assert paper.is_new_keyframe(truth[1] @ offset) is expected
    assert paper.is_new_keyframe(truth[0]) is True


def test_landmark_growth_and_association():
    scene = SyntheticScene(3)
    truth = trajectory(2)
    m = ObjectMap("m0")
    meas0, vis0 = scene.measure(truth[0], 0)
    m.initialize(meas0)
    n0 = m.num_point_landmarks
    meas1, vis1 = scene.measure(truth[1], 1)
    reg = scene.registration(m, meas1, vis1, truth[1])
    k = m.add_keyframe(meas1, reg)
    assert k == 1
    new_points = len(meas1.points) - len(reg.inlier_points)
    assert new_points > 0 and len(reg.inlier_points) > 100
    assert m.num_point_landmarks == n0 + new_points
    assert m.num_plane_landmarks == 2  # both planes re-observed, none new
    counts = m.factor_counts()
    assert counts["GenericStereoFactor3D"] == len(meas0.points) + len(meas1.points)
    assert counts["OrientedPlane3Factor"] == 4
    # Observed landmarks gained the frame's descriptor; new ones start with one.
    j = int(reg.inlier_point_landmarks[0])
    i = int(reg.inlier_points[0])
    descs = m.descriptors_of(j)
    assert len(descs) == 2 and np.array_equal(descs[-1], meas1.points.descriptors[i])
    # Every landmark still maps to exactly one scene point, and new ones start near truth.
    points, _ = scene.association(m)
    assert len(points) == m.num_point_landmarks
    view = m.landmarks()
    row = {int(j): r for r, j in enumerate(view.point_ids)}
    err = [np.linalg.norm(view.p_map[row[lid]] - scene.p_map[s]) for s, lid in points.items()]
    assert max(err) < 0.03
    # The keyframe record groups the observed landmark ids by segment.
    kf = m.keyframes[1]
    assert kf.segment_ids == (1, 2, 3, 4)
    assert sum(len(v) for v in kf.point_landmarks.values()) == len(meas1.points)
    for s in CLUSTER_SEGMENTS:
        lids = kf.point_landmarks[s]
        assert all(scene.segment[next(p for p, q in points.items() if q == j)] == s for j in lids)
    assert set(np.concatenate(list(kf.plane_landmarks.values())).tolist()) == {0, 1}


@pytest.mark.parametrize("optimizer", ["lm", "isam2"])
def test_optimisation_recovers_poses_and_planes(optimizer):
    m, scene, truth, guesses = build_map(MapConfig(optimizer=optimizer))
    t_before, r_before = pose_errors(guesses, truth)
    n_obs = m.factor_counts()["GenericStereoFactor3D"]
    dof = 3 * n_obs - 3 * m.num_point_landmarks - 6 * (len(truth) - 1)
    diag = m.optimize()
    # Down to the noise floor: 0.5 chi2 has expectation dof / 2 (plus the planes' few terms).
    assert diag["error_after"] < 0.1 * diag["error_before"]
    assert diag["error_after"] < 0.75 * dof
    assert diag["optimizer"] == optimizer and diag["iterations"] >= 1
    t_after, r_after = pose_errors(m.keyframe_poses(), truth)
    assert t_after < 1e-3 and np.degrees(r_after) < 0.05
    assert t_after < 0.2 * t_before and r_after < 0.2 * r_before
    # The errors are consistent with the estimated covariance (chi2, 6 dof, p = 0.999).
    marginals = gtsam.Marginals(m.graph, m.values)
    for k, T in m.keyframe_poses().items():  # noqa: N806
        if k == 0:
            continue
        e = gtsam.Pose3(truth[k]).localCoordinates(gtsam.Pose3(T))
        assert e @ np.linalg.solve(marginals.marginalCovariance(gtsam.symbol("x", k)), e) < 22.5
    # Plane landmarks within 1 mm and 0.1 degree of the true planes (map frame).
    _, planes = scene.association(m)
    view = m.landmarks()
    for i, j in planes.items():
        est = view.planes_map[list(view.plane_ids).index(j)]
        angle = np.degrees(np.arccos(np.clip(est[:3] @ scene.planes_map[i, :3], -1, 1)))
        assert angle < 0.1 and abs(est[3] - scene.planes_map[i, 3]) < 1e-3
    # Landmarks moved towards the truth (median error well below the depth noise).
    points, _ = scene.association(m)
    row = {int(j): r for r, j in enumerate(view.point_ids)}
    err = [np.linalg.norm(view.p_map[row[lid]] - scene.p_map[s]) for s, lid in points.items()]
    assert np.median(err) < 2e-3


def test_lm_and_isam2_agree():
    lm, _, _, _ = build_map(MapConfig(optimizer="lm"), seed=4)
    isam, _, _, _ = build_map(MapConfig(optimizer="isam2"), seed=4)
    lm.optimize()
    isam.optimize()
    for k, T in lm.keyframe_poses().items():
        dt, dr = pose_delta(T, isam.keyframe_poses()[k])
        assert dt < 1e-3 and dr < 1e-3
    a, b = lm.landmarks(), isam.landmarks()
    assert np.array_equal(a.point_ids, b.point_ids)
    assert np.abs(a.p_map - b.p_map).max() < 1e-3


def test_isam2_incremental_updates_match_lm():
    """ISAM2 fed only the new factors after each keyframe ends where batch LM does."""
    scene = SyntheticScene(5)
    truth = trajectory(4)
    rng = np.random.default_rng(0)
    maps = {name: ObjectMap(name, MapConfig(optimizer=name)) for name in ("lm", "isam2")}
    meas, _ = scene.measure(truth[0], 0)
    for m in maps.values():
        m.initialize(meas)
        m.optimize()
    for f in range(1, 4):
        meas, vis = scene.measure(truth[f], f)
        guess = perturb(truth[f], rng)
        for m in maps.values():
            m.add_keyframe(meas, scene.registration(m, meas, vis, guess))
            m.optimize()
    poses_lm, poses_isam = maps["lm"].keyframe_poses(), maps["isam2"].keyframe_poses()
    for k in poses_lm:
        dt, dr = pose_delta(poses_lm[k], poses_isam[k])
        assert dt < 1e-3 and np.degrees(dr) < 0.05
    assert np.abs(maps["lm"].landmarks().p_map - maps["isam2"].landmarks().p_map).max() < 1e-3


def test_plane_gate_rejects_a_wrong_plane_observation():
    scene = SyntheticScene(6, num_points=80)
    truth = trajectory(2)
    m = ObjectMap("m0")
    meas, _ = scene.measure(truth[0], 0)
    m.initialize(meas)
    meas, vis = scene.measure(truth[1], 1)
    reg = scene.registration(m, meas, vis, truth[1])
    _, planes = scene.association(m)
    # Claim the wall measurement (0) is the table landmark and vice versa.
    reg.inlier_planes = np.array([0, 1], np.int64)
    reg.inlier_plane_landmarks = np.array([planes[1], planes[0]], np.int64)
    m.add_keyframe(meas, reg)
    assert m.factor_counts()["OrientedPlane3Factor"] == 2  # only the first keyframe's
    assert m.stats["rejected_plane_observations"] == 2
    assert m.num_plane_landmarks == 2  # rejected observations do not become landmarks
    # A plane 5 cm off its landmark (same normal) is rejected by the offset gate.
    meas2, vis2 = scene.measure(truth[1] @ make_T(t=[0, 0, 0.001]), 2)
    meas2.planes[0].plane_cam = meas2.planes[0].plane_cam + np.array([0, 0, 0, 0.05])
    m.add_keyframe(meas2, scene.registration(m, meas2, vis2, truth[1]))
    assert m.stats["rejected_plane_observations"] == 3
    assert m.factor_counts()["OrientedPlane3Factor"] == 3  # the table passed


def test_plane_measurement_sign_and_scale_are_normalised():
    scene = SyntheticScene(7, num_points=40)
    meas, _ = scene.measure(np.eye(4), 0, noise=False)
    meas.planes[0].plane_cam = -3.0 * meas.planes[0].plane_cam  # d < 0, |n| = 3
    m = ObjectMap("m0")
    m.initialize(meas)
    np.testing.assert_allclose(m.landmarks().planes_map[0], scene.planes_map[0], atol=1e-12)


@pytest.mark.parametrize("policy", ["diverse", "recent"])
def test_descriptors_are_capped(policy):
    scene = SyntheticScene(8, num_points=50)
    cfg = MapConfig(max_descriptors_per_landmark=8, descriptor_policy=policy)
    m = ObjectMap("m0", cfg)
    meas, vis0 = scene.measure(np.eye(4), 0)
    m.initialize(meas)
    moved = make_T(t=[0.06, 0, 0])
    target = int(np.intersect1d(vis0, scene.measure(moved, 99)[1])[0])  # seen from both
    rng = np.random.default_rng(1)
    seen = [meas.points.descriptors[int(np.flatnonzero(vis0 == target)[0])]]
    for f in range(1, 13):
        T = moved if f % 2 else np.eye(4)  # noqa: N806
        meas, vis = scene.measure(T, f)
        reg = scene.registration(m, meas, vis, T)
        row = int(np.flatnonzero(vis == target)[0])
        meas.points.descriptors[row] += rng.normal(0, 30, 128).astype(np.float32)
        seen.append(meas.points.descriptors[row].copy())
        m.add_keyframe(meas, reg)
    j = scene.association(m)[0][target]
    kept = m.descriptors_of(j)
    assert len(kept) == 8
    assert np.array_equal(kept[-1], seen[-1])  # the newest is always kept
    if policy == "recent":
        np.testing.assert_array_equal(kept, np.array(seen[-8:]))
    assert m.landmarks().descriptors.shape[0] == sum(
        len(m.descriptors_of(i)) for i in m.point_landmark_ids()
    )


def test_segment_ids_restrict_what_is_added():
    scene = SyntheticScene(9, num_points=120)
    truth = trajectory(2)
    m = ObjectMap("m0")
    meas, _ = scene.measure(truth[0], 0)
    m.initialize(meas, segment_ids=[1])
    assert m.num_point_landmarks == int((meas.points.segment == 1).sum())
    assert m.num_plane_landmarks == 0
    assert m.keyframes[0].segment_ids == (1,)
    assert set(m.keyframes[0].segment_clouds) == {1}
    meas1, vis1 = scene.measure(truth[1], 1)
    reg = scene.registration(m, meas1, vis1, truth[1])
    before = m.num_point_landmarks
    m.add_keyframe(meas1, reg, segment_ids=[1, 3])
    seg = meas1.points.segment
    inlier_seg1 = int((seg[reg.inlier_points] == 1).sum())
    assert inlier_seg1 == len(reg.inlier_points)  # only segment 1 is in the map
    assert m.num_point_landmarks == before + int((seg == 1).sum()) - inlier_seg1
    assert m.num_plane_landmarks == 1  # the wall (segment 3) is new, the table not added
    assert set(m.keyframes[1].point_landmarks) == {1, 3}
    assert len(m.keyframes[1].point_landmarks[3]) == 0
    with pytest.raises(ValueError, match="no segment"):
        m.add_keyframe(meas1, reg, segment_ids=[42])


def test_trajectory_follows_optimised_keyframes():
    m, scene, truth, guesses = build_map(frames=3, seed=10)
    # A non-keyframe frame 2 cm after keyframe 2, registered with keyframe 2's error.
    T_true = truth[2] @ make_T(t=[0.02, 0, 0])  # noqa: N806
    T_reg = guesses[2] @ make_T(t=[0.02, 0, 0])  # noqa: N806
    m.record_frame(7, 123, T_reg)
    traj = {f: T for f, _, T in m.trajectory()}
    assert [f for f, _, _ in m.trajectory()] == [0, 1, 2, 7]
    np.testing.assert_allclose(traj[7], T_reg, atol=1e-12)
    m.optimize()
    traj = {f: T for f, _, T in m.trajectory()}
    np.testing.assert_allclose(traj[7], m.keyframe_poses()[2] @ make_T(t=[0.02, 0, 0]), atol=1e-9)
    assert pose_delta(T_true, traj[7])[0] < 1e-3 < pose_delta(T_true, T_reg)[0]
    # Keyframe frames follow their own keyframe.
    np.testing.assert_allclose(traj[1], m.keyframe_poses()[1], atol=1e-12)
    assert m.frames_registered == 4


def test_recording_a_frame_again_keeps_its_keyframe():
    m, scene, truth, guesses = build_map(frames=3, seed=10)
    m.record_frame(7, 123, guesses[1] @ make_T(t=[0.02, 0, 0]))  # hangs on keyframe 2
    anchor = {r.frame_index: r.keyframe for r in m.export_state().trajectory}[7]
    m.record_frame(7, 123, guesses[1] @ make_T(t=[0.021, 0, 0]))  # refined later
    assert {r.frame_index: r.keyframe for r in m.export_state().trajectory}[7] == anchor


def test_export_state_is_independent_of_the_map():
    m, *_ = build_map(frames=3, seed=12, num_points=80)
    state = m.export_state()
    kf = state.keyframes[1]
    seg = next(iter(kf.point_landmarks))
    before = m.keyframes[1].point_landmarks[seg].copy()
    kf.point_landmarks[seg] = kf.point_landmarks[seg][:0]
    state.trajectory[0].keyframe = 99
    np.testing.assert_array_equal(m.keyframes[1].point_landmarks[seg], before)
    assert m.export_state().trajectory[0].keyframe != 99


def test_view_cache_is_invalidated_on_change():
    m, scene, truth, _ = build_map(frames=2, seed=11, num_points=80)
    v1 = m.landmarks()
    assert m.landmarks() is v1
    m.optimize()
    v2 = m.landmarks()
    assert v2 is not v1 and not np.array_equal(v1.p_map, v2.p_map)
    meas, vis = scene.measure(truth[1] @ make_T(t=[0.06, 0, 0]), 5)
    m.add_keyframe(meas, scene.registration(m, meas, vis, truth[1] @ make_T(t=[0.06, 0, 0])))
    assert m.landmarks() is not v2


def test_keyframe_with_too_few_reobservations_gets_weak_prior():
    scene = SyntheticScene(12, num_points=80)
    m = ObjectMap("m0")
    meas, _ = scene.measure(np.eye(4), 0)
    m.initialize(meas, segment_ids=[1])
    meas1, vis1 = scene.measure(make_T(t=[0.06, 0, 0]), 1)
    reg = scene.registration(m, meas1, vis1, make_T(t=[0.06, 0, 0]))
    m.add_keyframe(meas1, reg, segment_ids=[2])  # a novel segment only: no re-observation
    assert m.factor_counts()["PriorFactorPose3"] == 2
    diag = m.optimize()  # still determined
    assert np.isfinite(diag["error_after"])
    assert pose_delta(m.keyframe_poses()[1], make_T(t=[0.06, 0, 0]))[0] < 1e-6


def test_bad_calls_are_rejected():
    scene = SyntheticScene(13, num_points=40)
    m = ObjectMap("m0")
    meas, vis = scene.measure(np.eye(4), 0)
    with pytest.raises(RuntimeError):
        m.add_keyframe(meas, RegistrationResult(True, None, np.eye(4)))
    m.initialize(meas)
    with pytest.raises(ValueError, match="failed"):
        m.add_keyframe(meas, RegistrationResult.failure("no matches"))
    bad = RegistrationResult(
        True, None, np.eye(4), inlier_points=np.array([0]), inlier_point_landmarks=np.array([999])
    )
    with pytest.raises(ValueError, match="unknown point"):
        m.add_keyframe(meas, bad)
    meas.planes[0].plane_cam = np.zeros(4)
    with pytest.raises(ValueError, match="plane 0"):
        m.add_keyframe(meas, RegistrationResult(True, None, np.eye(4)))
    assert (
        len(m.keyframes) == 1 and m.graph.size() == m.factor_counts()["GenericStereoFactor3D"] + 3
    )


def test_keyframe_images_are_masked_to_the_map_segments():
    scene = SyntheticScene(14, num_points=40)
    meas, _ = scene.measure(np.eye(4), 0)
    meas.segment_labels[:, : K.width // 2] = 1
    depth = np.full((K.height, K.width), 1.0, np.float32)
    meas.frame = RGBDFrame(np.zeros((K.height, K.width, 3), np.uint8), depth, K, 0, 0)
    m = ObjectMap("m0", MapConfig(keep_keyframe_images=True))
    m.initialize(meas, segment_ids=[1])
    d = m.keyframes[0].depth_masked
    assert np.isfinite(d[:, : K.width // 2]).all() and np.isnan(d[:, K.width // 2 :]).all()
    assert ObjectMap("m1").keyframes == []
    plain = ObjectMap("m2")
    plain.initialize(meas)
    assert plain.keyframes[0].rgb is None


def test_graph_keys_use_symbols():
    m, *_ = build_map(frames=2, seed=15, num_points=30)
    chars = {chr(gtsam.Symbol(k).chr()) for k in m.graph.keyVector()}
    assert chars == {"x", "l", "p"}
    assert m.values.size() == 2 + m.num_point_landmarks + m.num_plane_landmarks
