"""The whole front end on ray-cast frames with known geometry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gtsam_ip.errors import ConfigError, InputError
from gtsam_ip.frontend.config import FrontendConfig
from gtsam_ip.frontend.extractor import FrontEnd
from gtsam_ip.frontend.measurements import FrameMeasurements
from gtsam_ip.frontend.planes import inlier_threshold
from gtsam_ip.io.cameras import CAMERAS

from .synthetic import Box, Scene, render, table_plane_cam, table_scene

CFG = FrontendConfig()


@pytest.fixture(scope="module")
def front_end():
    fe = FrontEnd(CFG)
    yield fe
    fe.close()


@pytest.fixture(scope="module")
def scene():
    # Keypoints come from the boxes and the floor: the table is untextured.
    boxes = [
        Box(center_xy=(-0.15, 0.85), size=(0.12, 0.10, 0.14)),
        Box(center_xy=(0.15, 0.95), size=(0.14, 0.12, 0.10), yaw=0.4),
        Box(center_xy=(0.0, 0.6), size=(0.04, 0.04, 0.04)),  # tiny: few keypoints
    ]
    return table_scene(boxes=boxes, table_textured=False)


@pytest.fixture(scope="module")
def frame(scene):
    return render(scene, seed=1)


@pytest.fixture(scope="module")
def meas(front_end, frame) -> FrameMeasurements:
    return front_end.process(frame)


def _pixels(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    col = np.rint(uv[:, 0]).astype(int)
    row = np.rint(uv[:, 1]).astype(int)
    return row, col


def test_measurements_carry_the_frame_and_timings(meas, frame):
    assert meas.frame is frame
    assert meas.frame_index == frame.index and meas.timestamp_ns == frame.timestamp_ns
    assert meas.intrinsics == frame.intrinsics
    assert {"sift", "planes", "segmentation", "total"} <= set(meas.timing_ms)
    assert all(v >= 0 for v in meas.timing_ms.values())
    assert meas.segment_labels.shape == frame.depth.shape
    assert meas.segment_labels.dtype == np.int32


def test_points_are_back_projected_keypoints_with_valid_depth(meas, frame):
    pts = meas.points
    assert 100 < len(pts) <= CFG.max_keypoints
    assert pts.descriptors.shape == (len(pts), 128) and pts.descriptors.dtype == np.float32
    row, col = _pixels(pts.uv)
    z = frame.depth[row, col]
    # The depth comes from a local fit around the sub-pixel keypoint (keypoint_depth_window):
    # close to the nearest pixel's noisy depth (noise grows with z^2), not equal to it.
    dz = np.abs(pts.p_cam[:, 2] - z)
    assert np.all(dz < 0.005 + 0.01 * z**2)
    assert np.median(dz / z**2) < 0.003
    K = frame.intrinsics.K
    proj = pts.p_cam @ K.T
    np.testing.assert_allclose(proj[:, :2] / proj[:, 2:], pts.uv, atol=1e-6)
    np.testing.assert_array_equal(pts.colors, frame.rgb[row, col])


def test_every_point_has_the_segment_of_its_pixel(meas):
    row, col = _pixels(meas.points.uv)
    np.testing.assert_array_equal(meas.points.segment, meas.segment_labels[row, col])
    for s in meas.segments:
        assert s.num_points == int(np.sum(meas.points.segment == s.id))
        assert s.num_pixels == int(np.sum(meas.segment_labels == s.id))


def test_table_is_a_plane_segment_and_boxes_are_clusters(meas, frame, scene):
    assert len(meas.planes) >= 1
    table = meas.planes[0]
    truth = table_plane_cam(scene)
    assert np.degrees(np.arccos(table.plane_cam[:3] @ truth[:3])) < 0.5
    assert abs(table.plane_cam[3] - truth[3]) < 0.002
    assert 0 < table.points_cam.shape[0] <= CFG.plane_max_points
    residual = table.points_cam @ table.plane_cam[:3] + table.plane_cam[3]
    assert np.abs(residual).max() < 0.02
    seg = meas.segment_by_id(table.segment)
    assert seg.kind == "plane" and seg.plane == 0
    assert table.num_inlier_pixels == seg.num_pixels
    # Segment ids: the planes first, then clusters by decreasing size.
    assert [s.id for s in meas.segments] == list(range(len(meas.segments)))
    kinds = [s.kind for s in meas.segments]
    assert kinds == sorted(kinds, key=lambda k: k != "plane")
    clusters = [s for s in meas.segments if s.kind == "cluster"]
    assert [s.num_pixels for s in clusters] == sorted(
        (s.num_pixels for s in clusters), reverse=True
    )
    mask = frame.ground_truth.instance_mask
    for k in range(len(scene.boxes)):
        ids, counts = np.unique(meas.segment_labels[mask == k], return_counts=True)
        best = int(ids[np.argmax(counts)])
        assert meas.segment_by_id(best).kind == "cluster"
        assert counts.max() / counts.sum() > 0.8
        on_cluster = mask[meas.segment_labels == best]
        assert np.mean(on_cluster == k) > 0.95
        centroid = meas.segment_by_id(best).centroid_cam
        row, col = np.nonzero((meas.segment_labels == best) & np.isfinite(frame.depth))
        assert (
            np.linalg.norm(
                centroid[:2] / centroid[2]
                - [
                    (col.mean() - frame.intrinsics.cx) / frame.intrinsics.fx,
                    (row.mean() - frame.intrinsics.cy) / frame.intrinsics.fy,
                ]
            )
            < 0.02
        )


def test_small_segments_are_ignored_but_kept(meas, frame):
    for s in meas.segments:
        assert s.ignored == (s.num_measurements < CFG.min_segment_measurements)
    mask = frame.ground_truth.instance_mask
    ids, counts = np.unique(meas.segment_labels[mask == 2], return_counts=True)
    tiny = meas.segment_by_id(int(ids[np.argmax(counts)]))
    assert tiny.kind == "cluster" and tiny.ignored and tiny.num_points < 20
    big = [s for s in meas.segments if s.kind == "cluster" and not s.ignored]
    assert len(big) >= 2  # the two textured boxes have enough keypoints
    # The points of an ignored segment keep its id.
    assert np.sum(meas.points.segment == tiny.id) == tiny.num_points


def test_segment_clouds_are_coloured_points_of_each_segment(meas, frame):
    assert set(meas.segment_clouds) == {s.id for s in meas.segments}
    for s in meas.segments:
        pts, rgb = meas.segment_clouds[s.id]
        assert pts.dtype == np.float64 and rgb.dtype == np.uint8
        assert pts.shape == rgb.shape and pts.shape[1] == 3
        on = meas.segment_labels[:: CFG.cloud_stride, :: CFG.cloud_stride] == s.id
        np.testing.assert_array_equal(rgb, frame.rgb[:: CFG.cloud_stride, :: CFG.cloud_stride][on])
        z = frame.depth[:: CFG.cloud_stride, :: CFG.cloud_stride][on]
        np.testing.assert_allclose(pts[:, 2], z, rtol=1e-6)
        if pts.shape[0]:
            np.testing.assert_allclose(pts.mean(axis=0), s.centroid_cam, atol=1e-6)
    table = meas.planes[0]
    pts, _ = meas.segment_clouds[table.segment]
    residual = np.abs(pts @ table.plane_cam[:3] + table.plane_cam[3])
    thr = inlier_threshold(pts[:, 2], CFG)
    # Pixels between grid cells take a cell's label when within a depth step of it.
    assert (residual < thr + CFG.cluster_distance_m).all()
    assert np.mean(residual < thr) > 0.99


def test_process_is_deterministic_across_runs_instances_and_threading(meas, frame):
    fe = FrontEnd(dataclasses.replace(CFG, threaded=False))
    try:
        again = fe.process(frame)
    finally:
        fe.close()
    with FrontEnd(CFG) as fe2:
        third = fe2.process(frame)
        fe2.close()
        fourth = fe2.process(frame)  # a closed FrontEnd restarts its worker
    for other in (again, third, fourth):
        np.testing.assert_array_equal(other.points.p_cam, meas.points.p_cam)
        np.testing.assert_array_equal(other.points.descriptors, meas.points.descriptors)
        np.testing.assert_array_equal(other.points.segment, meas.points.segment)
        np.testing.assert_array_equal(other.segment_labels, meas.segment_labels)
        assert len(other.planes) == len(meas.planes)
        for p, q in zip(other.planes, meas.planes, strict=True):
            np.testing.assert_array_equal(p.plane_cam, q.plane_cam)
            np.testing.assert_array_equal(p.points_cam, q.points_cam)
        assert [(s.id, s.num_pixels, s.num_points) for s in other.segments] == [
            (s.id, s.num_pixels, s.num_points) for s in meas.segments
        ]


def test_nan_depth_gives_nothing_and_no_error(front_end, frame):
    empty = dataclasses.replace(frame, depth=np.full_like(frame.depth, np.nan))
    m = front_end.process(empty)
    assert len(m.points) == 0 and m.points.descriptors.shape == (0, 128)
    assert m.planes == [] and m.segments == [] and m.segment_clouds == {}
    assert (m.segment_labels == -1).all()


def test_textureless_frame_has_no_points_but_planes(front_end, scene):
    flat = render(dataclasses.replace(scene, textured=False), seed=1)
    m = front_end.process(flat)
    assert len(m.points) == 0
    assert len(m.planes) >= 1 and m.segments[0].kind == "plane"
    # |S| of a plane segment is its points plus one: below 20 here, so ignored.
    assert all(s.ignored for s in m.segments)


def test_depth_out_of_range_is_invalid(frame):
    with FrontEnd(dataclasses.replace(CFG, depth_max_m=1.0)) as fe:
        m = fe.process(frame)
    assert (m.points.p_cam[:, 2] <= 1.0).all()
    assert (m.segment_labels[frame.depth > 1.0] == -1).all()


def test_bad_frames_raise_input_errors(front_end, frame):
    with pytest.raises(InputError, match="frame 0: rgb"):
        front_end.process(dataclasses.replace(frame, rgb=frame.rgb[..., 0]))
    with pytest.raises(InputError, match="depth"):
        front_end.process(dataclasses.replace(frame, depth=(frame.depth * 1000).astype(np.uint16)))
    with pytest.raises(InputError, match="differ"):
        front_end.process(dataclasses.replace(frame, depth=frame.depth[:-2]))
    small = dataclasses.replace(frame.intrinsics, width=320, height=240)
    with pytest.raises(InputError, match="intrinsics"):
        front_end.process(dataclasses.replace(frame, intrinsics=small))


def test_config_is_validated():
    with pytest.raises(ConfigError, match="unknown"):
        FrontendConfig.from_dict({"max_keypoint": 5})
    with pytest.raises(ConfigError, match="depth_min_m"):
        FrontendConfig(depth_min_m=3.0, depth_max_m=2.0)
    with pytest.raises(ConfigError, match="cluster_distance_m"):
        FrontendConfig.from_dict({"cluster_distance_m": -1.0})
    cfg = FrontendConfig.from_dict({"max_keypoints": 500, "min_segment_measurements": 10})
    assert cfg.max_keypoints == 500 and cfg.to_dict()["min_segment_measurements"] == 10


def test_scene_without_table_has_only_clusters():
    scene = Scene(
        boxes=[Box(center_xy=(0.0, 0.9), size=(0.15, 0.15, 0.15))],
        table_x=(0.0, 0.0),
        floor_z=None,
    )
    with FrontEnd(CFG) as fe:
        m = fe.process(render(scene, seed=2))
    assert m.planes == []
    assert [s.kind for s in m.segments] == ["cluster"]
    assert m.segments[0].num_points == len(m.points) > 20 and not m.segments[0].ignored


@pytest.fixture(scope="module")
def sim_frame():
    from gtsam_ip.paths import SCENES_DIR
    from gtsam_ip.sim.recorder import Recorder

    with Recorder(SCENES_DIR / "four_objects.yaml", seed=0, max_frames=1) as rec:
        return next(iter(rec.frames()))


def test_rendered_table_scene_gives_the_table_plane_and_object_clusters(sim_frame):
    with FrontEnd(CFG) as fe:
        m = fe.process(sim_frame)
    truth = sim_frame.ground_truth
    mask = truth.instance_mask
    # The table (world z = 0, normal up) is the first plane and its own segment.
    assert len(m.planes) >= 1
    table = m.planes[0]
    R, t = truth.T_world_cam[:3, :3], truth.T_world_cam[:3, 3]
    n_world = R @ table.plane_cam[:3]
    assert np.degrees(np.arccos(np.clip(n_world[2], -1, 1))) < 1.0
    assert abs(table.plane_cam[3] - n_world @ t) < 0.01  # world offset ~0: z = 0
    assert m.segment_by_id(table.segment).kind == "plane"
    assert np.mean(mask[m.segment_labels == table.segment] < 0) > 0.98
    # Every object lies mostly in one cluster, and clusters hold objects, not the table:
    # touching objects may share a cluster (deliberate under-segmentation).
    objects = [k for k in np.unique(mask) if k >= 0]
    assert len(objects) == 4
    for k in objects:
        ids, counts = np.unique(m.segment_labels[mask == k], return_counts=True)
        best = int(ids[np.argmax(counts)])
        assert best >= 0 and m.segment_by_id(best).kind == "cluster"
        assert counts.max() / counts.sum() > 0.8
        on_cluster = mask[m.segment_labels == best]
        assert np.mean(on_cluster >= 0) > 0.95
        assert not m.segment_by_id(best).ignored  # the objects are textured
    row, col = _pixels(m.points.uv)
    np.testing.assert_array_equal(m.points.segment, m.segment_labels[row, col])


def test_opencv_threads_are_set_process_wide_unless_told_not_to():
    import cv2

    before = cv2.getNumThreads()
    try:
        FrontEnd(dataclasses.replace(CFG, opencv_threads=1)).close()
        assert cv2.getNumThreads() == 1
        FrontEnd(dataclasses.replace(CFG, opencv_threads=-1)).close()
        assert cv2.getNumThreads() == 1  # left alone
        FrontEnd(dataclasses.replace(CFG, opencv_threads=0)).close()
        assert cv2.getNumThreads() == cv2.getNumberOfCPUs()
    finally:
        cv2.setNumThreads(before)


def _bench_main():
    import importlib.util

    from gtsam_ip.paths import REPO_ROOT

    spec = importlib.util.spec_from_file_location(
        "bench_frontend", REPO_ROOT / "tools" / "bench_frontend.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def test_benchmark_tool_runs_on_synthetic_frames_and_rejects_bad_input(capsys, tmp_path):
    main = _bench_main()
    assert main(["--frames", "2", "--warmup", "0"]) == 0
    out = capsys.readouterr().out
    for stage in ("sift", "planes", "segmentation", "total"):
        assert any(line.startswith(stage) for line in out.splitlines())
    assert main([str(tmp_path / "missing.mcap")]) == 1
    assert "missing.mcap" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("max_keypoint: 3\n")
    assert main(["--config", str(bad)]) == 1
    assert "unknown" in capsys.readouterr().err


def test_a_distorted_camera_gives_undistorted_points_and_planes():
    """A camera with the TUM freiburg1 lens (k1 = 0.26): with its distortion the table plane
    and the points on it come out exact; read as a plain pinhole they do not."""
    fr1 = CAMERAS["tum-fr1"].intrinsics
    scene = table_scene()
    frame = render(scene, fr1, noise=False, seed=1)
    truth = table_plane_cam(scene)
    errors = {}
    with FrontEnd(dataclasses.replace(CFG, threaded=False)) as fe:
        for name, intr in (("distorted", fr1), ("pinhole", fr1.pinhole())):
            m = fe.process(dataclasses.replace(frame, intrinsics=intr))
            plane = m.planes[0].plane_cam
            angle = np.degrees(np.arccos(min(1.0, abs(float(plane[:3] @ truth[:3])))))
            on_table = m.points.p_cam[m.points.segment == 0]
            distance = np.abs(on_table @ truth[:3] + truth[3])
            errors[name] = (angle, abs(plane[3] - truth[3]), float(np.median(distance)))
    angle, offset, distance = errors["distorted"]
    assert angle < 0.01 and offset < 1e-4 and distance < 1e-5
    angle, offset, distance = errors["pinhole"]
    assert angle > 0.2 and offset > 2e-3 and distance > 5e-4


def test_sift_started_ahead_gives_the_same_measurements(frame, meas):
    """The frame loop starts the next frame's SIFT while it maps the current one."""
    with FrontEnd(CFG) as fe:
        fe.prefetch(frame)
        ahead = fe.process(frame)
        np.testing.assert_array_equal(ahead.points.uv, meas.points.uv)
        np.testing.assert_array_equal(ahead.points.descriptors, meas.points.descriptors)
        # Started for another frame than the one processed: dropped, not mixed in.
        other = dataclasses.replace(frame, rgb=np.ascontiguousarray(frame.rgb[:, ::-1]))
        fe.prefetch(other)
        again = fe.process(frame)
        np.testing.assert_array_equal(again.points.uv, meas.points.uv)
        # A frame the front end rejects is not started; process says why, as always.
        bad = dataclasses.replace(frame, rgb=frame.rgb[:, :, 0])
        fe.prefetch(bad)
        with pytest.raises(InputError, match="rgb must be"):
            fe.process(bad)
