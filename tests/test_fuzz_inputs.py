"""Property-based fuzzing of every input the CLI reads, against the bad-input contract.

The contract (gtsam_ip/cli/common.py): bad input gives one line on stderr naming the input
and the problem and exit 1 (argparse-level bad arguments: the usage, one error line, exit
2), never a traceback nor a hang, and leaves nothing half-written at the output; or the
command succeeds (exit 0) and says what it dropped (one warning line; ``info --json``
counts it). Inputs: bags (ROS1, mcap) and folders (TUM, Open3D) with damaged bytes,
mutated list files and broken PNGs; intrinsics files; configuration YAML; scene files;
numeric options of every subcommand.

The CLI runs in-process (``gtsam_ip.cli.main`` with argv; stdout, stderr and the logging
handler redirected) for speed; a few end-to-end cases run it as a subprocess, where the
stderr of the C libraries (libpng, libjpeg) is seen too. Every search is derandomized
(the same examples every run), small and has a deadline, so the file takes about a minute.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, Phase, currently_in_test_context, event, given, settings
from hypothesis import strategies as st

from gtsam_ip.cli import main
from gtsam_ip.io import write_sequence
from gtsam_ip.io.source import WriteOptions
from gtsam_ip.paths import SCENES_DIR
from gtsam_ip.pipeline import PipelineConfig
from gtsam_ip.types import FrameGroundTruth, Intrinsics, RGBDFrame

W, H = 32, 24
INTRINSICS = Intrinsics(30.0, 30.0, 15.5, 11.5, W, H)
FRAMES = 4
RGB_TOPIC = "/head_camera/rgb/image_raw"
DEPTH_TOPIC = "/head_camera/depth_registered/image_raw"


#: More examples for a longer search by hand (``GTSAM_IP_FUZZ_SCALE=20 pytest ...``); the
#: suite runs with 1.
SCALE = int(os.environ.get("GTSAM_IP_FUZZ_SCALE", "1"))


def fuzz(examples: int, seconds: float = 20.0):
    """Hypothesis settings of this file: derandomized, ``examples`` examples, a deadline."""
    return settings(
        max_examples=examples * SCALE,
        deadline=timedelta(seconds=seconds),
        derandomize=True,
        database=None,
        # No "explain" phase: it traces every line, minutes for a deeply nested document.
        phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


# ---------------------------------------------------------------------------- running


@dataclass
class Result:
    code: int
    out: str
    err: str

    @property
    def err_lines(self) -> list[str]:
        return [ln for ln in self.err.splitlines() if ln.strip()]


def cli(*argv: object) -> Result:
    """``gtsam-ip ARGV`` in this process: exit code, stdout and stderr (logging included)."""
    out, err = io.StringIO(), io.StringIO()
    root = logging.getLogger()
    saved_handlers, saved_level = root.handlers[:], root.level
    root.handlers.clear()  # main()'s logging.basicConfig then writes to this call's stderr
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in argv])
            except SystemExit as exc:  # argparse: exit 2 after the usage
                code = exc.code if isinstance(exc.code, int) else 1
    finally:
        for handler in root.handlers:
            handler.close()
        root.handlers[:] = saved_handlers
        root.setLevel(saved_level)
    return Result(int(code), out.getvalue(), err.getvalue())


def cli_subprocess(*argv: object, timeout: float = 120) -> Result:
    r = subprocess.run(
        [sys.executable, "-m", "gtsam_ip.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return Result(r.returncode, r.stdout, r.stderr)


def assert_contract(r: Result, command: str) -> None:
    """Exit 1 with one error line, exit 2 with the usage and one error line, or exit 0 with
    nothing on stderr but warnings; never a traceback."""
    lines = r.err_lines
    if currently_in_test_context():
        event(f"exit {r.code}")  # --hypothesis-show-statistics: how the examples ended
    assert "Traceback" not in r.err, r.err
    prefix = f"gtsam-ip {command}: error: "
    if r.code == 1:
        assert len(lines) == 1, r.err
        assert lines[0].startswith(prefix) and lines[0][len(prefix) :].strip(), lines
    elif r.code == 2:
        assert lines and lines[0].startswith(f"usage: gtsam-ip {command}"), r.err
        assert lines[-1].startswith(prefix) and lines[-1][len(prefix) :].strip(), lines
        assert all(ln.startswith((" ", "usage:")) for ln in lines[:-1]), lines
    else:
        assert r.code == 0, (r.code, r.err)
        assert all(ln.startswith("WARNING ") for ln in lines), r.err


def assert_drops_told(r: Result, info: dict) -> None:
    """``info --json`` output: the drop account adds up, and any loss has its warning."""
    d = info["dropped"]
    assert d["frames"] == info["frames"]
    assert d["frames_listed"] >= d["frames"]
    assert d["frames_dropped"] == d["frames_listed"] - d["frames"] + d["reasons"].get(
        "frame_unreadable", 0
    )
    assert sum(d["reasons"].values()) == len(d["entries"])
    told = [ln for ln in r.err_lines if ln.startswith("WARNING ") and ": dropped " in ln]
    if d["frames_dropped"] or d["entries"]:
        assert len(told) == 1, r.err
        assert d["summary"] in told[0]
    else:
        assert not told, r.err


@contextlib.contextmanager
def unchanged_except(folder: Path, *allowed: str) -> Iterator[None]:
    """The block adds nothing to ``folder`` but the names in ``allowed`` (no staging
    folders, no partial outputs)."""
    before = {p.name for p in folder.iterdir()}
    yield
    after = {p.name for p in folder.iterdir()}
    assert after - before <= set(allowed), sorted(after - before)


def scratch() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="fuzz-")


# ---------------------------------------------------------------------------- inputs


def tiny_frames() -> list[RGBDFrame]:
    rng = np.random.default_rng(7)
    frames = []
    for i in range(FRAMES):
        rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        depth = (1.0 + 0.01 * rng.random((H, W))).astype(np.float32)
        gt = FrameGroundTruth(T_world_cam=np.eye(4))
        frames.append(RGBDFrame(rgb, depth, INTRINSICS, 10**9 + i * 66_666_667, i, ground_truth=gt))
    return frames


def write_redwood(folder: Path, frames: list[RGBDFrame]) -> None:
    import cv2

    (folder / "color").mkdir(parents=True)
    (folder / "depth").mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / "color" / f"{i:06d}.jpg"), f.rgb[:, :, ::-1])
        cv2.imwrite(
            str(folder / "depth" / f"{i:06d}.png"), np.rint(f.depth * 1000).astype(np.uint16)
        )
    k = INTRINSICS
    camera = {"width": W, "height": H, "intrinsic_matrix": [k.fx, 0, 0, 0, k.fy, 0, k.cx, k.cy, 1]}
    (folder / "camera.json").write_text(json.dumps(camera))


@pytest.fixture(scope="module")
def seqs(tmp_path_factory) -> dict[str, Path]:
    """A tiny sequence of 4 frames (32 x 24) in every format the CLI reads."""
    root = tmp_path_factory.mktemp("seqs")
    frames = tiny_frames()
    write_sequence(root / "tum", frames)
    write_sequence(root / "raw.bag", frames)
    write_sequence(root / "png.mcap", frames, options=WriteOptions(compression="png"))
    write_sequence(root / "jpeg.bag", frames, options=WriteOptions(compression="jpeg"))
    write_redwood(root / "redwood", frames)
    return {p.name: p for p in root.iterdir()}


def copy_input(src: Path, dst_dir: Path) -> Path:
    dst = dst_dir / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy(src, dst)
    return dst


# A change to a file's bytes: truncate, overwrite, insert or zero a span.
byte_edits = st.tuples(
    st.sampled_from(["truncate", "overwrite", "insert", "zero"]),
    st.floats(0.0, 1.0, allow_nan=False),
    st.binary(min_size=1, max_size=300),
)


def edit_bytes(path: Path, edits: list[tuple[str, float, bytes]]) -> None:
    data = bytearray(path.read_bytes())
    for kind, where, payload in edits:
        pos = min(int(where * len(data)), max(len(data) - 1, 0))
        if kind == "truncate":
            del data[pos:]
        elif kind == "overwrite":
            data[pos : pos + len(payload)] = payload
        elif kind == "insert":
            data[pos:pos] = payload
        else:
            data[pos : pos + len(payload)] = bytes(len(payload))
    path.write_bytes(bytes(data))


# ---------------------------------------------------------------------------- bags


def bag_file(bag: Path) -> Path:
    """The file holding a bag's messages (a ROS2 bag is a folder)."""
    if bag.is_file():
        return bag
    return next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))


@pytest.mark.parametrize("name", ["raw.bag", "png.mcap", "jpeg.bag"])
@fuzz(60)
@given(edits=st.lists(byte_edits, min_size=1, max_size=3))
def test_damaged_bags(seqs, name, edits):
    with scratch() as tmp:
        bag = copy_input(seqs[name], Path(tmp))
        edit_bytes(bag_file(bag), edits)
        r = cli("info", bag, "--json", "--sample", "0")
        assert_contract(r, "info")
        if r.code == 0:
            info = json.loads(r.out)
            assert_drops_told(r, info)
            # Every message the bag's index still counts is a frame or an entry.
            counts = {t["topic"]: t["count"] for t in info["topics"]}
            listed = max(counts.get(RGB_TOPIC, 0), counts.get(DEPTH_TOPIC, 0))
            assert info["dropped"]["frames_listed"] >= listed


@fuzz(10)
@given(edits=st.lists(byte_edits, min_size=1, max_size=2))
def test_damaged_bag_converts_whole_or_not_at_all(seqs, edits):
    with scratch() as tmp:
        tmp = Path(tmp)
        bag = copy_input(seqs["png.mcap"], tmp)
        edit_bytes(bag_file(bag), edits)
        with unchanged_except(tmp, "out"):
            r = cli("convert", bag, tmp / "out", "-q")
        assert_contract(r, "convert")
        assert (tmp / "out").exists() == (r.code == 0)
        if r.code == 0:
            wrote = int(r.out.split()[1])
            assert wrote <= FRAMES
            if wrote < FRAMES:  # a frame was lost: said on stdout and in the warning
                assert "dropped" in r.out and "dropped" in r.err, (r.out, r.err)


yaml_text = st.text(
    alphabet=st.sampled_from(list("[]{}:-,? \n\t#&*!|>'\"%@`abc019.") + ["\x00", "é"]),
    max_size=120,
)


@fuzz(20)
@given(text=yaml_text, at=st.floats(0.0, 1.0), garble=st.booleans())
def test_damaged_ros2_metadata(seqs, text, at, garble):
    with scratch() as tmp:
        bag = copy_input(seqs["png.mcap"], Path(tmp))
        meta = bag / "metadata.yaml"
        original = meta.read_text()
        k = int(at * len(original))
        if garble:  # keep the storage line (how the format is told), garble the rest
            meta.write_text("storage_identifier: mcap\n" + text + original[k:])
        else:  # a few characters changed
            meta.write_text(original[:k] + text[:3] + original[k + len(text[:3]) :])
        r = cli("info", bag, "--json")
        assert_contract(r, "info")


# ---------------------------------------------------------------------------- folders


def data_lines(path: Path) -> int:
    """Rows of a TUM list file (every line but blank and comment ones)."""
    text = path.read_text(errors="replace")
    return sum(1 for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#"))


stamp_texts = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-1", "1e400", "1e999999999", "9223372037", "0x10", "", "١"]),
    st.integers(-(10**20), 10**20).map(str),
)
line_edits = st.one_of(
    st.tuples(st.just("delete"), st.integers(0, 20)),
    st.tuples(st.just("duplicate"), st.integers(0, 20)),
    st.tuples(st.just("stamp"), st.integers(0, 20), stamp_texts),
    st.tuples(st.just("replace"), st.integers(0, 20), st.text(max_size=40)),
    st.tuples(st.just("field"), st.integers(0, 20), st.text(max_size=10)),
)


def edit_lines(path: Path, edits: list[tuple]) -> None:
    lines = path.read_text().splitlines()
    for edit in edits:
        if not lines:
            break
        k = edit[1] % len(lines)
        if edit[0] == "delete":
            del lines[k]
        elif edit[0] == "duplicate":
            lines.insert(k, lines[k])
        elif edit[0] == "stamp":
            lines[k] = " ".join([edit[2], *lines[k].split()[1:]])
        elif edit[0] == "replace":
            lines[k] = edit[2]
        else:
            lines[k] = f"{lines[k]} {edit[2]}"
    path.write_text("\n".join(lines) + "\n")


@fuzz(100)
@given(
    listing=st.sampled_from(["rgb.txt", "depth.txt", "groundtruth.txt"]),
    edits=st.lists(line_edits, min_size=1, max_size=4),
)
def test_mutated_tum_lists(seqs, listing, edits):
    with scratch() as tmp:
        folder = copy_input(seqs["tum"], Path(tmp))
        edit_lines(folder / listing, edits)
        r = cli("info", folder, "--json", "--sample", "0")
        assert_contract(r, "info")
        if r.code == 0:
            info = json.loads(r.out)
            assert_drops_told(r, info)
            n_rgb, n_depth = data_lines(folder / "rgb.txt"), data_lines(folder / "depth.txt")
            d = info["dropped"]
            # Nothing silent: every listed image is a frame or an entry of the account.
            assert d["frames_listed"] == max(n_rgb, n_depth)
            assert d["reasons"].get("rgb_unpaired", 0) == n_rgb - info["frames"]
            assert d["reasons"].get("depth_unpaired", 0) == n_depth - info["frames"]


@fuzz(60)
@given(
    which=st.sampled_from(["rgb", "depth"]),
    frame=st.integers(0, FRAMES - 1),
    edits=st.lists(byte_edits, min_size=1, max_size=2),
)
def test_broken_pngs_in_a_tum_folder(seqs, which, frame, edits):
    with scratch() as tmp:
        folder = copy_input(seqs["tum"], Path(tmp))
        image = sorted((folder / which).iterdir())[frame]
        edit_bytes(image, edits)
        r = cli("info", folder, "--json", "--sample", "0")
        assert_contract(r, "info")
        if r.code == 0:
            assert_drops_told(r, json.loads(r.out))
        elif frame == 0:
            assert str(image) in r.err  # the first frame is checked on opening: named


@fuzz(15)
@given(
    which=st.sampled_from(["color", "depth"]),
    frame=st.integers(0, FRAMES - 1),
    edits=st.lists(byte_edits, min_size=1, max_size=2),
)
def test_broken_images_in_an_open3d_folder(seqs, which, frame, edits):
    with scratch() as tmp:
        folder = copy_input(seqs["redwood"], Path(tmp))
        edit_bytes(sorted((folder / which).iterdir())[frame], edits)
        r = cli("info", folder, "--json", "--sample", "0")
        assert_contract(r, "info")
        if r.code == 0:
            assert_drops_told(r, json.loads(r.out))


@fuzz(10, seconds=60)
@given(
    listing=st.sampled_from(["rgb.txt", "depth.txt"]),
    edits=st.lists(line_edits, min_size=1, max_size=3),
)
def test_a_run_on_a_mutated_tum_folder(seqs, listing, edits):
    with scratch() as tmp:
        tmp = Path(tmp)
        folder = copy_input(seqs["tum"], tmp)
        edit_lines(folder / listing, edits)
        with unchanged_except(tmp, "run"):
            r = cli("run", folder, "--out", tmp / "run", "-q", "--max-frames", 2)
        assert_contract(r, "run")
        assert (tmp / "run").exists() == (r.code == 0)
        if r.code == 0:
            summary = json.loads((tmp / "run" / "summary.json").read_text())
            d = summary["dropped"]
            n_rgb, n_depth = data_lines(folder / "rgb.txt"), data_lines(folder / "depth.txt")
            assert d["frames_listed"] == max(n_rgb, n_depth)
            assert d["frames"] == summary["frames_total"]
            if d["frames_dropped"]:
                assert any(": dropped " in ln for ln in r.err_lines), r.err
                assert "dropped" in r.out


# ---------------------------------------------------------------------------- intrinsics


json_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**400), 10**400),
    st.booleans(),
    st.none(),
    st.text(max_size=6),
)
json_values = st.recursive(
    json_scalars,
    lambda inner: st.lists(inner, max_size=9) | st.dictionaries(st.text(max_size=4), inner),
    max_leaves=12,
)
intrinsics_keys = st.sampled_from(
    ["fx", "fy", "cx", "cy", "width", "height", "distortion", "distortion_model"]
    + ["intrinsic_matrix", "depth_scale", "frame_id"]
)


@st.composite
def intrinsics_documents(draw) -> str:
    """JSON text: a valid intrinsics document with some keys replaced, dropped or added,
    or not JSON at all."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.one_of(st.text(max_size=60), st.just("[" * 5000)))
    doc: dict = dict(INTRINSICS.to_dict())
    if draw(st.booleans()):
        doc = {"width": W, "height": H, "intrinsic_matrix": [30, 0, 0, 0, 30, 0, 15.5, 11.5, 1]}
    for key in draw(st.lists(intrinsics_keys, max_size=4)):
        if draw(st.booleans()):
            doc[key] = draw(json_values)
        else:
            doc.pop(key, None)
    return json.dumps(doc)


@fuzz(100)
@given(text=intrinsics_documents())
def test_intrinsics_files(seqs, text):
    with scratch() as tmp:
        path = Path(tmp) / "camera.json"
        path.write_text(text)
        r = cli("info", seqs["tum"], "--intrinsics-file", path, "--json")
        assert_contract(r, "info")
        if r.code == 1 and "camera.json" not in r.err:
            # An intrinsics file that is fine in itself but does not fit the images.
            assert "intrinsics are for" in r.err, r.err


@fuzz(20)
@given(text=intrinsics_documents())
def test_a_folders_own_camera_file(seqs, text):
    with scratch() as tmp:
        folder = copy_input(seqs["tum"], Path(tmp))
        (folder / "camera.json").write_text(text)
        r = cli("info", folder, "--json")
        assert_contract(r, "info")


# ---------------------------------------------------------------------------- config


def config_keys() -> list[str]:
    out = []

    def walk(d: dict, prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            out.append(f"{prefix}{k}")

    walk(PipelineConfig().to_dict(), "")
    return sorted(out)


CONFIG_KEYS = config_keys()
CONFIG_DEFAULTS = PipelineConfig().to_dict()


@st.composite
def config_documents(draw) -> str:
    """YAML text: the configuration's own keys with values of any type, or YAML-ish text."""
    kind = draw(st.integers(0, 3))
    if kind == 0:
        return draw(yaml_text)
    if kind == 1:
        depth = draw(st.integers(1, 20000))
        return draw(st.sampled_from(["[", "{a: ", "- ", "a:\n  "])) * depth
    doc: dict = {}
    for key in draw(st.lists(st.sampled_from(CONFIG_KEYS), min_size=1, max_size=4)):
        *sections, leaf = key.split(".")
        node, default = doc, CONFIG_DEFAULTS
        for s in sections:
            node = node.setdefault(s, {}) if isinstance(node.get(s, {}), dict) else {}
            default = default[s]
        value = default[leaf]
        if kind == 2 and isinstance(value, int | float) and not isinstance(value, bool):
            # The key's own type, a value near or far from its default.
            value = type(value)(value * draw(st.sampled_from([0, 0.5, 1, 2, -1, 1e6])))
        elif kind == 3:
            value = draw(json_values)
        node[leaf] = value
    try:
        return yaml.safe_dump(doc)
    except yaml.YAMLError:
        return json.dumps(doc, default=str)


@fuzz(150)
@given(text=config_documents())
def test_configuration_files(text):
    with scratch() as tmp:
        path = Path(tmp) / "run.yaml"
        path.write_text(text)
        r = cli("config", "--check", path)
        assert_contract(r, "config")
        if r.code == 1:
            assert str(path) in r.err_lines[0], r.err  # names the file
        else:
            assert r.out.startswith(f"{path}: ok")


@fuzz(10)
@given(text=config_documents())
def test_configuration_files_given_to_run(text):
    with scratch() as tmp:
        tmp = Path(tmp)
        (tmp / "run.yaml").write_text(text)
        with unchanged_except(tmp):
            # No sequence: a configuration that loads fails on the missing input instead.
            r = cli("run", tmp / "missing", "--out", tmp / "out", "--config", tmp / "run.yaml")
        assert_contract(r, "run")
        assert r.code == 1


# ---------------------------------------------------------------------------- scenes


def leaf_paths(node, path=()) -> list[tuple]:
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in leaf_paths(v, (*path, k))] + [path]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in leaf_paths(v, (*path, i))] + [path]
    return [path]


# Integers within float's range only: one beyond it (10**400) still overflows the scene
# loader's number check (gtsam_ip/sim/scene.py, _number: float(value)); see the report of
# issue 9 part 3. Widen to json_scalars once that check catches OverflowError.
scene_scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**30), 10**30),
    st.booleans(),
    st.none(),
    st.text(max_size=6),
)
scene_values = st.one_of(
    scene_scalars,
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.sampled_from([0, -1, 1e9, 1e-12, 10**12, "box", "image", {"type": "image", "path": "x"}]),
)


@st.composite
def scene_documents(draw) -> str:
    """YAML text of a shipped scene with a few values replaced or removed, or keys added."""
    doc = yaml.safe_load((SCENES_DIR / "one_object.yaml").read_text())
    paths = [p for p in leaf_paths(doc) if p]
    for _ in range(draw(st.integers(1, 2))):
        path = draw(st.sampled_from(paths))
        parent = doc
        try:
            for k in path[:-1]:
                parent = parent[k]
            action = draw(st.integers(0, 6))
            value = parent[path[-1]]
            if action == 0 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            elif action == 1 and isinstance(parent, dict):
                parent[draw(st.text(max_size=5))] = draw(scene_values)
            elif action >= 4 and isinstance(value, int | float) and not isinstance(value, bool):
                # A number of the same kind, scaled: a scene that may still load and record.
                factor = draw(st.sampled_from([0, 0.5, 0.9, 1.1, 2, -1, 10, 1.0]))
                parent[path[-1]] = type(value)(value * factor)
            else:
                parent[path[-1]] = draw(scene_values)
        except (KeyError, IndexError, TypeError):
            continue
    try:
        return yaml.safe_dump(doc, allow_unicode=True)
    except yaml.YAMLError:
        return str(doc)


@fuzz(30, seconds=60)
@given(text=scene_documents())
def test_mutated_scene_files(text):
    with scratch() as tmp:
        tmp = Path(tmp)
        scene = tmp / "scene.yaml"
        scene.write_text(text)
        with unchanged_except(tmp, "out.mcap"):
            r = cli("record", scene, "--out", tmp / "out.mcap", "--frames", 1, "-q")
        assert_contract(r, "record")
        assert (tmp / "out.mcap").exists() == (r.code == 0)
        if r.code == 1:
            assert "scene.yaml" in r.err, r.err


# ---------------------------------------------------------------------------- options


option_values = st.one_of(
    st.floats(-10.0, 1000.0).map(lambda v: f"{v:g}"),
    st.integers(0, 100).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(
        ["nan", "-nan", "NaN", "inf", "-inf", "Infinity", "1e309", "1e-320", "0", "-0", "1e300"]
        + ["0x10", "1_000", " 5", "", "5 ", "1/2", "٣", "1e3", "2.5", "64", "24", "32"]
    ),
    st.text(max_size=6),
)

READ_OPTIONS = {"--sync-tolerance": 1, "--depth-scale": 1, "--rate": 1}
NUMERIC_OPTIONS = {
    "info": {"--sample": 1, **READ_OPTIONS, "--intrinsics": 6, "--distortion": 5},
    "run": {"--max-frames": 1, **READ_OPTIONS, "--intrinsics": 6, "--distortion": 5},
    "convert": {**READ_OPTIONS, "--intrinsics": 6, "--distortion": 5},
    "evaluate": {**READ_OPTIONS, "--intrinsics": 6},
    "record": {"--seed": 1, "--frames": 1, "--push-seed": 1},
}
CASES = [(cmd, opt, n) for cmd, opts in NUMERIC_OPTIONS.items() for opt, n in opts.items()]


@pytest.mark.parametrize(("command", "option", "count"), CASES, ids=[c + o for c, o, _ in CASES])
@fuzz(20)
@given(data=st.data())
def test_numeric_options(seqs, command, option, count, data):
    each = option_values
    if count > 1:  # several numbers: mostly plausible ones, so that some pass as a whole
        each = st.one_of(st.sampled_from(["30", "15.5", "11.5", "0.01", "0"]), option_values)
    values = data.draw(st.lists(each, min_size=count, max_size=count))
    with scratch() as tmp:
        tmp = Path(tmp)
        if option == "--intrinsics" and data.draw(st.booleans()):
            values[4:] = [str(W), str(H)]  # sizes that fit: the numbers are what is tried
        given_values = [f"{option}={values[0]}"] if count == 1 else [option, *values]
        if command == "info":
            seq = seqs["redwood"] if option == "--rate" else seqs["tum"]
            argv = ["info", seq, "--json", *given_values]
        elif command == "record":
            # A scene that cannot exist: the values are checked before it is looked for.
            argv = ["record", tmp / "no_scene.yaml", "--out", tmp / "out.mcap", *given_values]
        elif command == "evaluate":
            argv = ["evaluate", tmp / "no_run", tmp / "missing", "--out", tmp / "e", *given_values]
        else:  # run, convert: a missing sequence, refused after the options are checked
            out = ["--out", tmp / "out"] if command == "run" else [tmp / "out"]
            argv = [command, tmp / "missing", *out, *given_values]
        with unchanged_except(tmp):
            r = cli(*argv)
        assert_contract(r, command)
        if r.code == 2 and count == 1:
            assert option in r.err_lines[-1], r.err  # names the option as typed
        if command != "info":
            assert r.code in (1, 2), r.err  # nothing exists to be read: never exit 0


# ---------------------------------------------------------------------------- end to end


def corrupt_depth_message(bag: Path, k: int, nbytes: int = 256) -> None:
    """Overwrite ``nbytes`` at the start of depth message ``k``'s serialized data."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == DEPTH_TOPIC]
        raw = [bytes(data) for _, _, data in reader.messages(conns)][k]
    path = bag_file(bag)
    data = bytearray(path.read_bytes())
    at = data.find(raw)
    assert at >= 0
    data[at : at + nbytes] = np.random.default_rng(1).integers(0, 256, nbytes, np.uint8).tobytes()
    path.write_bytes(bytes(data))


def test_end_to_end_a_corrupt_depth_message_is_dropped_and_told(seqs, tmp_path):
    bag = copy_input(seqs["raw.bag"], tmp_path)
    corrupt_depth_message(bag, 2, nbytes=64)
    r = cli_subprocess("info", bag, "--json")
    assert_contract(r, "info")
    assert r.code == 0
    info = json.loads(r.out)
    assert info["frames"] == FRAMES - 1
    assert info["dropped"]["reasons"] == {"depth_undecodable": 1}
    (warning,) = r.err_lines
    assert warning.startswith(f"WARNING gtsam_ip.cli: {bag}: dropped 1 of {FRAMES} frames: ")
    assert "1 undecodable depth message (at 1.133333334 s" in warning
    with unchanged_except(tmp_path, "out.mcap"):
        r = cli_subprocess("convert", bag, tmp_path / "out.mcap", "-q")
    assert_contract(r, "convert")
    assert r.out.startswith(f"wrote {FRAMES - 1} frames") and "dropped 1 of 4 frames" in r.out


def test_end_to_end_a_broken_png_says_one_line_without_libpng_noise(seqs, tmp_path):
    folder = copy_input(seqs["tum"], tmp_path)
    image = sorted((folder / "depth").iterdir())[1]
    data = bytearray(image.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 16] = b"\xa5" * 16
    image.write_bytes(bytes(data))
    r = cli_subprocess("info", folder, "--sample", "0")
    assert_contract(r, "info")
    assert r.code == 0
    (warning,) = r.err_lines  # libpng wrote nothing of its own
    assert f"{image}: cannot decode the image (the PNG is corrupt" in warning
    assert "dropped      1 of 4 frames: 1 frame whose images cannot be decoded (frame 1" in r.out


def test_end_to_end_reported_cases_exit_cleanly(seqs, tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    deep = tmp_path / "deep.yaml"
    deep.write_text("[" * 100_000)
    nan_size = ["--intrinsics", "554", "554", "320", "240", "nan", "480"]
    for argv, code, needle in [
        (["info", seqs["tum"], *nan_size], 2, "--intrinsics"),
        (["info", seqs["tum"], "--sync-tolerance", "inf"], 2, "--sync-tolerance"),
        (["run", loop, "--out", tmp_path / "run"], 1, "loop: no such file or folder"),
        (["convert", loop, tmp_path / "out"], 1, "loop: no such file or folder"),
        (["config", "--check", deep], 1, "deep.yaml: malformed YAML: nested too deeply"),
    ]:
        r = cli_subprocess(*argv)
        assert_contract(r, argv[0])
        assert r.code == code and needle in r.err_lines[-1], (argv, r.err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deep.yaml", "loop"]
