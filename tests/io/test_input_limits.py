"""Values the library refuses before using them: intrinsics and read options (NaN, inf,
out of range: a ValueError naming the field), image headers claiming more pixels than
any camera (refused before OpenCV allocates), damaged PNGs (refused before libpng prints),
timestamps beyond int64 nanoseconds, raw image sizes no buffer holds."""

from __future__ import annotations

import struct
import time
import zlib

import cv2
import numpy as np
import pytest

from gtsam_ip.errors import ConfigError, FormatError, SceneError
from gtsam_ip.io import codecs
from gtsam_ip.io.images import (
    MAX_IMAGE_PIXELS,
    check_image_header,
    decode_image_bytes,
    image_data_problem,
    image_header_size,
    read_rgb_image,
)
from gtsam_ip.io.source import ReadOptions, ReadOptionsError
from gtsam_ip.io.tum_trajectory import parse_timestamp_ns
from gtsam_ip.types import MAX_IMAGE_SIDE, Intrinsics

# ---------------------------------------------------------------------------- Intrinsics


@pytest.mark.parametrize(
    ("values", "needle"),
    [
        ((float("nan"), 554, 320, 240, 640, 480), "Intrinsics.fx = nan is not a finite number"),
        ((554, float("inf"), 320, 240, 640, 480), "Intrinsics.fy = inf is not a finite number"),
        ((554, 554, float("nan"), 240, 640, 480), "Intrinsics.cx = nan is not a finite number"),
        ((0.0, 554, 320, 240, 640, 480), "Intrinsics.fx = 0.0 must be positive"),
        ((-1.0, 554, 320, 240, 640, 480), "Intrinsics.fx = -1.0 must be positive"),
        ((1e300, 554, 320, 240, 640, 480), "Intrinsics.fx = 1e+300 is beyond 1e+06 pixels"),
        ((554, 554, 320, 240, 640.5, 480), "Intrinsics.width = 640.5 must be a whole number"),
        ((554, 554, 320, 240, float("nan"), 480), "Intrinsics.width = nan must be a whole"),
        ((554, 554, 320, 240, 640, -1), "Intrinsics.height = -1 must be a whole number"),
        ((554, 554, 320, 240, 60000, 480), "Intrinsics.width = 60000 must be a whole number"),
        ((554, 554, 320, 240, True, 480), "Intrinsics.width = True must be a whole number"),
        (("554", 554, 320, 240, 640, 480), "Intrinsics.fx = '554' is not a number"),
    ],
)
def test_intrinsics_refuse_values_no_camera_has(values, needle):
    with pytest.raises(ValueError, match=needle.replace("+", r"\+").replace(".", r"\.")):
        Intrinsics(*values)


def test_intrinsics_take_numpy_numbers_and_whole_floats():
    k = Intrinsics(np.float32(554.0), np.float64(554.0), 320, 240, np.int64(640), 480.0)
    assert (k.width, k.height) == (640, 480) and type(k.width) is int and type(k.height) is int
    assert k == Intrinsics(554.0, 554.0, 320, 240, 640, 480)
    # A size of 0 stands for "not known yet" (camera_info of some drivers).
    assert Intrinsics(60.0, 61.0, 31.5, 23.25, 0, 0).width == 0


# ---------------------------------------------------------------------------- ReadOptions


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sync_tolerance_s", float("nan")),
        ("sync_tolerance_s", float("inf")),
        ("sync_tolerance_s", -0.01),
        ("sync_tolerance_s", 1e300),  # its ns would overflow
        ("depth_scale", float("nan")),
        ("depth_scale", 0.0),
        ("depth_scale", 1e-300),  # depth in metres beyond float32
        ("depth_scale", float("inf")),
        ("rate_hz", float("nan")),
        ("rate_hz", 0.0),
        ("rate_hz", 1e-300),  # a frame's stamp would overflow
        ("rate_hz", True),
    ],
)
def test_read_options_refuse_values_out_of_range(field, value):
    with pytest.raises(ReadOptionsError, match=rf"ReadOptions\.{field} = ") as info:
        ReadOptions(**{field: value})
    # A ValueError for library users, a one-line ConfigError should it reach the CLI.
    assert isinstance(info.value, ValueError) and isinstance(info.value, ConfigError)


def test_read_options_keep_their_defaults_and_valid_values():
    assert ReadOptions().sync_tolerance_s == 0.02
    assert ReadOptions(sync_tolerance_s=0.0, depth_scale=1000, rate_hz=1e6).rate_hz == 1e6
    with pytest.raises(ReadOptionsError, match="must be an Intrinsics, got tuple"):
        ReadOptions(intrinsics=(554, 554, 320, 240, 640, 480))


# ---------------------------------------------------------------------------- image headers


def png_claiming(width: int, height: int) -> bytes:
    """A valid small PNG whose IHDR (CRC fixed) claims ``width`` x ``height``."""
    ok, buf = cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(buf.tobytes())
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])) & 0xFFFFFFFF)
    return bytes(data)


def jpeg_claiming(width: int, height: int) -> bytes:
    """A valid small JPEG whose start-of-frame claims ``width`` x ``height``."""
    ok, buf = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(buf.tobytes())
    pos = 2
    while data[pos + 1] not in (0xC0, 0xC2):
        pos += 2 + struct.unpack(">H", data[pos + 2 : pos + 4])[0]
    data[pos + 5 : pos + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def test_header_sizes_of_png_and_jpeg():
    assert image_header_size(png_claiming(640, 480)) == (640, 480)
    assert image_header_size(jpeg_claiming(640, 480)) == (640, 480)
    assert image_header_size(b"not an image") is None
    assert image_header_size(b"\xff\xd8\xff") is None  # too short to tell


@pytest.mark.parametrize("make", [png_claiming, jpeg_claiming])
def test_an_image_claiming_60000_by_60000_pixels_is_refused_before_decoding(tmp_path, make):
    path = tmp_path / "huge.img"
    path.write_bytes(make(60000, 60000))
    with pytest.raises(SceneError, match="claims 60000 x 60000 pixels in its header, beyond"):
        check_image_header(path, SceneError)  # what a scene's texture reading calls
    with pytest.raises(FormatError, match=r"huge.img: cannot decode the image \(the image claims"):
        read_rgb_image(path)
    # Within the limits: decoded as usual (the texture check passes it).
    path.write_bytes(make(8, 8))
    check_image_header(path)
    assert 16384 * 8192 == MAX_IMAGE_PIXELS and MAX_IMAGE_SIDE == 32768


def test_check_image_header_leaves_a_missing_file_to_the_decoder(tmp_path):
    check_image_header(tmp_path / "missing.png")  # no error: the caller's reader says it


def test_a_damaged_png_is_refused_before_libpng_complains(capfd):
    ok, buf = cv2.imencode(".png", np.random.default_rng(0).integers(0, 255, (24, 32, 3), np.uint8))
    data = bytearray(buf.tobytes())
    data[len(data) // 2 : len(data) // 2 + 8] = b"\xa5" * 8
    assert "CRC error in its 'IDAT' chunk" in image_data_problem(bytes(data))
    assert "truncated" in image_data_problem(buf.tobytes()[:-30])
    image, said = decode_image_bytes(bytes(data), cv2.IMREAD_UNCHANGED)
    assert image is None and "CRC error" in said
    assert capfd.readouterr().err == ""  # libpng printed nothing


def test_a_damaged_jpeg_decodes_with_the_complaint_captured(capfd):
    rgb = np.random.default_rng(0).integers(0, 255, (48, 64, 3), np.uint8)
    ok, buf = cv2.imencode(".jpg", rgb)
    data = bytearray(buf.tobytes())
    data[len(data) // 2 : len(data) // 2 + 16] = bytes(range(16))
    image, said = decode_image_bytes(bytes(data), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (48, 64, 3)
    assert "Corrupt JPEG data" in said
    assert capfd.readouterr().err == ""  # libjpeg's line was captured, not printed


# ---------------------------------------------------------------------------- stamps, sizes


@pytest.mark.parametrize("text", ["1e999999999", "-1e999999999", "9223372037", "1e400"])
def test_timestamps_beyond_int64_nanoseconds_are_refused(text):
    with pytest.raises(ValueError, match="beyond the int64 nanosecond range"):
        parse_timestamp_ns(text)
    assert parse_timestamp_ns("9223372036.854775807") == 2**63 - 1


def test_a_raw_image_of_one_row_with_a_huge_step_allocates_nothing():
    t0 = time.perf_counter()
    pixels = codecs.raw_image_array(bytes(3 * 4), 1, 4, "rgb8", 2**40)
    assert pixels.shape == (1, 4, 3) and time.perf_counter() - t0 < 1.0
    with pytest.raises(codecs.CodecError, match="more than 32768 per side"):
        codecs.raw_image_array(bytes(12), 100_000, 1, "mono8", 1)
