"""TUM trajectory files and integer-nanosecond timestamps.

A TUM trajectory holds ``timestamp tx ty tz qx qy qz qw`` lines; a pose maps points of the
moving frame into the fixed frame (T_world_cam for a camera trajectory, T_world_obj for an
object). Timestamps are parsed from their decimal text into integer nanoseconds, never
through a float, so that a written sequence reads back to the nanosecond.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gtsam_ip.errors import FormatError, InputError, OutputError
from gtsam_ip.io.atomic import atomic_output

#: Nanoseconds per second.
NS_PER_S = 10**9
#: Timestamps are int64 nanoseconds (as in ROS): at most this many seconds from 1970 (2262).
MAX_TIMESTAMP_S = Decimal(2**63 - 1) / NS_PER_S


# --------------------------------------------------------------------------- timestamps


def parse_timestamp_ns(text: str) -> int:
    """Seconds as decimal text (``"1305031102.175304"``) to integer ns, rounded to the ns.

    Raises ValueError on text that is not a finite number.
    """
    try:
        value = Decimal(text)
    except InvalidOperation:
        raise ValueError(f"not a number: {text!r}") from None
    if not value.is_finite():
        raise ValueError(f"not a finite number: {text!r}")
    # Before any arithmetic: 1e999999999 would overflow the decimal context, 1e30 int64.
    if value.copy_abs() > MAX_TIMESTAMP_S:  # copy_abs: no rounding, no overflow
        raise ValueError(f"beyond the int64 nanosecond range (year 2262): {text!r}")
    return int((value * NS_PER_S).to_integral_value())


def format_timestamp(ns: int, min_decimals: int = 9) -> str:
    """Integer ns to decimal seconds text: ``min_decimals`` decimals when exact, else more
    (up to 9, the nanosecond); the default writes every stamp with 9 decimals."""
    sign = "-" if ns < 0 else ""
    seconds, frac = divmod(abs(int(ns)), NS_PER_S)
    digits = f"{frac:09d}".rstrip("0").ljust(min_decimals, "0")
    return f"{sign}{seconds}.{digits}"


def seconds_to_ns(t: float) -> int:
    """Float seconds to ns through the shortest decimal that round-trips the float."""
    if not math.isfinite(t):
        raise ValueError(f"timestamp {t!r} is not finite")
    return parse_timestamp_ns(repr(float(t)))


# --------------------------------------------------------------------------- timestamped rows


@dataclass(frozen=True)
class StampedRow:
    """One row of a timestamped TUM text file: its 1-based line number, its timestamp in ns
    and all its fields (the timestamp text first)."""

    line: int
    stamp_ns: int
    fields: tuple[str, ...]


def read_stamped_rows(path: Path, n_fields: int, what: str) -> list[StampedRow]:
    """Non-comment rows of a TUM text file, each with exactly ``n_fields`` fields.

    Fields are separated by whitespace or commas (as TUM's own tools accept); the first
    is a timestamp. Rows are returned sorted by timestamp; duplicates are an error.
    """
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc})") from None
    rows: list[StampedRow] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = tuple(line.replace(",", " ").split())
        if len(fields) != n_fields:
            raise FormatError(path, f"line {number}: expected '{what}', got {raw.strip()!r}")
        try:
            stamp = parse_timestamp_ns(fields[0])
        except ValueError:
            raise FormatError(path, f"line {number}: bad timestamp {fields[0]!r}") from None
        rows.append(StampedRow(number, stamp, fields))
    rows.sort(key=lambda r: r.stamp_ns)
    for a, b in zip(rows, rows[1:], strict=False):
        if a.stamp_ns == b.stamp_ns:
            raise FormatError(path, f"line {b.line}: timestamp {b.fields[0]} repeats line {a.line}")
    return rows


# --------------------------------------------------------------------------- association


def associate(
    first_ns: Sequence[int], second_ns: Sequence[int], max_difference_ns: int
) -> list[tuple[int, int]]:
    """Pair two timestamp lists as TUM's associate.py does.

    Every pair closer than ``max_difference_ns`` is a candidate; candidates are taken
    greedily by smallest difference (ties by the first, then the second timestamp), each
    element used at most once. Returns index pairs ``(i, j)`` sorted by ``first_ns[i]``.
    """
    order_b = sorted(range(len(second_ns)), key=lambda j: second_ns[j])
    sorted_b = [second_ns[j] for j in order_b]
    candidates: list[tuple[int, int, int, int, int]] = []
    for i, a in enumerate(first_ns):
        lo = bisect.bisect_right(sorted_b, a - max_difference_ns)
        hi = bisect.bisect_left(sorted_b, a + max_difference_ns)
        for k in range(lo, hi):
            b = sorted_b[k]
            candidates.append((abs(a - b), a, b, i, order_b[k]))
    candidates.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs = []
    for _, _, _, i, j in candidates:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    pairs.sort(key=lambda p: first_ns[p[0]])
    return pairs


# --------------------------------------------------------------------------- trajectories


def _pose_from_row(path: Path, row: StampedRow) -> np.ndarray:
    try:
        values = np.array([float(v) for v in row.fields[1:]])
    except ValueError:
        raise FormatError(path, f"line {row.line}: pose values are not numbers") from None
    if not np.all(np.isfinite(values)):
        raise FormatError(path, f"line {row.line}: pose values are not finite")
    q = values[3:]
    norm = np.linalg.norm(q)
    if norm < 1e-6:
        raise FormatError(path, f"line {row.line}: the quaternion is zero")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    T[:3, 3] = values[:3]
    return T


def read_tum_trajectory_ns(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory: ``(timestamps_ns (N,) int64, poses (N, 4, 4))``, sorted.

    Each line is ``timestamp tx ty tz qx qy qz qw``; a pose maps points of the moving
    frame into the fixed frame (T_world_cam for a camera trajectory).
    """
    path = Path(path)
    rows = read_stamped_rows(path, 8, "timestamp tx ty tz qx qy qz qw")
    stamps = np.array([r.stamp_ns for r in rows], dtype=np.int64)
    poses = np.array([_pose_from_row(path, r) for r in rows]).reshape(-1, 4, 4)
    return stamps, poses


def read_tum_trajectory(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory: ``(timestamps_s (N,) float64, poses (N, 4, 4) float64)``."""
    stamps, poses = read_tum_trajectory_ns(path)
    return stamps / 1e9, poses


#: Decimals of the pose values in trajectory files: picometres and ~1e-12 of a quaternion,
#: far below any sensor's precision, and above float64's rounding noise, so that a value
#: that is zero up to rounding (1e-22) prints as 0.
POSE_DECIMALS = 12


def format_number(value: float, decimals: int = POSE_DECIMALS) -> str:
    """Fixed-point text with ``decimals`` decimals and trailing zeros dropped; zero is "0"."""
    text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("", "-0") else text


def trajectory_text(stamps_ns: Sequence[int], poses: Sequence[np.ndarray], where: Path) -> str:
    """The text of a TUM trajectory file; ``where`` names the file in OutputError messages.

    Timestamps have 9 decimals (exact ns), pose values :data:`POSE_DECIMALS` decimals
    without trailing zeros (:func:`format_number`)."""
    if len(stamps_ns) != len(poses):
        raise OutputError(f"{where}: {len(stamps_ns)} timestamps but {len(poses)} poses")
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for stamp, T in zip(stamps_ns, poses, strict=True):
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise OutputError(f"{where}: the pose at {format_timestamp(stamp)} is not a finite 4x4")
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        if q[3] < 0:  # one sign per rotation keeps files comparable
            q = -q
        values = " ".join(format_number(float(v)) for v in (*T[:3, 3], *q))
        lines.append(f"{format_timestamp(stamp, 9)} {values}")
    return "\n".join(lines) + "\n"


def write_tum_trajectory_ns(
    path: str | Path, timestamps_ns: Sequence[int], poses: Sequence[np.ndarray]
) -> None:
    """Write a TUM trajectory (atomically, replacing ``path``) from integer-ns timestamps."""
    path = Path(path)
    text = trajectory_text([int(t) for t in timestamps_ns], poses, path)
    with atomic_output(path, overwrite=True) as tmp:
        tmp.write_text(text)


def write_tum_trajectory(
    path: str | Path, timestamps_s: Sequence[float], poses: Sequence[np.ndarray]
) -> None:
    """Write a TUM trajectory ``timestamp tx ty tz qx qy qz qw`` (atomically; evo reads it).

    ``timestamps_s`` are float seconds, written as the shortest decimal that round-trips
    each float; ``poses`` are 4x4 (T_world_cam for a camera trajectory).
    """
    write_tum_trajectory_ns(path, [seconds_to_ns(float(t)) for t in timestamps_s], poses)


def interpolate_poses(
    sample_ns: np.ndarray, sample_poses: np.ndarray, query_ns: Sequence[int], tolerance_ns: int
) -> list[np.ndarray | None]:
    """Poses at ``query_ns`` from a sorted trajectory, or None where it has no support.

    A query equal to a sample takes that sample; a query between two samples both within
    ``tolerance_ns`` of it is interpolated (linear in translation, slerp in rotation); else
    the nearest sample within ``tolerance_ns`` is taken, as the TUM benchmark's tools
    associate stamps (so a trajectory that starts a few ms after the first frame still
    covers it); anything else (no sample that close) is None.
    """
    out: list[np.ndarray | None] = []
    stamps = sample_ns.tolist()
    for q in query_ns:
        k = bisect.bisect_left(stamps, q)
        if k < len(stamps) and stamps[k] == q:
            out.append(sample_poses[k].copy())
            continue
        before = q - stamps[k - 1] if k > 0 else None
        after = stamps[k] - q if k < len(stamps) else None
        bracketed = before is not None and after is not None
        if not bracketed or before > tolerance_ns or after > tolerance_ns:
            near = [(d, j) for d, j in ((before, k - 1), (after, k)) if d is not None]
            d, j = min(near, default=(None, -1))
            out.append(sample_poses[j].copy() if d is not None and d <= tolerance_ns else None)
            continue
        t0, t1 = stamps[k - 1], stamps[k]
        a = (q - t0) / (t1 - t0)
        T0, T1 = sample_poses[k - 1], sample_poses[k]
        R0 = Rotation.from_matrix(T0[:3, :3])
        R_delta = R0.inv() * Rotation.from_matrix(T1[:3, :3])
        T = np.eye(4)
        T[:3, :3] = (R0 * Rotation.from_rotvec(a * R_delta.as_rotvec())).as_matrix()
        T[:3, 3] = (1.0 - a) * T0[:3, 3] + a * T1[:3, 3]
        out.append(T)
    return out
