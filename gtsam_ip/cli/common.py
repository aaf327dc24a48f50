"""Options shared by several subcommands, and their translation into library objects.

Exit codes: 0 success; 1 bad input (a sequence, file or configuration that cannot be used,
:class:`gtsam_ip.errors.GtsamIpError`); 2 bad command-line arguments (argparse's own errors
and :class:`UsageError`: a value of the wrong type or out of range), argparse's convention.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


class UsageError(Exception):
    """A command-line value found bad after parsing: exit 2 with the usage, as argparse does."""


def _number(text: str, kind: type, what: str, ok) -> int | float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if kind is float and value != value:  # NaN
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    if not ok(value):
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _number(text, int, "a positive integer", lambda v: v >= 1)


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _number(text, int, "an integer >= 0", lambda v: v >= 0)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    return _number(text, float, "a positive number", lambda v: 0 < v < float("inf"))


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    return _number(text, float, "a finite number", lambda v: abs(v) < float("inf"))


def add_read_options(parser: argparse.ArgumentParser) -> None:
    """Options of the sequence readers (``SEQUENCE`` inputs)."""
    from gtsam_ip.io.cameras import CAMERAS
    from gtsam_ip.io.registry import FORMATS
    from gtsam_ip.io.source import ReadOptions

    d = ReadOptions()
    g = parser.add_argument_group(
        "reading sequences",
        # Pre-wrapped: the subcommands' RawDescriptionHelpFormatter keeps line breaks.
        "Intrinsics come from --intrinsics, --camera or --intrinsics-file when given (for\n"
        "bags too: they override camera_info), else from the sequence (camera_info,\n"
        "camera.json). Bags: when Fetch's default topics are absent, the colour, depth and\n"
        "camera_info topics are guessed if the choice is unambiguous (a warning names them).",
    )
    g.add_argument(
        "--input-format",
        choices=sorted(FORMATS),
        help="format of the input sequence (default: detected from the path)",
    )
    g.add_argument("--rgb-topic", default=d.rgb_topic, help="bags: RGB image topic (%(default)s)")
    g.add_argument(
        "--depth-topic", default=d.depth_topic, help="bags: depth image topic (%(default)s)"
    )
    g.add_argument(
        "--camera-info-topic",
        default=d.camera_info_topic,
        help="bags: camera_info topic giving the intrinsics and distortion (%(default)s)",
    )
    g.add_argument(
        "--sync-tolerance",
        type=positive_float,
        default=d.sync_tolerance_s,
        metavar="SEC",
        help="pair RGB and depth, and ground truth with frames, at most this far apart in "
        "time (%(default)s s, the TUM benchmark's tolerance)",
    )
    which = g.add_mutually_exclusive_group()
    which.add_argument(
        "--intrinsics",
        type=float,
        nargs=6,
        metavar=("FX", "FY", "CX", "CY", "W", "H"),
        help="pinhole intrinsics; override the sequence's own (bags' camera_info, folders' "
        "camera files)",
    )
    which.add_argument(
        "--camera",
        choices=list(CAMERAS),
        help="a published camera model, distortion included; overrides the sequence's own "
        "intrinsics: " + "; ".join(f"{name}: {m.description}" for name, m in CAMERAS.items()),
    )
    which.add_argument(
        "--intrinsics-file",
        type=Path,
        metavar="JSON",
        help="intrinsics file: {fx, fy, cx, cy, width, height[, distortion]} or an Open3D "
        "PinholeCameraIntrinsic JSON; overrides the sequence's own",
    )
    g.add_argument(
        "--distortion",
        type=finite_float,
        nargs=5,
        metavar=("K1", "K2", "P1", "P2", "K3"),
        help="lens distortion (plumb_bob / radtan, OpenCV's order) replacing that of the "
        "intrinsics, whatever their source; 0 0 0 0 0 for rectified images",
    )
    g.add_argument(
        "--depth-scale",
        type=positive_float,
        metavar="UNITS",
        help="16-bit depth units per metre (default: TUM 5000, Open3D folders 1000)",
    )
    g.add_argument(
        "--rate",
        type=positive_float,
        default=d.rate_hz,
        metavar="HZ",
        help="Open3D folders: nominal frame rate for timestamps (%(default)s Hz)",
    )
    g.add_argument(
        "--gt-world-frame",
        metavar="FRAME",
        help="bags: read ground-truth camera poses from /tf, the chain from FRAME to the "
        "camera frame (TUM bags: /world)",
    )
    g.add_argument(
        "--gt-camera-frame",
        metavar="FRAME",
        help="bags, with --gt-world-frame: the camera frame in /tf (default: the colour "
        "images' frame id; TUM bags: /openni_rgb_optical_frame)",
    )


def read_options(args: argparse.Namespace):
    from gtsam_ip.io.source import ReadOptions
    from gtsam_ip.types import Intrinsics

    intr = None
    if args.intrinsics is not None:
        fx, fy, cx, cy, w, h = args.intrinsics
        bad = not all(abs(v) < float("inf") for v in args.intrinsics)
        if bad or w <= 0 or h <= 0 or w != int(w) or h != int(h) or fx <= 0 or fy <= 0:
            raise UsageError(
                f"--intrinsics: invalid values {args.intrinsics} (positive FX FY, whole W H)"
            )
        intr = Intrinsics(fx, fy, cx, cy, int(w), int(h))
    if args.gt_camera_frame is not None and args.gt_world_frame is None:
        raise UsageError("--gt-camera-frame needs --gt-world-frame")
    return ReadOptions(
        rgb_topic=args.rgb_topic,
        depth_topic=args.depth_topic,
        camera_info_topic=args.camera_info_topic,
        sync_tolerance_s=args.sync_tolerance,
        intrinsics=intr,
        camera=args.camera,
        intrinsics_file=args.intrinsics_file,
        distortion=None if args.distortion is None else tuple(args.distortion),
        depth_scale=args.depth_scale,
        rate_hz=args.rate,
        gt_world_frame=args.gt_world_frame,
        gt_camera_frame=args.gt_camera_frame,
    )


def open_input(args: argparse.Namespace, path: Path):
    from gtsam_ip.io.registry import open_sequence

    return open_sequence(path, args.input_format, read_options(args))


def add_write_options(parser: argparse.ArgumentParser) -> None:
    from gtsam_ip.io.registry import WRITABLE_FORMATS

    g = parser.add_argument_group("writing sequences")
    g.add_argument(
        "--format",
        choices=WRITABLE_FORMATS,
        help="output format (default: from the destination: .bag ros1, .mcap mcap, "
        ".db3 sqlite3, else a TUM folder)",
    )
    g.add_argument(
        "--compression",
        choices=("none", "png", "jpeg"),
        default="none",
        help="bags: 'none' writes raw sensor_msgs/Image; 'png' (lossless) or 'jpeg' write "
        "CompressedImage RGB and compressedDepth (PNG, millimetres) depth (%(default)s)",
    )
    g.add_argument(
        "--compress-chunks",
        action="store_true",
        help="bags: compress storage chunks losslessly (mcap zstd, ROS1 lz4; not sqlite3)",
    )
    g.add_argument("--overwrite", action="store_true", help="replace an existing destination")


def write_options(args: argparse.Namespace):
    from gtsam_ip.io.source import WriteOptions

    return WriteOptions(
        compression=args.compression,
        compress_chunks=args.compress_chunks,
        overwrite=args.overwrite,
    )


def progress(iterable, total: int | None, desc: str, quiet: bool = False):
    """A tqdm progress bar on stderr, off when quiet or stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(
        iterable,
        total=total,
        desc=desc,
        unit="frame",
        disable=quiet or not sys.stderr.isatty(),
        file=sys.stderr,
        dynamic_ncols=True,
    )


def check_output(out: Path, overwrite: bool, sequence: Path | None = None) -> None:
    """Refuse an output before any work: existing (without ``--overwrite``), in a missing
    folder, or one that would replace the input ``sequence`` (it or a folder above it)."""
    from gtsam_ip.errors import OutputError

    if out.exists() and not overwrite:
        raise OutputError(f"{out}: already exists (pass --overwrite to replace it)")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        # Name the real obstacle: a file where a folder should be, or the missing folder.
        blocker = next((p for p in (parent, *parent.parents) if p.exists()), None)
        if blocker is not None and not blocker.is_dir():
            raise OutputError(f"{out}: {blocker} is a file, not a folder")
        raise OutputError(f"{out}: the folder {parent} does not exist")
    if sequence is not None:
        seq, dst = sequence.resolve(), out.resolve()
        if dst == seq or dst in seq.parents:
            raise OutputError(f"{out}: would replace the input sequence {sequence}")
