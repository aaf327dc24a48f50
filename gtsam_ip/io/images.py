"""Image files shared by the folder formats (TUM, Open3D/Redwood): colour, depth, masks;
and the checks every decoded image goes through first (files and bag messages alike).

Decoding goes through OpenCV (imported on first use); every failure names the file.
Depth images hold raw integer units (``depth_scale`` per metre, 0 = invalid); in memory
depth is float32 metres with NaN for invalid.

Before OpenCV sees a PNG or JPEG, its header is read: an image claiming more than
:data:`MAX_IMAGE_PIXELS` pixels (or a side over :data:`~gtsam_ip.types.MAX_IMAGE_SIDE`) is
refused before anything is allocated for it, and a PNG whose chunks fail their CRC or end
early is refused before libpng prints its complaint. What the C decoders still write on
the process's stderr (libjpeg's "Corrupt JPEG data") is captured and becomes the error,
or a warning when the image decodes nevertheless.
"""

from __future__ import annotations

import contextlib
import logging
import os
import struct
import sys
import tempfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from gtsam_ip.errors import FormatError, InputError
from gtsam_ip.types import MAX_IMAGE_SIDE, Intrinsics

log = logging.getLogger(__name__)

#: The most pixels an image file or compressed message may claim in its header: 2^27
#: (about 134 megapixels, 16384 x 8192), far beyond any RGB-D camera or texture, and what
#: OpenCV would allocate gigabytes for (or refuse with its own error).
MAX_IMAGE_PIXELS = 1 << 27

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (they carry the size): C0-CF but DHT (C4), JPG (C8), DAC (CC).
_JPEG_SOF = {0xC0 + k for k in range(16)} - {0xC4, 0xC8, 0xCC}


def image_header_size(data: bytes) -> tuple[int, int] | None:
    """``(width, height)`` a PNG's IHDR or a JPEG's start-of-frame claims; None for other
    data or a header too short to tell."""
    if data[:8] == PNG_SIGNATURE and len(data) >= 24 and data[12:16] == b"IHDR":
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"\xff\xd8":
        pos = 2
        while pos + 4 <= len(data):
            if data[pos] != 0xFF:
                return None
            marker = data[pos + 1]
            if marker == 0xFF:  # fill byte
                pos += 1
                continue
            if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
                pos += 2
                continue
            (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
            if marker in _JPEG_SOF:
                if pos + 9 > len(data):
                    return None
                height, width = struct.unpack(">HH", data[pos + 5 : pos + 9])
                return width, height
            if marker == 0xDA or length < 2:  # start of scan: no frame header before it
                return None
            pos += 2 + length
    return None


def _png_problem(data: bytes) -> str | None:
    """What is wrong with a PNG's chunk structure (a CRC, a truncation), or None."""
    pos = len(PNG_SIGNATURE)
    first = True
    while True:
        if pos + 12 > len(data):
            return f"the PNG is truncated ({len(data)} bytes, no IEND chunk)"
        length, kind = struct.unpack(">I4s", data[pos : pos + 8])
        end = pos + 12 + length
        if end > len(data):
            return f"the PNG is truncated (its {kind!r} chunk runs past the end)"
        if first and (kind != b"IHDR" or length != 13):
            return "the PNG does not start with its IHDR chunk"
        first = False
        (crc,) = struct.unpack(">I", data[end - 4 : end])
        if zlib.crc32(data[pos + 4 : end - 4]) & 0xFFFFFFFF != crc:
            return f"the PNG is corrupt (CRC error in its {kind.decode('latin-1')!r} chunk)"
        if kind == b"IEND":
            return None
        pos = end


def image_data_problem(data: bytes) -> str | None:
    """Why ``data`` (an image file's bytes, or a compressed message's payload) must not be
    handed to the decoder: a header claiming too many pixels, a damaged PNG; else None."""
    size = image_header_size(data)
    if size is not None:
        width, height = size
        if width > MAX_IMAGE_SIDE or height > MAX_IMAGE_SIDE or width * height > MAX_IMAGE_PIXELS:
            return (
                f"the image claims {width} x {height} pixels in its header, beyond the limit "
                f"of {MAX_IMAGE_SIDE} per side and {MAX_IMAGE_PIXELS} in all"
            )
        if width == 0 or height == 0:
            return f"the image claims {width} x {height} pixels in its header"
    if data[:8] == PNG_SIGNATURE:
        return _png_problem(data)
    return None


def check_image_header(path: str | Path, error: type[InputError] = FormatError) -> None:
    """Raise ``error(path, problem)`` when the image file at ``path`` must not be decoded
    (:func:`image_data_problem`: a header claiming more than :data:`MAX_IMAGE_PIXELS`, a
    damaged PNG). A file that cannot be read is left to the decoder's own error."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return
    problem = image_data_problem(data)
    if problem is not None:
        raise error(path, problem)


@contextlib.contextmanager
def captured_native_stderr() -> Iterator[list[str]]:
    """Collect what C libraries write on file descriptor 2 while the block runs (libjpeg's
    and OpenCV's own warnings): the list is filled, line by line, when the block ends.
    Without a usable descriptor 2 nothing is captured."""
    lines: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        if sys.stderr is not None:
            sys.stderr.flush()
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", errors="replace")
            lines.extend(" ".join(ln.split()) for ln in text.splitlines() if ln.strip())


def decode_image_bytes(data: bytes, flags: int) -> tuple[np.ndarray | None, str]:
    """OpenCV's ``imdecode`` of ``data`` after :func:`image_data_problem`: ``(image, "")``,
    ``(None, why)`` when it must not or does not decode (``why`` is e.g. "corrupt or not an
    image"), or ``(image, complaint)`` when it decodes with the decoder's complaints (e.g. a
    damaged JPEG)."""
    import cv2

    problem = image_data_problem(data)
    if problem is not None:
        return None, problem
    buffer = np.frombuffer(data, dtype=np.uint8)
    with captured_native_stderr() as said:
        try:
            image = cv2.imdecode(buffer, flags) if buffer.size else None
        except cv2.error as exc:
            image = None
            said.append(" ".join(str(exc).split()))
    complaint = "; ".join(said)
    if image is None:
        return None, complaint or "corrupt or not an image"
    return image, complaint


_complained = False


def decoded_with_complaints(where: str | Path, said: str) -> None:
    """Log that an image decoded although its decoder complained (some cameras write every
    JPEG with a few extraneous bytes): the first time as a warning, then at debug level."""
    global _complained
    if _complained:
        log.debug("%s: decoded with errors: %s", where, said)
        return
    _complained = True
    log.warning(
        "%s: decoded with errors: %s (further images decoded with errors are logged with -vv)",
        where,
        said,
    )


def _imread(path: Path) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise InputError(path, "no such image file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    image, said = decode_image_bytes(data, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FormatError(path, f"cannot decode the image ({said})")
    if said:
        decoded_with_complaints(path, said)
    return image


def read_rgb_image(path: str | Path) -> np.ndarray:
    """An 8-bit colour (or grey) image file as ``(H, W, 3)`` uint8 in RGB order."""
    import cv2

    path = Path(path)
    image = _imread(path)
    if image.dtype != np.uint8:
        raise FormatError(path, f"colour image is {image.dtype}, expected 8-bit")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    if image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    raise FormatError(path, f"colour image has {image.shape[2]} channels")


def read_depth_image(path: str | Path, depth_scale: float) -> np.ndarray:
    """A 16-bit depth image as ``(H, W)`` float32 metres (raw / ``depth_scale``), NaN for 0."""
    path = Path(path)
    raw = _imread(path)
    if raw.ndim != 2:
        raise FormatError(path, f"depth image has {raw.shape[2]} channels, expected one")
    if raw.dtype != np.uint16:
        bits = "8-bit" if raw.dtype == np.uint8 else str(raw.dtype)
        raise FormatError(path, f"depth image is {bits}, expected 16-bit")
    depth = raw.astype(np.float32) / np.float32(depth_scale)
    depth[raw == 0] = np.nan
    return depth


def read_instance_mask(path: str | Path) -> np.ndarray:
    """A 16-bit instance mask PNG (0 = none, k = object index k-1) as int32 with -1 = none."""
    path = Path(path)
    raw = _imread(path)
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise FormatError(path, "instance mask must be a single-channel 16-bit image")
    return raw.astype(np.int32) - 1


def depth_to_raw(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """Metres to uint16 raw units, ``round(z * scale)``; NaN, <= 0 or out of range -> 0."""
    with np.errstate(invalid="ignore", over="ignore"):
        raw = np.rint(np.asarray(depth, dtype=np.float64) * depth_scale)
        ok = np.isfinite(raw) & (raw > 0) & (raw <= np.iinfo(np.uint16).max)
    return np.where(ok, raw, 0).astype(np.uint16)


def check_image_size(path: Path, image: np.ndarray, intrinsics: Intrinsics) -> None:
    """Raise FormatError when ``image`` is not intrinsics.width x intrinsics.height."""
    h, w = image.shape[:2]
    if (w, h) != (intrinsics.width, intrinsics.height):
        raise FormatError(
            path,
            f"image is {w}x{h} but the intrinsics are for {intrinsics.width}x{intrinsics.height}",
        )
