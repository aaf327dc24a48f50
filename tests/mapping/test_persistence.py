"""Saving and loading maps (round trip, continuation, corrupt files) and PLY output."""

from __future__ import annotations

import json

import gtsam
import numpy as np
import pytest

from gtsam_ip.errors import InputError, OutputError
from gtsam_ip.geometry import make_T
from gtsam_ip.mapping.config import MapConfig
from gtsam_ip.mapping.object_map import ObjectMap
from gtsam_ip.mapping.persistence import load_map, save_map, write_ply

try:  # tests/mapping as a package, or rootdir-relative imports
    from .test_object_map import K, build_map, trajectory
except ImportError:
    from test_object_map import K, build_map, trajectory


@pytest.fixture(scope="module")
def built():
    m, scene, truth, _ = build_map(MapConfig(plane_points_per_observation=50), frames=3, seed=30)
    m.optimize()
    m.record_frame(9, 99, truth[2] @ make_T(t=[0.01, 0, 0]))
    return m, scene, truth


def factor_types(g: gtsam.NonlinearFactorGraph) -> list[str]:
    return [type(g.at(i)).__name__ for i in range(g.size())]


def assert_same_map(a: ObjectMap, b: ObjectMap) -> None:
    assert (a.id, a.parent, a.static, a.config) == (b.id, b.parent, b.static, b.config)
    assert sorted(a.graph.keyVector()) == sorted(b.graph.keyVector())
    assert factor_types(a.graph) == factor_types(b.graph)
    assert a.factor_counts() == b.factor_counts()
    assert abs(a.graph.error(a.values) - b.graph.error(b.values)) < 1e-9
    assert b.graph.error(a.values) == pytest.approx(a.graph.error(a.values), abs=1e-9)
    assert sorted(a.values.keys()) == sorted(b.values.keys())
    for k, T in a.keyframe_poses().items():  # noqa: N806
        np.testing.assert_array_equal(T, b.keyframe_poses()[k])
    va, vb = a.landmarks(), b.landmarks()
    for name in ("point_ids", "p_map", "descriptors", "descriptor_owner", "plane_ids"):
        np.testing.assert_array_equal(getattr(va, name), getattr(vb, name))
    np.testing.assert_allclose(va.planes_map, vb.planes_map, atol=1e-15)
    assert [(f, t) for f, t, _ in a.trajectory()] == [(f, t) for f, t, _ in b.trajectory()]
    for (_, _, Ta), (_, _, Tb) in zip(a.trajectory(), b.trajectory(), strict=True):  # noqa: N806
        np.testing.assert_array_equal(Ta, Tb)
    for ka, kb in zip(a.keyframes, b.keyframes, strict=True):
        assert (ka.number, ka.frame_index, ka.timestamp_ns, ka.segment_ids) == (
            kb.number,
            kb.frame_index,
            kb.timestamp_ns,
            kb.segment_ids,
        )
        assert ka.intrinsics == kb.intrinsics
        for s in ka.point_landmarks:
            np.testing.assert_array_equal(ka.point_landmarks[s], kb.point_landmarks[s])
            np.testing.assert_array_equal(ka.plane_landmarks[s], kb.plane_landmarks[s])
        assert set(ka.segment_clouds) == set(kb.segment_clouds)
    for j in a.plane_landmark_ids():
        np.testing.assert_array_equal(a.plane_points(j), b.plane_points(j))
    np.testing.assert_array_equal(a.model_points()[0], b.model_points()[0])
    assert a.stats == b.stats and a.frames_registered == b.frames_registered


def test_round_trip(built, tmp_path):
    m, _, _ = built
    folder = save_map(m, tmp_path / "map0")
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [
            "factors.npz",
            "graph.bin",
            "values.bin",
            "planes.json",
            "landmarks.npz",
            "keyframes.npz",
            "map.json",
        ]
    )
    loaded = load_map(folder)
    assert_same_map(m, loaded)
    assert loaded.factor_counts()["OrientedPlane3Factor"] == 6


def test_a_loaded_map_keeps_going(built, tmp_path):
    m, scene, _ = built
    save_map(m, tmp_path / "map0")
    original = load_map(tmp_path / "map0")  # two identical maps, one never saved twice
    loaded = load_map(tmp_path / "map0")
    T3 = trajectory(4)[3]  # noqa: N806
    meas, vis = scene.measure(T3, 3)
    for mm in (original, loaded):
        k = mm.add_keyframe(meas, scene.registration(mm, meas, vis, T3 @ make_T(t=[0.005, 0, 0])))
        assert k == 3
        mm.optimize()
    assert_same_map(original, loaded)
    # New landmark ids continue after the saved ones.
    assert loaded.point_landmark_ids().max() == loaded.num_point_landmarks - 1


def test_isam2_map_continues_after_load(tmp_path):
    m, scene, truth, _ = build_map(MapConfig(optimizer="isam2"), frames=3, seed=31, num_points=300)
    m.optimize()
    save_map(m, tmp_path / "m")
    loaded = load_map(tmp_path / "m")
    assert loaded.config.optimizer == "isam2"
    T3 = trajectory(4)[3]  # noqa: N806
    meas, vis = scene.measure(T3, 3)
    for mm in (m, loaded):
        mm.add_keyframe(meas, scene.registration(mm, meas, vis, T3))
        mm.optimize()
    # The loaded map's ISAM2 starts afresh (one batch of all factors) where the original
    # kept its linearisation points: equal up to ISAM2's relinearisation threshold.
    for k, T in m.keyframe_poses().items():  # noqa: N806
        np.testing.assert_allclose(T, loaded.keyframe_poses()[k], atol=1e-4)
    assert loaded.graph.size() == m.graph.size()


def test_keyframe_images_round_trip(tmp_path):
    from gtsam_ip.types import RGBDFrame

    m, scene, _, _ = build_map(MapConfig(keep_keyframe_images=True), frames=1, num_points=50)
    assert m.keyframes[0].rgb is None  # build_map's frames carry no image
    meas, _ = scene.measure(np.eye(4), 0)
    meas.frame = RGBDFrame(
        np.full((K.height, K.width, 3), 7, np.uint8),
        np.full((K.height, K.width), 1.5, np.float32),
        K,
        0,
        0,
    )
    meas.segment_labels[:10] = 1
    m2 = ObjectMap("imgs", MapConfig(keep_keyframe_images=True))
    m2.initialize(meas)
    loaded = load_map(save_map(m2, tmp_path / "m"))
    np.testing.assert_array_equal(loaded.keyframes[0].rgb, m2.keyframes[0].rgb)
    np.testing.assert_array_equal(loaded.keyframes[0].depth_masked, m2.keyframes[0].depth_masked)


def test_save_is_atomic_and_refuses_to_overwrite(built, tmp_path):
    m, _, _ = built
    save_map(m, tmp_path / "m")
    with pytest.raises(OutputError, match="exists"):
        save_map(m, tmp_path / "m")
    save_map(m, tmp_path / "m", overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["m"]  # no temporary left behind


def rewrite(folder, name, data: bytes, fix_checksum: bool) -> None:
    (folder / name).write_bytes(data)
    if fix_checksum:
        import hashlib

        doc = json.loads((folder / "map.json").read_text())
        doc["sha256"][name] = hashlib.sha256(data).hexdigest()
        (folder / "map.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("fix_checksum", [False, True])
@pytest.mark.parametrize(
    "name",
    ["factors.npz", "graph.bin", "values.bin", "planes.json", "landmarks.npz", "keyframes.npz"],
)
def test_corrupt_files_are_named(built, tmp_path, name, fix_checksum):
    m, _, _ = built
    folder = save_map(m, tmp_path / "m")
    data = (folder / name).read_bytes()
    rewrite(folder, name, data[: len(data) // 2] + b"garbage", fix_checksum)
    with pytest.raises(InputError, match=name.replace(".", r"\.")):
        load_map(folder)


@pytest.mark.parametrize(
    "name", ["map.json", "factors.npz", "graph.bin", "values.bin", "planes.json", "landmarks.npz"]
)
def test_missing_files_are_named(built, tmp_path, name):
    m, _, _ = built
    folder = save_map(m, tmp_path / "m")
    (folder / name).unlink()
    with pytest.raises(InputError, match=rf"{name.replace('.', '[.]')}: missing"):
        load_map(folder)


def test_bad_documents(built, tmp_path):
    m, _, _ = built
    folder = save_map(m, tmp_path / "m")
    with pytest.raises(InputError, match="no such map folder"):
        load_map(tmp_path / "nope")
    doc = json.loads((folder / "map.json").read_text())
    (folder / "map.json").write_text("{not json")
    with pytest.raises(InputError, match="map.json: corrupt"):
        load_map(folder)
    (folder / "map.json").write_text(json.dumps({**doc, "format_version": 99}))
    with pytest.raises(InputError, match="format version"):
        load_map(folder)
    bad_config = {**doc, "config": {**doc["config"], "optimizer": "dogleg"}}
    (folder / "map.json").write_text(json.dumps(bad_config))
    with pytest.raises(InputError, match="map.json: invalid config"):
        load_map(folder)
    no_counters = {k: v for k, v in doc.items() if k != "counters"}
    (folder / "map.json").write_text(json.dumps(no_counters))
    with pytest.raises(InputError, match="map.json: corrupt"):
        load_map(folder)
    # Values that do not cover the graph's keys (a values.bin from another map).
    other, *_ = build_map(frames=1, seed=32, num_points=10)
    save_map(other, tmp_path / "other")
    (folder / "map.json").write_text(json.dumps(doc))
    rewrite(folder, "values.bin", (tmp_path / "other" / "values.bin").read_bytes(), True)
    with pytest.raises(InputError, match="values.bin: no value"):
        load_map(folder)


def test_write_ply_is_readable_by_open3d(tmp_path):
    import open3d as o3d

    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3))
    colors = rng.integers(0, 256, (50, 3)).astype(np.uint8)
    path = write_ply(tmp_path / "cloud.ply", points, colors)
    cloud = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(cloud.points), points, atol=1e-6)
    np.testing.assert_allclose(np.asarray(cloud.colors) * 255, colors, atol=1e-3)
    triangles = np.array([[0, 1, 2], [2, 3, 4]])
    mesh_path = write_ply(tmp_path / "mesh.ply", points[:5], colors[:5], triangles)
    mesh = o3d.io.read_triangle_mesh(str(mesh_path))
    np.testing.assert_array_equal(np.asarray(mesh.triangles), triangles)
    header = mesh_path.read_bytes().split(b"end_header")[0].decode()
    assert "binary_little_endian" in header and "element face 2" in header
    with pytest.raises(OutputError):
        write_ply(path, points, colors)
    write_ply(path, points[:3], None, overwrite=True)
    assert len(o3d.io.read_point_cloud(str(path)).points) == 3
    with pytest.raises(ValueError, match="colours"):
        write_ply(tmp_path / "bad.ply", points, colors[:3])
    with pytest.raises(ValueError, match="out of range"):
        write_ply(tmp_path / "bad.ply", points[:2], None, triangles)
