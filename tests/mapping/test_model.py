"""The map's model: segment clouds fused in the map frame, voxel grid, TSDF mesh."""

from __future__ import annotations

import numpy as np

from gtsam_ip.geometry import inv_T, make_T, transform_points
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.model import voxel_downsample
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.types import RGBDFrame

try:  # tests/mapping as a package, or rootdir-relative imports
    from .test_object_map import K, SyntheticScene, rot
except ImportError:
    from test_object_map import K, SyntheticScene, rot

T1 = make_T(rot([0.02, -0.05, 0.01]), [0.07, -0.02, 0.03])


def static_cloud(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Coloured points on the faces of a box 1 m in front of the first camera (map frame)."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-0.1, 0.1, (400, 2)) + 0.00037  # faces off the voxel grid
    face = rng.integers(0, 3, 400)
    p = np.zeros((400, 3))
    p[face == 0] = np.c_[u[face == 0], np.full((face == 0).sum(), -0.1)]
    p[face == 1] = np.c_[np.full((face == 1).sum(), -0.1), u[face == 1]]
    p[face == 2] = np.c_[u[face == 2, 0], np.full((face == 2).sum(), -0.1), u[face == 2, 1]]
    return p + [0.00041, 0.00043, 1.00047], rng.integers(0, 256, (400, 3)).astype(np.uint8)


def two_keyframe_map(config=MapConfig(), segment_ids=None):  # noqa: B008
    """A map of two noise-free keyframes whose segment 1 cloud is the same static box."""
    scene = SyntheticScene(20, num_points=200)
    cloud, colors = static_cloud()
    m = ObjectMap("m0", config)
    meas0, _ = scene.measure(np.eye(4), 0, noise=False)
    meas0.segment_clouds[1] = (cloud.copy(), colors)
    m.initialize(meas0, segment_ids)
    meas1, vis1 = scene.measure(T1, 1, noise=False)
    meas1.segment_clouds[1] = (transform_points(inv_T(T1), cloud), colors)
    m.add_keyframe(meas1, scene.registration(m, meas1, vis1, T1), segment_ids)
    return m, cloud, colors


def test_voxel_downsample_averages_per_voxel():
    p = np.array([[0.0001, 0, 0], [0.0009, 0, 0], [0.0015, 0, 0]])
    c = np.array([[0, 0, 0], [100, 50, 10], [255, 255, 255]], np.uint8)
    q, qc = voxel_downsample(p, c, 0.001)
    np.testing.assert_allclose(q, [[0.0005, 0, 0], [0.0015, 0, 0]])
    np.testing.assert_array_equal(qc, [[50, 25, 5], [255, 255, 255]])
    same, same_c = voxel_downsample(p, c, 0.0)
    np.testing.assert_array_equal(same, p) and np.testing.assert_array_equal(same_c, c)
    empty, empty_c = voxel_downsample(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), 0.01)
    assert empty.shape == (0, 3) and empty_c.dtype == np.uint8


def test_model_points_of_two_keyframes_coincide_in_the_map_frame():
    m, cloud, colors = two_keyframe_map(segment_ids=[1])
    m.optimize()
    points, rgb = m.model_points(voxel_m=0.0)
    n = len(cloud)
    assert points.shape == (2 * n, 3) and rgb.dtype == np.uint8
    np.testing.assert_allclose(points[:n], cloud, atol=1e-9)
    np.testing.assert_allclose(points[n:], cloud, atol=1e-6)  # through the optimised X(1)
    np.testing.assert_array_equal(rgb[n:], colors)
    # The voxel grid merges the two copies: as many voxels as for one copy.
    merged, _ = m.model_points(voxel_m=0.001)
    assert len(merged) == len(voxel_downsample(cloud, colors, 0.001)[0]) > n // 2
    assert len(m.model_points()[0]) <= n  # the configured voxel (3 mm)


def test_model_uses_only_the_segments_added_to_the_map():
    m, cloud, _ = two_keyframe_map(segment_ids=[2])
    points, _ = m.model_points(voxel_m=0.0)
    assert len(points) > 0
    # No box point (segment 1) made it into a map built from segment 2 only.
    d = np.linalg.norm(points[:, None, :] - cloud[None, :, :], axis=2).min(axis=1)
    assert d.min() > 1e-3
    assert all(set(kf.segment_clouds) == {2} for kf in m.keyframes)


def test_model_follows_an_optimised_keyframe_pose():
    m, cloud, _ = two_keyframe_map(segment_ids=[1, 2])
    before, _ = m.model_points(voxel_m=0.0)
    # A wrong registration of a third keyframe: the model is off until optimisation.
    scene = SyntheticScene(20, num_points=200)
    T2 = T1 @ make_T(t=[0.06, 0, 0])  # noqa: N806
    meas2, vis2 = scene.measure(T2, 2, noise=False)
    meas2.segment_clouds[1] = (
        transform_points(inv_T(T2), cloud),
        np.zeros((len(cloud), 3), np.uint8),
    )
    wrong = T2 @ make_T(t=[0.01, 0, 0])
    m.add_keyframe(meas2, scene.registration(m, meas2, vis2, wrong), segment_ids=[1])
    off = m.model_points(voxel_m=0.0)[0][-len(cloud) :]
    assert np.abs(off - cloud).max() > 5e-3
    m.optimize()
    fixed = m.model_points(voxel_m=0.0)[0][-len(cloud) :]
    np.testing.assert_allclose(fixed, cloud, atol=1e-6)
    assert len(before) < len(m.model_points(voxel_m=0.0)[0])


def test_tsdf_mesh_integrates_masked_keyframes():
    scene = SyntheticScene(21, num_points=200)
    m = ObjectMap("m0", MapConfig(keep_keyframe_images=True, tsdf_voxel_m=0.01, tsdf_trunc_m=0.03))
    poses = [np.eye(4), make_T(t=[0.06, 0, 0])]
    rng = np.random.default_rng(0)
    for f, T in enumerate(poses):  # noqa: N806
        meas, vis = scene.measure(T, f, noise=False)
        # A wall 1 m in front of both cameras; only the left image half is segment 1.
        depth = np.full((K.height, K.width), 1.0, np.float32)
        rgb = rng.integers(0, 256, (K.height, K.width, 3)).astype(np.uint8)
        meas.frame = RGBDFrame(rgb, depth, K, meas.timestamp_ns, f)
        meas.segment_labels[:, : K.width // 2] = 1
        if f == 0:
            m.initialize(meas, segment_ids=[1])
        else:
            m.add_keyframe(meas, scene.registration(m, meas, vis, T), segment_ids=[1])
    vertices, triangles, colors = m.tsdf_mesh()
    assert len(vertices) > 1000 and len(triangles) > 1000
    assert vertices.shape == colors.shape and colors.dtype == np.uint8
    assert np.abs(vertices[:, 2] - 1.0).max() < 0.005
    # Left halves: x <= 0 in camera 0, x <= 0.06 in the map for camera 1.
    half = K.cx / K.fx
    assert vertices[:, 0].max() < 0.06 + 0.01 and vertices[:, 0].min() > -half - 0.01
    assert vertices[:, 0].max() > 0.03  # camera 1's contribution is there
    # Without kept images there is nothing to integrate.
    plain, _, _ = two_keyframe_map()
    assert plain.tsdf_mesh()[0].shape == (0, 3)


def test_tsdf_mesh_undoes_lens_distortion():
    """A tilted wall seen through a distorting lens (freiburg1's coefficients): the mesh lies
    on the wall once the images are remapped to the pinhole."""
    from gtsam_ip.frontend.features import pixel_rays

    lens = K.with_distortion((0.2624, -0.9531, -0.0054, 0.0026, 1.1633))
    rays = pixel_rays(lens).astype(float)
    n, d = np.array([np.sin(0.5), 0.0, np.cos(0.5)]), -1.0  # n . x + d = 0, 1 m away
    depth = (-d / (rays[..., 0] * n[0] + n[2])).astype(np.float32)  # z of each pixel's ray
    scene = SyntheticScene(22, num_points=100)
    meas, _ = scene.measure(np.eye(4), 0, noise=False)
    meas.intrinsics = lens
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (K.height, K.width, 3)).astype(np.uint8)
    meas.frame = RGBDFrame(rgb, depth, lens, meas.timestamp_ns, 0)
    meas.segment_labels[:] = 1
    m = ObjectMap("m0", MapConfig(keep_keyframe_images=True, tsdf_voxel_m=0.01, tsdf_trunc_m=0.03))
    m.initialize(meas, segment_ids=[1])
    vertices, _, _ = m.tsdf_mesh()
    assert len(vertices) > 1000
    off = np.abs(vertices @ n + d)
    assert np.percentile(off, 95) < 0.006, np.percentile(off, 95)


def _depth_of(points_cam: np.ndarray, background_m: float) -> np.ndarray:
    """A depth image of ``points_cam`` (each drawn as a 5 px square, the nearest kept) in
    front of a wall ``background_m`` away."""
    depth = np.full((K.height, K.width), background_m, np.float32)
    z = points_cam[:, 2]
    u = np.rint(points_cam[:, 0] / z * K.fx + K.cx).astype(int)
    v = np.rint(points_cam[:, 1] / z * K.fy + K.cy).astype(int)
    for a, b, d in sorted(zip(u, v, z, strict=True), key=lambda t: -t[2]):
        depth[max(b - 2, 0) : b + 3, max(a - 2, 0) : a + 3] = d
    return depth


def test_a_carve_drops_the_model_points_a_frame_sees_through_and_keeps_the_rest():
    from gtsam_ip.mapping.model import free_space_test

    m, cloud, colors = two_keyframe_map(segment_ids=[1])
    # A neighbour the first keyframe's segment held: a slab 5 cm in front of the box.
    rng = np.random.default_rng(3)
    slab = np.c_[rng.uniform(-0.05, 0.05, (60, 2)), np.full(60, 0.85)]
    kf = m.keyframes[0]
    p_cam, rgb = kf.segment_clouds[1]
    kf.segment_clouds[1] = (np.vstack([p_cam, slab]), np.vstack([rgb, colors[:60]]))
    before = len(m.model_points(0.0)[0])
    # The frame sees the box where it was and, where the slab stood, the box behind it.
    depth = _depth_of(cloud, background_m=2.0)
    dropped, total = m.carve_model(np.eye(4), free_space_test(depth, K, 0.02, 1))
    assert total == before
    assert dropped == 60  # the slab, every point of it, and none of the box
    np.testing.assert_allclose(np.sort(kf.segment_clouds[1][0][:, 2])[0], cloud[:, 2].min())
    assert len(m.model_points(0.0)[0]) == before - 60
    # Seen again, nothing more goes.
    assert m.carve_model(np.eye(4), free_space_test(depth, K, 0.02, 1))[0] == 0


def test_a_carve_that_would_drop_too_much_drops_nothing():
    from gtsam_ip.mapping.model import free_space_test

    m, cloud, _ = two_keyframe_map(MapConfig(carve_max_fraction=0.5), segment_ids=[1])
    before = len(m.model_points(0.0)[0])
    # A frame whose pose is 30 cm off (the camera nearer): it sees through the model.
    depth = _depth_of(cloud, background_m=2.0)
    far = make_T(np.eye(3), [0.0, 0.0, 0.3])
    assert m.carve_model(far, free_space_test(depth, K, 0.02, 1)) == (0, before)
    assert len(m.model_points(0.0)[0]) == before
    # Allowed to drop everything, it does.
    m.config = MapConfig(carve_max_fraction=1.0)
    assert m.carve_model(far, free_space_test(depth, K, 0.02, 1))[0] > 0.9 * before
