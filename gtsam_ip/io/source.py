"""The interface every RGB-D sequence source implements, and the writer interface."""

from __future__ import annotations

import abc
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gtsam_ip.errors import ConfigError
from gtsam_ip.types import (
    Intrinsics,
    RGBDFrame,
    SequenceGroundTruth,
)


@dataclass(frozen=True)
class ReadOptions:
    """Options of the sequence readers; each reader uses the ones that apply to its format.

    The defaults are Fetch's head-camera topics (api_notes, "Fetch's ROS conventions").
    """

    rgb_topic: str = "/head_camera/rgb/image_raw"
    depth_topic: str = "/head_camera/depth_registered/image_raw"
    camera_info_topic: str = "/head_camera/rgb/camera_info"
    #: RGB and depth messages further apart than this are not paired (bags, TUM).
    sync_tolerance_s: float = 0.02
    #: Intrinsics given by the user; override every other source (a folder's camera file,
    #: a bag's camera_info).
    intrinsics: Intrinsics | None = None
    #: A named camera model (gtsam_ip.io.cameras.CAMERAS: "tum-fr1", "tum-fr2", "tum-fr3",
    #: "openni-default", "fetch-sim"), distortion included; overrides files and camera_info.
    camera: str | None = None
    #: A file with intrinsics (JSON of fx, fy, cx, cy, width, height and optionally
    #: distortion, or an Open3D PinholeCameraIntrinsic JSON); overrides camera_info.
    intrinsics_file: Path | None = None
    #: Lens distortion (k1, k2, p1, p2, k3: plumb_bob / radtan) replacing that of the
    #: intrinsics from any source; zeros mean none. None keeps the source's.
    distortion: tuple[float, ...] | None = None
    #: Bags: when the default (Fetch) topics are absent, pick the bag's colour, depth and
    #: camera_info topics when the choice is unambiguous (a warning names them).
    guess_topics: bool = True
    #: Bags: ground-truth camera poses from /tf, the transform chain from this frame to
    #: ``gt_camera_frame`` (e.g. "world" for the TUM bags); None reads no /tf ground truth.
    gt_world_frame: str | None = None
    #: Bags: the camera frame of the /tf ground truth; None means the RGB header's frame id.
    gt_camera_frame: str | None = None
    #: Raw depth units per metre for 16-bit depth images; None means the format's
    #: default (TUM 5000, Open3D folders 1000).
    depth_scale: float | None = None
    #: Nominal frame rate of formats without timestamps (Open3D folders).
    rate_hz: float = 30.0


def given_intrinsics(options: ReadOptions) -> tuple[Intrinsics, str] | None:
    """The intrinsics the options impose, and where they came from: ``intrinsics``, else the
    named ``camera``, else ``intrinsics_file``; None when the options give none (the
    format's own source applies). The distortion override is not applied here."""
    if options.intrinsics is not None:
        return options.intrinsics, "given in the read options"
    if options.camera is not None:
        from gtsam_ip.io.cameras import CAMERAS

        if options.camera not in CAMERAS:
            raise ConfigError(
                f"ReadOptions.camera = {options.camera!r} is not one of {sorted(CAMERAS)}"
            )
        return CAMERAS[options.camera].intrinsics, f"camera model {options.camera}"
    if options.intrinsics_file is not None:
        from gtsam_ip.io.intrinsics_file import load_intrinsics

        return load_intrinsics(options.intrinsics_file), str(options.intrinsics_file)
    return None


def with_distortion_option(intrinsics: Intrinsics, options: ReadOptions) -> Intrinsics:
    """``intrinsics`` with ``options.distortion`` when it is given (zeros: no distortion)."""
    if options.distortion is None:
        return intrinsics
    try:
        return intrinsics.with_distortion(options.distortion)
    except ValueError as exc:
        raise ConfigError(f"ReadOptions.distortion: {exc}") from None


@dataclass(frozen=True)
class WriteOptions:
    """Options of the sequence writers.

    ``compression`` applies to bags: ``"none"`` writes sensor_msgs/Image, ``"png"``
    or ``"jpeg"`` write sensor_msgs/CompressedImage for RGB and compressedDepth
    (PNG, lossless) for depth.
    """

    compression: str = "none"
    jpeg_quality: int = 90
    #: Compress the bag's storage chunks losslessly (mcap: zstd chunks, ROS1: lz4 chunks);
    #: every mcap / rosbag tool reads them. Not available for sqlite3.
    compress_chunks: bool = False
    rgb_topic: str = "/head_camera/rgb/image_raw"
    depth_topic: str = "/head_camera/depth_registered/image_raw"
    camera_info_topic: str = "/head_camera/rgb/camera_info"
    depth_camera_info_topic: str = "/head_camera/depth_registered/camera_info"
    #: Extra key/value strings stored in a ROS2 bag's metadata.
    custom_data: dict[str, str] = field(default_factory=dict)
    #: Replace an existing destination (atomically, once the new output is complete).
    overwrite: bool = False


class SequenceSource(abc.ABC):
    """A random-access RGB-D sequence.

    Subclasses open their input in ``__init__`` and raise
    :class:`gtsam_ip.errors.InputError` (or a subclass) naming the input when it is
    missing or malformed; ``__getitem__`` decodes one frame.
    """

    #: The registry name of the format (``"ros1"``, ``"mcap"``, ``"tum"``, ...).
    format_name: str = ""

    def __init__(self, path: Path):
        self.path = Path(path)

    @abc.abstractmethod
    def __len__(self) -> int: ...

    @abc.abstractmethod
    def __getitem__(self, index: int) -> RGBDFrame: ...

    @property
    @abc.abstractmethod
    def intrinsics(self) -> Intrinsics: ...

    @property
    def ground_truth(self) -> SequenceGroundTruth | None:
        """Per-sequence ground truth (objects, scene document), or None."""
        return None

    def describe(self) -> dict[str, Any]:
        """Format-specific facts for ``gtsam-ip info`` (topics, files, ...)."""
        return {}

    def rgb_depth_offsets_ns(self) -> np.ndarray | None:
        """Per frame, the depth image's stamp minus the colour image's (int64 ns): a real
        RGB-D camera does not take both at the same instant. None for formats without
        separate stamps (Open3D folders)."""
        return None

    def camera_pose_coverage(self) -> int | None:
        """How many frames have a ground-truth camera pose (known without decoding images),
        or None when the sequence carries no camera ground truth at all."""
        return None

    def __iter__(self) -> Iterator[RGBDFrame]:
        for i in range(len(self)):
            yield self[i]

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release open files; the default has nothing to release."""

    def __enter__(self) -> SequenceSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_index(self, index: int) -> int:
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError(f"frame {index} out of range for a sequence of {n} frames")
        return index


class SequenceWriter(abc.ABC):
    """Writes a whole sequence at ``path`` atomically (to a temporary sibling, then renamed)."""

    format_name: str = ""

    @abc.abstractmethod
    def write(
        self,
        path: Path,
        frames: Iterable[RGBDFrame],
        ground_truth: SequenceGroundTruth | None = None,
        options: WriteOptions | None = None,
    ) -> int:
        """Write ``frames`` to ``path``; return the number of frames written."""
