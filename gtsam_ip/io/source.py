"""The interface every RGB-D sequence source implements, and the writer interface."""

from __future__ import annotations

import abc
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gtsam_ip.types import Intrinsics, RGBDFrame, SequenceGroundTruth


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
    #: Intrinsics given by the user (TUM and Open3D folders; overrides a file).
    intrinsics: Intrinsics | None = None
    #: A file with intrinsics (JSON of fx, fy, cx, cy, width, height, or an Open3D
    #: PinholeCameraIntrinsic JSON).
    intrinsics_file: Path | None = None
    #: Raw depth units per metre for 16-bit depth images; None means the format's
    #: default (TUM 5000, Open3D folders 1000).
    depth_scale: float | None = None
    #: Nominal frame rate of formats without timestamps (Open3D folders).
    rate_hz: float = 30.0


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
