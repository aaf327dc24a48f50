"""TUM RGB-D folders: round trips, association, ground-truth interpolation, the benchmark's
own layout and every error case."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gtsam_ip.errors import ConfigError, FormatError, InputError, OutputError
from gtsam_ip.io.registry import detect_format, open_sequence, write_sequence
from gtsam_ip.io.source import ReadOptions, WriteOptions
from gtsam_ip.io.tum import TumSource, TumWriter
from gtsam_ip.io.tum_trajectory import (
    associate,
    format_timestamp,
    interpolate_poses,
    parse_timestamp_ns,
    read_tum_trajectory,
    read_tum_trajectory_ns,
    write_tum_trajectory,
    write_tum_trajectory_ns,
)
from gtsam_ip.types import (
    FETCH_HEAD_CAMERA,
    FrameGroundTruth,
    Intrinsics,
    ObjectInfo,
    RGBDFrame,
    SequenceGroundTruth,
)

SMALL = Intrinsics(fx=60.0, fy=61.5, cx=31.5, cy=23.25, width=64, height=48)
FREIBURG1 = Intrinsics(fx=517.3, fy=516.5, cx=318.6, cy=255.3, width=640, height=480)
T0_NS = 1_700_000_000_123_456_789  # not whole microseconds: exercises exact stamps


def random_pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    T[:3, 3] = rng.uniform(-2.0, 2.0, 3)
    return T


def box_mesh(size: float) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    vertices = (corners - 0.5) * size + np.array([1e-9, 0.1234567891234, -3.3e-5])
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1]]
    faces += [[2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return vertices, np.array(faces, dtype=np.int64)


def make_frames(n: int, intrinsics: Intrinsics = SMALL, seed: int = 0) -> list[RGBDFrame]:
    """Frames at 15 Hz with NaN/zero/negative/far depth, object poses and masks."""
    rng = np.random.default_rng(seed)
    h, w = intrinsics.height, intrinsics.width
    frames = []
    for k in range(n):
        depth = rng.uniform(0.3, 4.0, (h, w)).astype(np.float32)
        depth[0, :5] = [np.nan, 0.0, -1.0, 20.0, np.inf]
        mask = rng.integers(-1, 3, (h, w)).astype(np.int32)
        objects = {"box_a": random_pose(rng)}
        if k % 2 == 0:
            objects["duck.v2"] = random_pose(rng)
        gt = FrameGroundTruth(
            T_world_cam=None if k == 2 else random_pose(rng),
            T_world_obj=objects,
            instance_mask=mask,
        )
        frames.append(
            RGBDFrame(
                rgb=rng.integers(0, 256, (h, w, 3), dtype=np.uint8),
                depth=depth,
                intrinsics=intrinsics,
                timestamp_ns=T0_NS + k * 66_666_667,
                index=k,
                frame_id="cam_optical",
                ground_truth=gt,
            )
        )
    return frames


def make_scene() -> SequenceGroundTruth:
    v0, f0 = box_mesh(0.05)
    v1, f1 = box_mesh(0.08)
    return SequenceGroundTruth(
        objects=[
            ObjectInfo("box_a", 0, {"type": "box", "size": [0.05] * 3}, v0, f0),
            ObjectInfo("duck.v2", 1, {"type": "mesh", "file": "duck.obj"}, v1, f1),
            ObjectInfo("ghost", 2, {"type": "sphere", "radius": 0.02}),
        ],
        scene={"scene_file": "two_objects.yaml", "seed": 7, "noise": {"depth_sigma": 0.001}},
    )


def write_tum(path: Path, frames, gt=None) -> int:
    return TumWriter().write(path, (f for f in frames), gt)


# --------------------------------------------------------------------------- round trip


def test_round_trip_keeps_images_stamps_intrinsics_and_ground_truth(tmp_path):
    frames, scene = make_frames(4), make_scene()
    out = tmp_path / "seq"
    assert write_tum(out, frames, scene) == 4
    assert detect_format(out) == "tum"
    source = open_sequence(out)
    assert isinstance(source, TumSource)
    assert len(source) == 4 and source.intrinsics == SMALL
    for written, read in zip(frames, source, strict=True):
        assert read.timestamp_ns == written.timestamp_ns
        assert read.frame_id == "cam_optical"
        np.testing.assert_array_equal(read.rgb, written.rgb)
        assert read.depth.dtype == np.float32
        valid = np.isfinite(written.depth) & (written.depth > 0) & (written.depth < 13.1)
        np.testing.assert_array_equal(np.isfinite(read.depth), valid)
        err = np.abs(read.depth[valid] - written.depth[valid])
        assert err.max() <= 0.5 / 5000 + 1e-6
        gt_w, gt_r = written.ground_truth, read.ground_truth
        if gt_w.T_world_cam is None:
            assert gt_r.T_world_cam is None
        else:
            np.testing.assert_allclose(gt_r.T_world_cam, gt_w.T_world_cam, atol=1e-10)
        assert set(gt_r.T_world_obj) == set(gt_w.T_world_obj)
        for name, T in gt_w.T_world_obj.items():
            np.testing.assert_allclose(gt_r.T_world_obj[name], T, atol=1e-10)
        np.testing.assert_array_equal(gt_r.instance_mask, gt_w.instance_mask)
        assert gt_r.instance_mask.dtype == np.int32
    read_scene = source.ground_truth
    assert read_scene.scene == scene.scene
    assert [o.to_dict(with_mesh=False) for o in read_scene.objects] == [
        o.to_dict(with_mesh=False) for o in scene.objects
    ]
    for a, b in zip(scene.objects, read_scene.objects, strict=True):
        if a.mesh_vertices is None:
            assert b.mesh_vertices is None and b.mesh_triangles is None
        else:
            np.testing.assert_array_equal(b.mesh_vertices, a.mesh_vertices)
            np.testing.assert_array_equal(b.mesh_triangles, a.mesh_triangles)


def test_written_folder_has_the_tum_layout(tmp_path):
    frames = make_frames(3)
    out = tmp_path / "seq"
    write_tum(out, frames, make_scene())
    first = frames[0].timestamp_ns
    name = f"{first // 10**9}.{first % 10**9 // 1000:06d}"
    assert (out / "rgb" / f"{name}.png").is_file()
    raw = cv2.imread(str(out / "depth" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    d = frames[0].depth
    assert raw[0, :5].tolist() == [0, 0, 0, 0, 0]  # NaN, 0, negative, beyond 13.1 m, inf
    assert raw[1, 7] == round(float(d[1, 7]) * 5000)
    bgr = cv2.imread(str(out / "rgb" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(bgr[..., ::-1], frames[0].rgb)
    rows = [ln for ln in (out / "rgb.txt").read_text().splitlines() if not ln.startswith("#")]
    assert rows[0] == f"{format_timestamp(first)} rgb/{name}.png"
    assert rows[0].split()[0] == "1700000000.123456789"
    camera = json.loads((out / "camera.json").read_text())
    assert camera["frame_id"] == "cam_optical" and camera["depth_scale"] == 5000
    scene = json.loads((out / "ground_truth" / "scene.json").read_text())
    assert [o["mesh_file"] for o in scene["objects"]] == [
        "meshes/box_a.ply",
        "meshes/duck.v2.ply",
        None,
    ]
    assert "mesh" not in scene["objects"][0]
    assert (out / "ground_truth" / "objects" / "duck.v2.tum").is_file()
    mask = cv2.imread(str(out / "ground_truth" / "instance_mask" / f"{name}.png"), -1)
    assert mask.dtype == np.uint16
    np.testing.assert_array_equal(mask.astype(np.int32) - 1, frames[0].ground_truth.instance_mask)
    # Only frames with a camera pose are in groundtruth.txt (frame 2 has none).
    stamps, _ = read_tum_trajectory_ns(out / "groundtruth.txt")
    assert stamps.tolist() == [f.timestamp_ns for f in frames if f.index != 2]
    assert not list(tmp_path.glob(".*partial*"))


def test_round_trip_640x480_through_the_registry(tmp_path):
    frames = make_frames(2, FETCH_HEAD_CAMERA, seed=3)
    for f in frames:
        f.ground_truth = None
    out = tmp_path / "big"
    assert write_sequence(out, iter(frames)) == 2
    source = open_sequence(out, "tum")
    assert source.intrinsics == FETCH_HEAD_CAMERA
    for written, read in zip(frames, source, strict=True):
        assert read.ground_truth is None
        np.testing.assert_array_equal(read.rgb, written.rgb)
        assert read.rgb.shape == (480, 640, 3)
    assert source.ground_truth is None


def test_frames_without_ground_truth_write_no_ground_truth(tmp_path):
    frames = make_frames(2)
    for f in frames:
        f.ground_truth = None
    write_tum(tmp_path / "s", frames)
    assert not (tmp_path / "s" / "groundtruth.txt").exists()
    assert not (tmp_path / "s" / "ground_truth").exists()
    assert TumSource(tmp_path / "s", ReadOptions())[0].ground_truth is None


def test_depth_scale_option_overrides_the_file(tmp_path):
    write_tum(tmp_path / "s", make_frames(1))
    default = TumSource(tmp_path / "s")[0].depth
    scaled = TumSource(tmp_path / "s", ReadOptions(depth_scale=1000.0))[0].depth
    np.testing.assert_allclose(scaled, default * 5.0, rtol=1e-6)


# --------------------------------------------------------------------------- association


def associate_reference(first, second, max_diff):
    """TUM associate.py's rule written out naively: all candidates, greedy by difference."""
    candidates = sorted((abs(a - b), a, b) for a in first for b in second if abs(a - b) < max_diff)
    free_a, free_b, matches = set(first), set(second), []
    for _, a, b in candidates:
        if a in free_a and b in free_b:
            free_a.remove(a)
            free_b.remove(b)
            matches.append((a, b))
    return sorted(matches)


@pytest.mark.parametrize("seed", range(5))
def test_association_matches_the_reference_rule_on_jittered_stamps(seed):
    rng = np.random.default_rng(seed)
    n = 200
    base = 1_305_031_102_000_000_000 + np.arange(n) * 33_333_333
    rgb = base + rng.integers(-8_000_000, 8_000_000, n)
    depth = base + rng.integers(-25_000_000, 25_000_000, n)  # some beyond 20 ms
    keep = rng.random(n) > 0.1  # dropped depth frames
    rgb, depth = [int(t) for t in rgb], [int(t) for t in depth[keep]]
    pairs = associate(rgb, depth, 20_000_000)
    got = [(rgb[i], depth[j]) for i, j in pairs]
    assert got == associate_reference(rgb, depth, 20_000_000)
    assert len({j for _, j in pairs}) == len(pairs)  # each depth at most once
    assert 0 < len(pairs) < n


def test_association_prefers_the_closest_and_uses_each_depth_once():
    # Two rgb stamps both within tolerance of one depth: the closer wins it.
    pairs = associate([100, 110, 300], [108, 295, 500], 20)
    assert pairs == [(1, 0), (2, 1)]


def test_reader_associates_jittered_folders(tmp_path):
    frames = make_frames(5)
    write_tum(tmp_path / "s", frames)
    # Shift depth stamps by up to 15 ms and drop one of them.
    depth_txt = tmp_path / "s" / "depth.txt"
    lines = [ln for ln in depth_txt.read_text().splitlines() if not ln.startswith("#")]
    shifted = []
    for k, line in enumerate(lines):
        if k == 3:
            continue
        stamp, name = line.split()
        new = parse_timestamp_ns(stamp) + (15_000_000 if k % 2 else -9_000_000)
        shifted.append(f"{format_timestamp(new)} {name}")
    depth_txt.write_text("# depth maps\n" + "\n".join(shifted) + "\n")
    source = TumSource(tmp_path / "s")
    assert len(source) == 4
    assert [f.timestamp_ns for f in source] == [f.timestamp_ns for f in frames if f.index != 3]
    with pytest.raises(FormatError, match="no rgb/depth pairs within 0.005 s"):
        TumSource(tmp_path / "s", ReadOptions(sync_tolerance_s=0.005))


# --------------------------------------------------------------------------- ground truth


def constant_motion(t_s: np.ndarray) -> list[np.ndarray]:
    """A screw motion: linear translation and a constant angular velocity."""
    omega = np.array([0.3, -0.5, 0.8])
    R0 = Rotation.from_rotvec([0.2, 0.1, -0.4])
    poses = []
    for t in t_s:
        T = np.eye(4)
        T[:3, :3] = (R0 * Rotation.from_rotvec(omega * t)).as_matrix()
        T[:3, 3] = [1.0 + 0.4 * t, -0.2 * t, 0.5]
        poses.append(T)
    return poses


def test_interpolation_is_exact_for_constant_motion():
    sample_ns = np.arange(0, 1_000_000_000, 10_000_000, dtype=np.int64)  # 100 Hz
    samples = np.array(constant_motion(sample_ns / 1e9))
    query = [3_000_000, 500_000_000, 512_345_678, 990_000_000]
    got = interpolate_poses(sample_ns, samples, query, 20_000_000)
    for T, want in zip(got, constant_motion(np.array(query) / 1e9), strict=True):
        np.testing.assert_allclose(T, want, atol=1e-12)


def test_interpolation_takes_the_nearest_sample_within_the_tolerance_else_none():
    sample_ns = np.array([0, 10, 20, 100, 110], dtype=np.int64)
    samples = np.array(constant_motion(sample_ns / 1e9))
    query = [-21, -1, 5, 60, 95, 110, 111, 131]
    got = interpolate_poses(sample_ns, samples, query, 20)
    # Interpolated between two close samples, else (at the ends, beside a gap) the nearest
    # sample within the tolerance as the benchmark's tools associate, else nothing.
    assert [T is None for T in got] == [True, False, False, True, False, False, False, True]
    np.testing.assert_array_equal(got[1], samples[0])
    np.testing.assert_array_equal(got[4], samples[3])
    np.testing.assert_array_equal(got[5], samples[4])
    np.testing.assert_array_equal(got[6], samples[4])


def test_reader_interpolates_groundtruth_at_rgb_stamps(tmp_path):
    frames = make_frames(4)
    for f in frames:
        f.ground_truth = None
    write_tum(tmp_path / "s", frames)
    # A 100 Hz ground truth around the frames with a gap around the third frame.
    t0 = frames[0].timestamp_ns
    sample_ns = np.arange(t0 - 50_000_000, t0 + 300_000_000, 10_000_000, dtype=np.int64)
    gap = np.abs(sample_ns - frames[2].timestamp_ns) < 30_000_000
    sample_ns = sample_ns[~gap]
    rel_s = (sample_ns - t0) / 1e9
    write_tum_trajectory_ns(tmp_path / "s" / "groundtruth.txt", sample_ns, constant_motion(rel_s))
    source = TumSource(tmp_path / "s")
    for frame in source:
        T = frame.ground_truth.T_world_cam
        if frame.index == 2:
            assert T is None
        else:
            (want,) = constant_motion(np.array([(frame.timestamp_ns - t0) / 1e9]))
            np.testing.assert_allclose(T, want, atol=1e-9)
    assert source.describe()["camera_poses"] == 3


# --------------------------------------------------------------------------- trajectory files


def test_trajectory_file_round_trip_and_evo_style_parsing(tmp_path):
    rng = np.random.default_rng(1)
    stamps = [1305031102.175304, 1305031102.211214, 1305031102.243211]
    poses = [random_pose(rng) for _ in stamps]
    path = tmp_path / "traj.txt"
    write_tum_trajectory(path, stamps, poses)
    t, T = read_tum_trajectory(path)
    assert t.tolist() == stamps
    np.testing.assert_allclose(T, np.array(poses), atol=1e-10)
    # evo reads TUM files as 8 whitespace-separated columns with '#' comments.
    table = np.loadtxt(path, comments="#")
    assert table.shape == (3, 8)
    first = path.read_text().splitlines()[1].split()
    assert first[0] == "1305031102.175304000"  # 9 decimals for every stamp
    assert all(len(v.lstrip("-").replace(".", "").lstrip("0")) >= 9 for v in first[1:4])
    # Overwrites atomically.
    write_tum_trajectory(path, stamps[:1], poses[:1])
    assert read_tum_trajectory(path)[1].shape == (1, 4, 4)


def test_timestamps_are_parsed_without_float_drift():
    assert parse_timestamp_ns("1305031102.175304") == 1305031102175304000
    assert parse_timestamp_ns("1305031102.1753") == 1305031102175300000
    assert parse_timestamp_ns("0.000000001") == 1
    assert int(float("1305031102.175304") * 1e9) != 1305031102175304000  # what we avoid
    assert format_timestamp(1305031102175304000) == "1305031102.175304000"
    assert format_timestamp(1305031102175304000, 6) == "1305031102.175304"
    assert format_timestamp(5) == format_timestamp(5, 6) == "0.000000005"
    with pytest.raises(ValueError):
        parse_timestamp_ns("nan")


# --------------------------------------------------------------------------- the benchmark layout

BENCH_RGB = """\
# color images
# file: 'rgbd_dataset_freiburg1_xyz.bag'
# timestamp filename
1305031102.175304 rgb/1305031102.175304.png
1305031102.211214 rgb/1305031102.211214.png
1305031102.243211 rgb/1305031102.243211.png
1305031102.275326 rgb/1305031102.275326.png
"""
BENCH_DEPTH = """\
# depth maps
# file: 'rgbd_dataset_freiburg1_xyz.bag'
# timestamp filename
1305031102.160407 depth/1305031102.160407.png
1305031102.226738 depth/1305031102.226738.png
1305031102.262886 depth/1305031102.262886.png
1305031102.295279 depth/1305031102.295279.png
"""
BENCH_GT = """\
# ground truth trajectory
# file: 'rgbd_dataset_freiburg1_xyz.bag'
# timestamp tx ty tz qx qy qz qw
1305031102.1700 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248
1305031102.1800 1.3410 0.6270 1.6580 0.6574 0.6126 -0.2949 -0.3248
1305031102.2100 1.3420 0.6280 1.6590 0.6574 0.6126 -0.2949 -0.3248
1305031102.2200 1.3430 0.6290 1.6600 0.6574 0.6126 -0.2949 -0.3248
"""


def make_benchmark_folder(root: Path, size=(64, 48)) -> Path:
    """A folder laid out exactly as the TUM benchmark's fr1 sequences."""
    folder = root / "rgbd_dataset_freiburg1_xyz"
    (folder / "rgb").mkdir(parents=True)
    (folder / "depth").mkdir()
    (folder / "rgb.txt").write_text(BENCH_RGB)
    (folder / "depth.txt").write_text(BENCH_DEPTH)
    (folder / "groundtruth.txt").write_text(BENCH_GT)
    (folder / "accelerometer.txt").write_text("# accelerometer data\n1305031102.1 0 0 9.8\n")
    w, h = size
    for k, line in enumerate(BENCH_RGB.splitlines()[3:]):
        img = np.full((h, w, 3), (10 * k, 100, 200), np.uint8)
        cv2.imwrite(str(folder / line.split()[1]), img)  # BGR on disk
    for k, line in enumerate(BENCH_DEPTH.splitlines()[3:]):
        raw = np.full((h, w), 5000 + 1000 * k, np.uint16)
        raw[0, 0] = 0
        cv2.imwrite(str(folder / line.split()[1]), raw)
    return folder


def test_reads_the_benchmark_layout(tmp_path):
    folder = make_benchmark_folder(tmp_path)
    small_fr1 = Intrinsics(517.3, 516.5, 318.6, 255.3, 64, 48)
    source = open_sequence(folder, options=ReadOptions(intrinsics=small_fr1))
    assert isinstance(source, TumSource)
    # Greedy by difference: 275326-262886 (12.4 ms) first, then 175304-160407 (14.9 ms),
    # 211214-226738 (15.5 ms); 243211's candidates (226738, 262886) are taken by then.
    assert len(source) == 3
    assert source.timestamps_ns == [1305031102175304000, 1305031102211214000, 1305031102275326000]
    frame = source[1]
    assert frame.rgb[0, 0].tolist() == [200, 100, 10]  # RGB order from BGR on disk
    assert np.isnan(frame.depth[0, 0]) and frame.depth[1, 1] == pytest.approx(6000 / 5000)
    # Frame 0 at .175304 lies between gt .1700 and .1800; frame 1 at .211214 between .21, .22.
    T = frame.ground_truth.T_world_cam
    a = (0.211214 - 0.21) / 0.01
    np.testing.assert_allclose(T[:3, 3], [1.342 + a * 0.001, 0.628 + a * 0.001, 1.659 + a * 0.001])
    q = np.array([0.6574, 0.6126, -0.2949, -0.3248])
    np.testing.assert_allclose(T[:3, :3], Rotation.from_quat(q / np.linalg.norm(q)).as_matrix())
    assert source[2].ground_truth.T_world_cam is None  # .275326: past the last sample
    assert source.ground_truth is None


def test_benchmark_layout_with_an_intrinsics_file(tmp_path):
    folder = make_benchmark_folder(tmp_path)
    cam = tmp_path / "fr1.json"
    cam.write_text(
        json.dumps({"fx": 517.3, "fy": 516.5, "cx": 318.6, "cy": 255.3, "width": 64, "height": 48})
    )
    source = TumSource(folder, ReadOptions(intrinsics_file=cam))
    assert source.intrinsics.fx == 517.3 and source.describe()["intrinsics_from"] == str(cam)


def test_missing_intrinsics_say_how_to_give_them(tmp_path):
    folder = make_benchmark_folder(tmp_path)
    with pytest.raises(InputError, match="no camera intrinsics: for the TUM benchmark") as info:
        TumSource(folder)
    message = str(info.value)
    assert str(folder) in message and "\n" not in message
    for option in ("--camera tum-fr1, tum-fr2 or tum-fr3", "--intrinsics FX", "--distortion"):
        assert option in message
    assert "(this looks like freiburg1: --camera tum-fr1)" in message
    # The benchmark's lists name the bag they come from, whatever the folder is called.
    renamed = folder.rename(tmp_path / "piece")
    with pytest.raises(InputError, match=r"this looks like freiburg1: --camera tum-fr1"):
        TumSource(renamed)


def test_intrinsics_json_in_the_folder_is_used(tmp_path):
    folder = make_benchmark_folder(tmp_path)
    (folder / "intrinsics.json").write_text(
        json.dumps(
            {"width": 64, "height": 48, "intrinsic_matrix": [500, 0, 0, 0, 501, 0, 32, 24, 1]}
        )
    )
    assert TumSource(folder).intrinsics == Intrinsics(500, 501, 32, 24, 64, 48)


def test_named_camera_models_are_the_published_calibrations(tmp_path):
    folder = make_benchmark_folder(tmp_path, size=(640, 480))
    fr1 = TumSource(folder, ReadOptions(camera="tum-fr1"))
    assert fr1.intrinsics == Intrinsics(
        517.3, 516.5, 318.6, 255.3, 640, 480, (0.2624, -0.9531, -0.0054, 0.0026, 1.1633)
    )
    assert fr1.describe()["intrinsics_from"] == "camera model tum-fr1"
    assert fr1[0].intrinsics.distortion == fr1.intrinsics.distortion
    fr2 = TumSource(folder, ReadOptions(camera="tum-fr2")).intrinsics
    assert (fr2.fx, fr2.fy, fr2.cx, fr2.cy) == (520.9, 521.0, 325.1, 249.7)
    assert fr2.distortion == (0.2312, -0.7849, -0.0033, -0.0001, 0.9172)
    fr3 = TumSource(folder, ReadOptions(camera="tum-fr3")).intrinsics
    assert (fr3.fx, fr3.fy, fr3.cx, fr3.cy, fr3.distortion) == (535.4, 539.2, 320.1, 247.6, None)
    # --distortion replaces the model's; zeros mean rectified images.
    rectified = TumSource(folder, ReadOptions(camera="tum-fr1", distortion=(0.0,) * 5))
    assert rectified.intrinsics == FREIBURG1
    with pytest.raises(ConfigError, match="ReadOptions.camera = 'tum-fr4' is not one of"):
        TumSource(folder, ReadOptions(camera="tum-fr4"))
    # A camera.json in the folder is overridden by a named model.
    (folder / "camera.json").write_text(json.dumps(SMALL.to_dict()))
    assert TumSource(folder, ReadOptions(camera="tum-fr3")).intrinsics == fr3


def test_colour_depth_offsets_are_the_paired_stamps_differences(tmp_path):
    folder = make_benchmark_folder(tmp_path)
    source = TumSource(folder, ReadOptions(intrinsics=Intrinsics(517.3, 516.5, 32, 24, 64, 48)))
    # Pairs (rgb, depth): .175304/.160407, .211214/.226738, .275326/.262886.
    assert source.rgb_depth_offsets_ns().tolist() == [-14_897_000, 15_524_000, -12_440_000]
    offset = source.describe()["rgb_depth_offset"]
    assert offset == {
        "pairs": 3,
        "median_ms": -12.44,
        "min_ms": -14.897,
        "max_ms": 15.524,
        "max_abs_ms": 15.524,
    }


@pytest.mark.parametrize("start_ms, covered", [(17, 4), (25, 3)])
def test_ground_truth_starting_after_the_first_frame(tmp_path, start_ms, covered):
    """A copy of the benchmark whose groundtruth.txt starts 17 ms after the first frame:
    within the benchmark's 20 ms the first frame takes the first sample; later, it has none."""
    frames = make_frames(4)
    for f in frames:
        f.ground_truth = None
    write_tum(tmp_path / "s", frames)
    t0 = frames[0].timestamp_ns
    sample_ns = np.arange(t0 + start_ms * 1_000_000, t0 + 400_000_000, 10_000_000)
    poses = constant_motion((sample_ns - t0) / 1e9)
    write_tum_trajectory_ns(tmp_path / "s" / "groundtruth.txt", sample_ns, poses)
    source = TumSource(tmp_path / "s")
    assert source.camera_pose_coverage() == covered == source.describe()["camera_poses"]
    first = source[0].ground_truth.T_world_cam
    if covered == 4:
        np.testing.assert_allclose(first, poses[0], atol=1e-9)  # the first sample
    else:
        assert first is None
    for frame in (source[i] for i in range(1, 4)):
        (want,) = constant_motion(np.array([(frame.timestamp_ns - t0) / 1e9]))
        np.testing.assert_allclose(frame.ground_truth.T_world_cam, want, atol=1e-9)


def test_a_folder_without_groundtruth_has_no_coverage(tmp_path):
    frames = make_frames(2)
    for f in frames:
        f.ground_truth = None
    write_tum(tmp_path / "s", frames)
    assert TumSource(tmp_path / "s").camera_pose_coverage() is None


SHARED_PIECE = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "tum_fr1_rpy_240"


@pytest.mark.skipif(not SHARED_PIECE.is_dir(), reason="../shared/data/tum_fr1_rpy_240 is absent")
def test_the_shared_real_piece_reads_as_published():
    """40 frames of freiburg1_rpy exactly as the benchmark publishes them (read in place)."""
    with pytest.raises(InputError, match=r"this looks like freiburg1: --camera tum-fr1"):
        TumSource(SHARED_PIECE)
    source = TumSource(SHARED_PIECE, ReadOptions(camera="tum-fr1"))
    assert len(source) == 40 and source.camera_pose_coverage() == 40
    offset = source.describe()["rgb_depth_offset"]
    assert 7.0 < offset["min_ms"] and offset["max_ms"] < 15.0 and 12 < offset["median_ms"] < 13
    frame = source[0]
    assert frame.rgb.shape == (480, 640, 3) and frame.intrinsics.distortion is not None
    assert 0.7 < frame.valid_depth_fraction() < 0.9


# --------------------------------------------------------------------------- reader errors


@pytest.fixture
def folder(tmp_path) -> Path:
    write_tum(tmp_path / "s", make_frames(3))
    return tmp_path / "s"


def first_listed(folder: Path, listing: str) -> Path:
    line = next(ln for ln in (folder / listing).read_text().splitlines() if ln[0] != "#")
    return folder / line.split()[1]


def test_error_missing_folder(tmp_path):
    with pytest.raises(InputError, match="no such folder"):
        TumSource(tmp_path / "nope")


def test_error_missing_list(folder):
    (folder / "depth.txt").unlink()
    with pytest.raises(InputError, match=r"depth\.txt: no such file"):
        TumSource(folder)


@pytest.mark.parametrize(
    "bad_line, problem",
    [
        ("1305031102.175304", "expected 'timestamp filename'"),
        ("1305031102.175304 rgb/a.png extra", "expected 'timestamp filename'"),
        ("12:30 rgb/a.png", "bad timestamp '12:30'"),
    ],
)
def test_error_malformed_rgb_list_names_the_line(folder, bad_line, problem):
    rgb_txt = folder / "rgb.txt"
    lines = rgb_txt.read_text().splitlines()
    lines.insert(4, bad_line)
    rgb_txt.write_text("\n".join(lines) + "\n")
    with pytest.raises(FormatError, match=f"rgb.txt: line 5: {problem}"):
        TumSource(folder)


def test_error_duplicate_timestamp(folder):
    rgb_txt = folder / "rgb.txt"
    lines = rgb_txt.read_text().splitlines()
    rgb_txt.write_text("\n".join([*lines, lines[-1]]) + "\n")
    with pytest.raises(FormatError, match=f"line {len(lines) + 1}: timestamp .* repeats"):
        TumSource(folder)


def test_error_missing_image(folder):
    image = first_listed(folder, "rgb.txt")
    image.unlink()
    with pytest.raises(InputError, match="no such image file") as info:
        TumSource(folder)
    assert info.value.path == image


def test_error_corrupt_image(folder):
    image = first_listed(folder, "depth.txt")
    image.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    with pytest.raises(FormatError, match="cannot decode") as info:
        TumSource(folder)
    assert info.value.path == image


def test_error_corrupt_image_later_in_the_sequence(folder):
    rows = [ln for ln in (folder / "rgb.txt").read_text().splitlines() if ln[0] != "#"]
    (folder / rows[2].split()[1]).write_bytes(b"")
    source = TumSource(folder)
    source[1]
    with pytest.raises(FormatError, match="cannot decode"):
        source[2]


def test_error_8bit_depth(folder):
    image = first_listed(folder, "depth.txt")
    cv2.imwrite(str(image), np.full((48, 64), 7, np.uint8))
    with pytest.raises(FormatError, match="depth image is 8-bit, expected 16-bit"):
        TumSource(folder)


def test_error_16bit_rgb(folder):
    image = first_listed(folder, "rgb.txt")
    cv2.imwrite(str(image), np.full((48, 64, 3), 7, np.uint16))
    with pytest.raises(FormatError, match="colour image is uint16, expected 8-bit"):
        TumSource(folder)


def test_error_depth_size_differs_from_rgb(folder):
    image = first_listed(folder, "depth.txt")
    cv2.imwrite(str(image), np.full((24, 32), 7, np.uint16))
    with pytest.raises(FormatError, match="image is 32x24 but the intrinsics are for 64x48") as e:
        TumSource(folder)
    assert e.value.path == image


def test_error_images_do_not_fit_the_intrinsics(folder):
    other = Intrinsics(60.0, 60.0, 40.0, 30.0, 80, 60)
    with pytest.raises(FormatError, match="image is 64x48 but the intrinsics are for 80x60"):
        TumSource(folder, ReadOptions(intrinsics=other))


def test_error_malformed_groundtruth(folder):
    gt = folder / "groundtruth.txt"
    gt.write_text(gt.read_text() + "1700000001.0 1 2 3 0 0 0\n")
    n = len(gt.read_text().splitlines())
    with pytest.raises(FormatError, match=f"groundtruth.txt: line {n}: expected 'timestamp tx"):
        TumSource(folder)
    gt.write_text("1700000001.0 1 2 3 0 0 0 0\n")
    with pytest.raises(FormatError, match="line 1: the quaternion is zero"):
        TumSource(folder)
    gt.write_text("1700000001.0 1 2 x 0 0 0 1\n")
    with pytest.raises(FormatError, match="line 1: pose values are not numbers"):
        TumSource(folder)


def test_error_malformed_camera_json(folder):
    (folder / "camera.json").write_text('{"fx": 1,\n "fy": }')
    with pytest.raises(InputError, match=r"camera\.json: malformed JSON at line 2"):
        TumSource(folder)


def test_error_malformed_scene_and_mesh(tmp_path):
    write_tum(tmp_path / "g", make_frames(1), make_scene())
    gt_dir = tmp_path / "g" / "ground_truth"
    (gt_dir / "meshes" / "box_a.ply").write_bytes(b"ply\nnot a mesh")
    source = TumSource(tmp_path / "g")  # meshes are read on first use
    with pytest.raises(FormatError, match=r"box_a\.ply: cannot read a triangle mesh"):
        _ = source.ground_truth
    (gt_dir / "meshes" / "box_a.ply").unlink()
    with pytest.raises(InputError, match=r"box_a\.ply: no such mesh file \(objects\[0\]\)"):
        TumSource(tmp_path / "g")
    (gt_dir / "scene.json").write_text(json.dumps({"objects": [{"name": "a"}]}))
    with pytest.raises(FormatError, match=r"objects\[0\] needs a name and an index"):
        TumSource(tmp_path / "g")
    (gt_dir / "scene.json").write_text(json.dumps({"objects": {"a": 1}}))
    with pytest.raises(FormatError, match="'objects' must be a list"):
        TumSource(tmp_path / "g")


def test_error_bad_options(folder):
    with pytest.raises(ConfigError, match="depth_scale"):
        TumSource(folder, ReadOptions(depth_scale=0.0))
    with pytest.raises(ConfigError, match="sync_tolerance_s"):
        TumSource(folder, ReadOptions(sync_tolerance_s=-1.0))


# --------------------------------------------------------------------------- writer errors


def test_writer_refuses_an_existing_destination_unless_told(folder):
    with pytest.raises(OutputError, match="already exists"):
        write_tum(folder, make_frames(1))
    assert len(TumSource(folder)) == 3
    TumWriter().write(folder, make_frames(1), None, WriteOptions(overwrite=True))
    assert len(TumSource(folder)) == 1


def test_writer_is_atomic_when_a_frame_is_bad(tmp_path):
    frames = make_frames(3)
    frames[2].depth = frames[2].depth[:10]
    with pytest.raises(FormatError, match="frame 2 .*: depth must be 64x48"):
        write_tum(tmp_path / "s", frames)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "mutate, problem",
    [
        (lambda f: setattr(f[1], "timestamp_ns", f[0].timestamp_ns), "increasing"),
        (lambda f: setattr(f[1], "intrinsics", FETCH_HEAD_CAMERA), "intrinsics differ"),
        (lambda f: setattr(f[1], "rgb", f[1].rgb.astype(np.float32)), "rgb must be 64x48x3"),
        (lambda f: f[1].ground_truth.T_world_obj.update({"a/b": np.eye(4)}), "object name"),
        (lambda f: setattr(f[1].ground_truth, "instance_mask", f[1].depth), "64x48 integers"),
        (lambda f: setattr(f[1].ground_truth, "instance_mask", np.zeros((2, 2), int)), "64x48"),
        (lambda f: f[1].ground_truth.instance_mask.__setitem__((0, 0), -5), "-1..65534"),
        (lambda f: f[1].ground_truth.T_world_cam.__setitem__((0, 3), np.nan), "finite 4x4"),
    ],
)
def test_writer_rejects_bad_frames(tmp_path, mutate, problem):
    frames = make_frames(2)
    if frames[1].ground_truth.T_world_cam is None:
        frames[1].ground_truth.T_world_cam = np.eye(4)
    mutate(frames)
    with pytest.raises((FormatError, OutputError), match=problem):
        write_tum(tmp_path / "s", frames)
    assert not (tmp_path / "s").exists()


def test_writer_rejects_no_frames_and_bad_meshes(tmp_path):
    with pytest.raises(OutputError, match="no frames"):
        write_tum(tmp_path / "s", [])
    scene = make_scene()
    scene.objects[0].mesh_triangles = scene.objects[0].mesh_triangles + 100
    with pytest.raises(FormatError, match="triangle index out of range"):
        write_tum(tmp_path / "s", make_frames(1), scene)
    scene = make_scene()
    scene.scene["bad"] = object()
    with pytest.raises(FormatError, match="not JSON-serialisable"):
        write_tum(tmp_path / "s", make_frames(1), scene)
    assert os.listdir(tmp_path) == []
