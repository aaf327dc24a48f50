"""CLI smoke tests: help, one-line errors with non-zero exits, no tracebacks."""

import json
import subprocess
import sys

import pytest

from gtsam_ip.cli import SUBCOMMANDS, main


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gtsam_ip.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_top_level_help_lists_every_subcommand():
    r = _run("--help")
    assert r.returncode == 0
    for name in SUBCOMMANDS:
        assert name in r.stdout


@pytest.mark.parametrize("name", sorted(SUBCOMMANDS))
def test_subcommand_help_explains_options(name, capsys):
    with pytest.raises(SystemExit) as exc:
        main([name, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: gtsam-ip " + name in out
    assert len(out.splitlines()) > 10


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["info", "{tmp}/missing.bag"], "missing.bag: no such file or folder"),
        (["info", "{tmp}/empty_dir"], "not a sequence folder"),
        (["info", "{tmp}/notes.txt"], "unknown sequence file type '.txt'"),
        (["convert", "{tmp}/missing.mcap", "{tmp}/out.bag"], "no such file or folder"),
        (["record", "no_such_scene", "--out", "{tmp}/x.mcap"], "no_such_scene: no such file"),
        (["record", "{tmp}/bad.yaml", "--out", "{tmp}/x.mcap"], "bad.yaml"),
        (["run", "{tmp}/missing", "--out", "{tmp}/run"], "no such file or folder"),
    ],
)
def test_bad_input_gives_one_line_and_exit_1(tmp_path, args, needle):
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    r = _run(*[a.format(tmp=tmp_path) for a in args])
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "out.bag").exists()
    assert not (tmp_path / "run").exists()


def test_existing_output_is_refused(tmp_path):
    (tmp_path / "x.mcap").mkdir()
    r = _run("record", "one_object", "--out", tmp_path / "x.mcap")
    assert r.returncode == 1
    assert "already exists (pass --overwrite" in r.stderr


# ------------------------------------------------------------------ info


def _tum_folder(tmp_path, distortion=None):
    """Four small frames in a TUM folder; ground truth for all but the first frame."""
    import numpy as np

    from gtsam_ip.io import write_sequence
    from gtsam_ip.types import FrameGroundTruth, Intrinsics, RGBDFrame

    intr = Intrinsics(60.0, 61.0, 31.5, 23.5, 64, 48, distortion)
    rng = np.random.default_rng(0)
    frames = []
    for i in range(4):
        gt = None if i == 0 else FrameGroundTruth(T_world_cam=np.eye(4))
        rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        depth = np.full((48, 64), 1.0, np.float32)
        frames.append(RGBDFrame(rgb, depth, intr, 10**9 + i * 66_666_667, i, ground_truth=gt))
    write_sequence(tmp_path / "seq", frames)
    return tmp_path / "seq"


def test_info_shows_distortion_offsets_and_ground_truth_coverage(tmp_path):
    seq = _tum_folder(tmp_path, distortion=(0.2, -0.5, 0.001, 0.002, 0.3))
    r = _run("info", seq)
    assert r.returncode == 0, r.stderr
    assert "distortion   plumb_bob  k1 0.2  k2 -0.5  p1 0.001  p2 0.002  k3 0.3" in r.stdout
    assert "  from       camera.json" in r.stdout
    assert "colour-depth none: equal stamps (4 pairs)" in r.stdout
    assert "poses for 3 of 4 frames (1 not covered by the ground truth)" in r.stdout
    # Depth 10 ms after colour, as a real camera's.
    listing = (seq / "depth.txt").read_text().splitlines()
    shifted = []
    for line in listing:
        if line.startswith("#"):
            shifted.append(line)
        else:
            stamp, name = line.split()
            shifted.append(f"{float(stamp) + 0.010:.6f} {name}")
    (seq / "depth.txt").write_text("\n".join(shifted) + "\n")
    r = _run("info", seq, "--json")
    info = json.loads(r.stdout)
    assert info["rgb_depth_offset"]["median_ms"] == 10.0
    assert info["ground_truth"]["frames_without_camera_pose"] == 1
    assert info["intrinsics"]["distortion"] == [0.2, -0.5, 0.001, 0.002, 0.3]
    r = _run("info", seq, "--distortion", "0", "0", "0", "0", "0")
    assert "distortion   none (pinhole)" in r.stdout
    assert "colour-depth depth 10.0 ms after colour (median)" in r.stdout


@pytest.mark.parametrize("value", ["-1", "x", "1.5"])
def test_info_sample_must_be_a_count(tmp_path, value):
    seq = _tum_folder(tmp_path)
    r = _run("info", seq, "--sample", value)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert (
        last == f"gtsam-ip info: error: argument --sample: must be an integer >= 0, got '{value}'"
    )
    assert _run("info", seq, "--sample", "0").returncode == 0  # 0: every frame


def test_a_tum_folder_without_intrinsics_names_the_camera_options(tmp_path):
    seq = _tum_folder(tmp_path)
    (seq / "camera.json").unlink()
    r = _run("info", seq)
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    assert "--camera tum-fr1, tum-fr2 or tum-fr3" in r.stderr and "--intrinsics" in r.stderr
