"""Open3D/Redwood folders: intrinsics, depth scale, timestamps, trajectory.log, errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
from scipy.spatial.transform import Rotation

from gtsam_ip.errors import ConfigError, FormatError, InputError
from gtsam_ip.geometry import inv_T
from gtsam_ip.io.redwood import RedwoodSource, natural_key, read_trajectory_log
from gtsam_ip.io.registry import detect_format, open_sequence
from gtsam_ip.io.source import ReadOptions
from gtsam_ip.types import Intrinsics

W, H = 64, 48
CAMERA = Intrinsics(fx=52.5, fy=53.0, cx=31.5, cy=23.5, width=W, height=H)


def poses(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        T[:3, 3] = rng.uniform(-1.0, 1.0, 3)
        out.append(T)
    return out


def write_open3d_trajectory(path: Path, T_world_cam: list[np.ndarray]) -> None:
    """A trajectory.log as Open3D writes it (it stores the inverse of each extrinsic)."""
    trajectory = o3d.camera.PinholeCameraTrajectory()
    params = []
    for T in T_world_cam:
        p = o3d.camera.PinholeCameraParameters()
        p.intrinsic = o3d.camera.PinholeCameraIntrinsic(W, H, CAMERA.fx, CAMERA.fy, 31.5, 23.5)
        p.extrinsic = inv_T(T)  # extrinsic = T_cam_world
        params.append(p)
    trajectory.parameters = params
    assert o3d.io.write_pinhole_camera_trajectory(str(path), trajectory)


def make_folder(
    root: Path, n: int = 4, color_ext: str = ".png", names=None, with_log: bool = True
) -> tuple[Path, list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    folder = root / "redwood"
    (folder / "color").mkdir(parents=True)
    (folder / "depth").mkdir()
    rng = np.random.default_rng(1)
    names = names or [f"{k:06d}" for k in range(n)]
    rgbs, raws = [], []
    for name in names:
        # Smooth, distinct channels (red across, blue down) plus noise: JPEG keeps it close.
        offset = rng.integers(0, 40)
        x, y = np.meshgrid(np.arange(W) * 3, np.arange(H) * 4)
        rgb = np.stack([x + offset, np.full_like(x, 90), y + offset], axis=-1)
        rgb = (rgb + rng.integers(0, 8, rgb.shape)).astype(np.uint8)
        raw = rng.integers(300, 4000, (H, W)).astype(np.uint16)
        raw[:2, :3] = 0
        cv2.imwrite(
            str(folder / "color" / f"{name}{color_ext}"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        )
        cv2.imwrite(str(folder / "depth" / f"{name}.png"), raw)
        rgbs.append(rgb)
        raws.append(raw)
    o3d.io.write_pinhole_camera_intrinsic(
        str(folder / "camera_intrinsic.json"),
        o3d.camera.PinholeCameraIntrinsic(W, H, CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy),
    )
    truth = poses(len(names))
    if with_log:
        write_open3d_trajectory(folder / "trajectory.log", truth)
    return folder, rgbs, raws, truth


def test_reads_an_open3d_folder(tmp_path):
    folder, rgbs, raws, truth = make_folder(tmp_path)
    assert detect_format(folder) == "redwood"
    source = open_sequence(folder)
    assert isinstance(source, RedwoodSource)
    assert len(source) == 4
    assert source.intrinsics == CAMERA
    assert source.describe()["intrinsics_from"] == "camera_intrinsic.json"
    for k, frame in enumerate(source):
        np.testing.assert_array_equal(frame.rgb, rgbs[k])
        want = np.where(raws[k] == 0, np.nan, raws[k] / 1000.0)
        np.testing.assert_allclose(frame.depth, want, rtol=1e-6)
        assert frame.depth.dtype == np.float32 and np.isnan(frame.depth[0, 0])
        assert frame.timestamp_ns == round(k * 1e9 / 30.0)
        # Open3D writes the matrices with 8 decimals.
        np.testing.assert_allclose(frame.ground_truth.T_world_cam, truth[k], atol=1e-7)
    assert source[1].timestamp_ns == 33_333_333


def test_jpeg_colour_rate_and_depth_scale_options(tmp_path):
    folder, rgbs, raws, _ = make_folder(tmp_path, n=2, color_ext=".jpg", with_log=False)
    source = RedwoodSource(folder, ReadOptions(rate_hz=15.0, depth_scale=5000.0))
    frame = source[1]
    assert frame.ground_truth is None
    assert frame.timestamp_ns == 66_666_667
    np.testing.assert_allclose(frame.depth[5, 5], raws[1][5, 5] / 5000.0, rtol=1e-6)
    # JPEG is lossy: close on average, not equal.
    assert np.abs(frame.rgb.astype(int) - rgbs[1]).mean() < 6
    assert np.abs(frame.rgb[..., ::-1].astype(int) - rgbs[1]).mean() > 30  # order matters


def test_pairs_by_natural_sort_of_names(tmp_path):
    folder, rgbs, raws, _ = make_folder(tmp_path, names=["10", "2", "1"], with_log=False)
    source = RedwoodSource(folder, ReadOptions())
    # Order 1, 2, 10: the written order was 10, 2, 1.
    for k, written in enumerate([2, 1, 0]):
        np.testing.assert_array_equal(source[k].rgb, rgbs[written])
        np.testing.assert_allclose(source[k].depth[5, 5], raws[written][5, 5] / 1000.0)
    assert sorted(["b10", "b2", "a"], key=natural_key) == ["a", "b2", "b10"]


def test_intrinsics_from_options_override_the_folder(tmp_path):
    folder, *_ = make_folder(tmp_path, n=1, with_log=False)
    (folder / "other.json").write_text("{}")  # ignored when intrinsics are given
    other = Intrinsics(40.0, 40.0, 30.0, 20.0, W, H)
    assert RedwoodSource(folder, ReadOptions(intrinsics=other)).intrinsics == other


def test_fewer_log_poses_than_frames(tmp_path):
    folder, _, _, truth = make_folder(tmp_path, n=3, with_log=False)
    write_open3d_trajectory(folder / "trajectory.log", truth[:2])
    source = RedwoodSource(folder)
    assert source[1].ground_truth.T_world_cam is not None
    assert source[2].ground_truth.T_world_cam is None


# --------------------------------------------------------------------------- errors


def test_error_counts_differ(tmp_path):
    folder, *_ = make_folder(tmp_path, n=3, with_log=False)
    (folder / "depth" / "000002.png").unlink()
    with pytest.raises(FormatError, match="color/ has 3 images but depth/ has 2"):
        RedwoodSource(folder)


def test_error_no_images_and_missing_folders(tmp_path):
    with pytest.raises(InputError, match="no such folder"):
        RedwoodSource(tmp_path / "nope")
    (tmp_path / "empty" / "color").mkdir(parents=True)
    with pytest.raises(InputError, match=r"depth: no such folder"):
        RedwoodSource(tmp_path / "empty")
    (tmp_path / "empty" / "depth").mkdir()
    with pytest.raises(FormatError, match="hold no images"):
        RedwoodSource(tmp_path / "empty")


def test_error_several_or_no_json(tmp_path):
    folder, *_ = make_folder(tmp_path, n=1, with_log=False)
    (folder / "config.json").write_text("{}")
    with pytest.raises(FormatError, match="camera_intrinsic.json, config.json"):
        RedwoodSource(folder)
    (folder / "config.json").unlink()
    (folder / "camera_intrinsic.json").unlink()
    with pytest.raises(InputError, match="no camera intrinsics"):
        RedwoodSource(folder)


def test_error_json_is_not_intrinsics(tmp_path):
    folder, *_ = make_folder(tmp_path, n=1, with_log=False)
    (folder / "camera_intrinsic.json").write_text('{"width": 64, "height": 48}')
    with pytest.raises(InputError, match=r"camera_intrinsic\.json: missing intrinsics key"):
        RedwoodSource(folder)


@pytest.mark.parametrize(
    "edit, line, problem",
    [
        (lambda lines: lines.__setitem__(5, "1 1"), 6, "expected three integers"),
        (lambda lines: lines.__setitem__(0, "0 0 x"), 1, "expected three integers"),
        (lambda lines: lines.__setitem__(3, "0 0 1 nan"), 4, "four numbers"),
        (lambda lines: lines.__setitem__(2, "0 1 0"), 3, "four numbers"),
        (lambda lines: lines.__setitem__(1, "2 0 0 0"), 2, "not a rigid transform"),
        (lambda lines: lines.__setitem__(4, "0 0 0 2"), 2, "not a rigid transform"),
        (lambda lines: lines.__delitem__(slice(8, 10)), 6, "has 2 of 4 matrix rows"),
    ],
)
def test_error_malformed_log_names_the_line(tmp_path, edit, line, problem):
    folder, *_ = make_folder(tmp_path, n=2, with_log=False)
    lines = ["0 0 1", *["1 0 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"] * 1]
    lines += ["1 1 2", "1 0 0 0", "0 1 0 0", "0 0 1 0", "0 0 0 1"]
    edit(lines)
    (folder / "trajectory.log").write_text("\n".join(lines) + "\n")
    with pytest.raises(FormatError, match=f"trajectory.log: line {line}: .*{problem}"):
        RedwoodSource(folder)


def test_error_more_log_poses_than_frames(tmp_path):
    folder, _, _, truth = make_folder(tmp_path, n=2, with_log=False)
    write_open3d_trajectory(folder / "trajectory.log", truth + truth)
    with pytest.raises(FormatError, match="4 poses for 2 frames"):
        RedwoodSource(folder)


def test_error_8bit_depth_corrupt_colour_and_size(tmp_path):
    folder, *_ = make_folder(tmp_path, n=2, with_log=False)
    cv2.imwrite(str(folder / "depth" / "000000.png"), np.zeros((H, W), np.uint8))
    with pytest.raises(FormatError, match="depth image is 8-bit"):
        RedwoodSource(folder)
    cv2.imwrite(str(folder / "depth" / "000000.png"), np.zeros((H, W + 2), np.uint16))
    with pytest.raises(FormatError, match="image is 66x48 but the intrinsics are for 64x48"):
        RedwoodSource(folder)
    cv2.imwrite(str(folder / "depth" / "000000.png"), np.zeros((H, W), np.uint16))
    (folder / "color" / "000001.png").write_bytes(b"\xff\xd8 broken")
    source = RedwoodSource(folder)
    with pytest.raises(FormatError, match=r"000001\.png: cannot decode"):
        source[1]


def test_error_bad_rate(tmp_path):
    folder, *_ = make_folder(tmp_path, n=1, with_log=False)
    with pytest.raises(ConfigError, match="rate_hz"):
        RedwoodSource(folder, ReadOptions(rate_hz=0.0))


def test_read_trajectory_log_blocks_in_order(tmp_path):
    truth = poses(3, seed=5)
    write_open3d_trajectory(tmp_path / "t.log", truth)
    got = read_trajectory_log(tmp_path / "t.log")
    np.testing.assert_allclose(np.array(got), np.array(truth), atol=1e-7)
