"""Options shared by several subcommands, and their translation into library objects."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gtsam_ip.errors import InputError


def add_read_options(parser: argparse.ArgumentParser) -> None:
    """Options of the sequence readers (``SEQUENCE`` inputs)."""
    from gtsam_ip.io.registry import FORMATS
    from gtsam_ip.io.source import ReadOptions

    d = ReadOptions()
    g = parser.add_argument_group("reading sequences")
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
        help="bags: camera_info topic giving the intrinsics (%(default)s)",
    )
    g.add_argument(
        "--sync-tolerance",
        type=float,
        default=d.sync_tolerance_s,
        metavar="SEC",
        help="pair RGB and depth at most this far apart in time (%(default)s s)",
    )
    g.add_argument(
        "--intrinsics",
        type=float,
        nargs=6,
        metavar=("FX", "FY", "CX", "CY", "W", "H"),
        help="pinhole intrinsics for folders without them (TUM, Open3D)",
    )
    g.add_argument(
        "--intrinsics-file",
        type=Path,
        metavar="JSON",
        help="intrinsics file: {fx, fy, cx, cy, width, height} or an Open3D "
        "PinholeCameraIntrinsic JSON",
    )
    g.add_argument(
        "--depth-scale",
        type=float,
        metavar="UNITS",
        help="16-bit depth units per metre (default: TUM 5000, Open3D folders 1000)",
    )
    g.add_argument(
        "--rate",
        type=float,
        default=d.rate_hz,
        metavar="HZ",
        help="Open3D folders: nominal frame rate for timestamps (%(default)s Hz)",
    )


def read_options(args: argparse.Namespace):
    from gtsam_ip.io.source import ReadOptions
    from gtsam_ip.types import Intrinsics

    intr = None
    if args.intrinsics is not None:
        fx, fy, cx, cy, w, h = args.intrinsics
        if w <= 0 or h <= 0 or w != int(w) or h != int(h) or fx <= 0 or fy <= 0:
            raise InputError(None, f"--intrinsics: invalid values {args.intrinsics}")
        intr = Intrinsics(fx, fy, cx, cy, int(w), int(h))
    if args.sync_tolerance <= 0:
        raise InputError(None, "--sync-tolerance must be positive")
    if args.depth_scale is not None and args.depth_scale <= 0:
        raise InputError(None, "--depth-scale must be positive")
    if args.rate <= 0:
        raise InputError(None, "--rate must be positive")
    return ReadOptions(
        rgb_topic=args.rgb_topic,
        depth_topic=args.depth_topic,
        camera_info_topic=args.camera_info_topic,
        sync_tolerance_s=args.sync_tolerance,
        intrinsics=intr,
        intrinsics_file=args.intrinsics_file,
        depth_scale=args.depth_scale,
        rate_hz=args.rate,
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
        raise OutputError(f"{out}: the folder {parent} does not exist")
    if sequence is not None:
        seq, dst = sequence.resolve(), out.resolve()
        if dst == seq or dst in seq.parents:
            raise OutputError(f"{out}: would replace the input sequence {sequence}")
