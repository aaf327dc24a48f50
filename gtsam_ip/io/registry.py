"""The explicit registry of sequence formats, with detection from a path.

Readers and writers are imported lazily so that ``import gtsam_ip.io`` does not
load rosbags or OpenCV.
"""

from __future__ import annotations

import errno
import importlib
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from gtsam_ip.errors import FormatError, InputError
from gtsam_ip.io.source import ReadOptions, SequenceSource, SequenceWriter, WriteOptions
from gtsam_ip.types import RGBDFrame, SequenceGroundTruth


@dataclass(frozen=True)
class FormatSpec:
    name: str
    description: str
    reader: str  # "module:Class"
    writer: str | None  # "module:Class" or None when read-only


FORMATS: dict[str, FormatSpec] = {
    spec.name: spec
    for spec in [
        FormatSpec(
            "ros1",
            "ROS1 bag file (.bag)",
            "gtsam_ip.io.rosbag:BagSource",
            "gtsam_ip.io.rosbag:Ros1BagWriter",
        ),
        FormatSpec(
            "mcap",
            "ROS2 bag, mcap storage (a folder holding metadata.yaml, or a bare .mcap file)",
            "gtsam_ip.io.rosbag:BagSource",
            "gtsam_ip.io.rosbag:McapBagWriter",
        ),
        FormatSpec(
            "sqlite3",
            "ROS2 bag, sqlite3 storage (a folder holding metadata.yaml and .db3 files)",
            "gtsam_ip.io.rosbag:BagSource",
            "gtsam_ip.io.rosbag:Sqlite3BagWriter",
        ),
        FormatSpec(
            "tum",
            "TUM RGB-D folder (rgb.txt, depth.txt, optional groundtruth.txt)",
            "gtsam_ip.io.tum:TumSource",
            "gtsam_ip.io.tum:TumWriter",
        ),
        FormatSpec(
            "redwood",
            "Open3D/Redwood folder (color/, depth/, camera *.json, optional trajectory.log)",
            "gtsam_ip.io.redwood:RedwoodSource",
            None,
        ),
    ]
}

WRITABLE_FORMATS = tuple(name for name, spec in FORMATS.items() if spec.writer)


def _load(target: str) -> Callable:
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)


def _ros2_storage(folder: Path) -> str | None:
    """The storage plugin named in a ROS2 bag folder's metadata.yaml, if any."""
    meta = folder / "metadata.yaml"
    if not meta.is_file():
        return None
    text = meta.read_text(errors="replace")
    if "storage_identifier: mcap" in text:
        return "mcap"
    if "storage_identifier: sqlite3" in text:
        return "sqlite3"
    raise FormatError(folder, "metadata.yaml names a storage other than mcap or sqlite3")


def missing_input(path: Path) -> InputError:
    """The error for an input path that does not exist: saying so, or naming the symbolic
    link loop or the missing target of a broken link."""
    if path.is_symlink():
        try:
            os.stat(path)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                return InputError(path, "no such file or folder (a loop of symbolic links)")
        return InputError(
            path, f"no such file or folder (a symbolic link to the missing {os.readlink(path)})"
        )
    return InputError(path, "no such file or folder")


def detect_format(path: str | Path) -> str:
    """The format of an existing sequence at ``path``."""
    path = Path(path)
    if not path.exists():
        raise missing_input(path)
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix == ".bag":
            return "ros1"
        if suffix == ".mcap":
            return "mcap"
        if suffix == ".db3" or path.name == "metadata.yaml":
            # Either stands for its ROS2 bag folder.
            storage = _ros2_storage(path.parent)
            if storage:
                return storage
            raise FormatError(path, "a .db3 file needs the metadata.yaml of its bag folder")
        raise FormatError(path, f"unknown sequence file type {suffix or '(no suffix)'!r}")
    storage = _ros2_storage(path)
    if storage:
        return storage
    if (path / "rgb.txt").is_file() and (path / "depth.txt").is_file():
        return "tum"
    if (path / "color").is_dir() and (path / "depth").is_dir():
        return "redwood"
    raise FormatError(
        path,
        "not a sequence folder: expected a ROS2 bag (metadata.yaml), a TUM folder "
        "(rgb.txt and depth.txt) or an Open3D folder (color/ and depth/)",
    )


def detect_write_format(path: str | Path) -> str:
    """The format a destination path asks for: .bag, .mcap, .db3, else a TUM folder."""
    suffix = Path(path).suffix.lower()
    return {".bag": "ros1", ".mcap": "mcap", ".db3": "sqlite3"}.get(suffix, "tum")


def open_sequence(
    path: str | Path, fmt: str | None = None, options: ReadOptions | None = None
) -> SequenceSource:
    """Open the sequence at ``path`` (format detected unless ``fmt`` is given)."""
    path = Path(path)
    if not path.exists():
        raise missing_input(path)
    name = fmt or detect_format(path)
    if name not in FORMATS:
        raise FormatError(path, f"unknown format {name!r} (known: {', '.join(FORMATS)})")
    reader = _load(FORMATS[name].reader)
    return reader(path, options or ReadOptions())


def get_writer(fmt: str) -> SequenceWriter:
    spec = FORMATS.get(fmt)
    if spec is None or spec.writer is None:
        raise FormatError(
            None, f"cannot write format {fmt!r} (writable: {', '.join(WRITABLE_FORMATS)})"
        )
    return _load(spec.writer)()


def write_sequence(
    path: str | Path,
    frames: Iterable[RGBDFrame],
    ground_truth: SequenceGroundTruth | None = None,
    fmt: str | None = None,
    options: WriteOptions | None = None,
) -> int:
    """Write ``frames`` to ``path`` atomically; the format from ``fmt`` or the path."""
    writer = get_writer(fmt or detect_write_format(path))
    return writer.write(Path(path), frames, ground_truth, options or WriteOptions())
