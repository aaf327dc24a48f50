"""RGB-D sequence I/O: the data model, the source interface and the format registry."""

from gtsam_ip.io.registry import (
    FORMATS,
    WRITABLE_FORMATS,
    detect_format,
    detect_write_format,
    open_sequence,
    write_sequence,
)
from gtsam_ip.io.source import ReadOptions, SequenceSource, SequenceWriter, WriteOptions
from gtsam_ip.types import (
    DEFAULT_FRAME_ID,
    FETCH_HEAD_CAMERA,
    FrameGroundTruth,
    Intrinsics,
    ObjectInfo,
    RGBDFrame,
    SequenceGroundTruth,
)

__all__ = [
    "DEFAULT_FRAME_ID",
    "FETCH_HEAD_CAMERA",
    "FORMATS",
    "WRITABLE_FORMATS",
    "FrameGroundTruth",
    "Intrinsics",
    "ObjectInfo",
    "RGBDFrame",
    "ReadOptions",
    "SequenceGroundTruth",
    "SequenceSource",
    "SequenceWriter",
    "WriteOptions",
    "detect_format",
    "detect_write_format",
    "open_sequence",
    "write_sequence",
]
