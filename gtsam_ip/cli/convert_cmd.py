"""``gtsam-ip convert SRC DST``: between the writable formats."""

from __future__ import annotations

import argparse
from pathlib import Path

from gtsam_ip.cli.common import (
    add_read_options,
    add_write_options,
    check_output,
    open_input,
    progress,
    write_options,
)

HELP = """\
Convert a sequence, with its ground truth, into another format.

The output format comes from --format or else from DST: '.bag' a ROS1 bag, '.mcap'
a ROS2 mcap bag, '.db3' a ROS2 sqlite3 bag (ROS2 bags are folders, as rosbags
writes them), anything else a TUM RGB-D folder. The output is written atomically:
on any error nothing is left at DST.

The intrinsics written are the ones read (--camera, --intrinsics, --distortion apply),
lens distortion included (camera_info D, camera.json), and each depth image keeps its own
stamp, so a real camera's colour-depth offsets survive the conversion."""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a sequence to another format",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("src", type=Path, metavar="SRC", help="input sequence")
    p.add_argument("dst", type=Path, metavar="DST", help="output path")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_read_options(p)
    add_write_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gtsam_ip.io.registry import detect_write_format, write_sequence

    check_output(args.dst, args.overwrite, args.src)
    fmt = args.format or detect_write_format(args.dst)
    with open_input(args, args.src) as source:
        frames = progress(source, len(source), f"convert -> {fmt}", args.quiet)
        n = write_sequence(args.dst, frames, source.ground_truth, fmt, write_options(args))
    print(f"wrote {n} frames to {args.dst} ({fmt})")
    return 0
