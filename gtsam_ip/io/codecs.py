"""Encoding and decoding of ROS image payloads: sensor_msgs/Image and CompressedImage.

The functions work on the fields of a message (bytes, sizes, encoding strings), not
on message objects, so they are independent of rosbags and of ROS1/ROS2 spelling.
Decoders return the data model's arrays (:mod:`gtsam_ip.types`): RGB as
``(H, W, 3)`` uint8 in RGB order, depth as ``(H, W)`` float32 metres with NaN where
invalid, instance masks as ``(H, W)`` int32 with -1 where no object. Every returned
array is a fresh, writeable copy (rosbags deserializes into read-only views).

Problems with a payload raise :class:`CodecError` (a :class:`FormatError` without a
path); the bag reader re-raises it naming the bag, topic and stamp.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np

from gtsam_ip.errors import FormatError
from gtsam_ip.io.images import PNG_SIGNATURE, decode_image_bytes, decoded_with_complaints
from gtsam_ip.types import MAX_IMAGE_SIDE

#: Raw encodings accepted for colour images, with their channel count.
RGB_ENCODINGS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
#: Raw encodings accepted for depth images (16-bit ones hold millimetres by REP 118).
DEPTH_ENCODINGS = ("16UC1", "mono16", "32FC1")
#: ROS's conventional unit of 16-bit depth: millimetres.
MM_PER_M = 1000.0

#: compressed_depth_image_transport's ConfigHeader: int32 format, float32 depthQuantA,
#: float32 depthQuantB.
_DEPTH_HEADER = struct.Struct("<iff")
#: compressed_depth_image_transport's defaults for 32FC1 depth: depth_quantization and
#: depth_max; they give depthQuantA = q (q + 1) and depthQuantB = 1 - A / depth_max.
DEFAULT_DEPTH_QUANTIZATION = 100.0
DEFAULT_DEPTH_MAX_M = 10.0

# (numpy dtype without byte order, channels) of each raw encoding we can unpack.
_RAW_LAYOUT: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "mono8": ("u1", 1),
    "8UC1": ("u1", 1),
    "16UC1": ("u2", 1),
    "mono16": ("u2", 1),
    "32FC1": ("f4", 1),
}


class CodecError(FormatError):
    """An image payload that cannot be decoded or encoded (no path attached)."""

    def __init__(self, problem: str):
        super().__init__(None, problem)


def raw_image_array(
    data: bytes | np.ndarray,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: bool = False,
) -> np.ndarray:
    """Unpack a sensor_msgs/Image payload into ``(H, W)`` or ``(H, W, C)``, honouring ``step``.

    ``step`` is the row length in bytes and may exceed ``width * pixel size`` (padded rows);
    the padding is dropped. The result is a native-byte-order copy.
    """
    layout = _RAW_LAYOUT.get(encoding)
    if layout is None:
        raise CodecError(f"unsupported image encoding {encoding!r}")
    kind, channels = layout
    dtype = np.dtype(("<" if not is_bigendian else ">") + kind)
    row_bytes = width * channels * dtype.itemsize
    if height <= 0 or width <= 0:
        raise CodecError(f"empty {encoding} image of {width}x{height} pixels")
    if height > MAX_IMAGE_SIDE or width > MAX_IMAGE_SIDE:
        raise CodecError(
            f"{encoding} image of {width}x{height} pixels: more than {MAX_IMAGE_SIDE} per side"
        )
    if step < row_bytes:
        raise CodecError(f"{encoding} image: step {step} is less than a row of {row_bytes} bytes")
    if height == 1:
        step = row_bytes  # a single row has no padding (and a damaged step allocates nothing)
    buf = np.frombuffer(data, dtype=np.uint8)
    # The last row need not carry its padding.
    needed = (height - 1) * step + row_bytes
    if buf.size < needed:
        raise CodecError(
            f"{encoding} image of {width}x{height} (step {step}) needs {needed} bytes, "
            f"got {buf.size}"
        )
    if buf.size < height * step:
        buf = np.concatenate([buf, np.zeros(height * step - buf.size, np.uint8)])
    rows = buf[: height * step].reshape(height, step)[:, :row_bytes]
    pixels = np.ascontiguousarray(rows).view(dtype).astype(dtype.newbyteorder("="))
    return (
        pixels.reshape(height, width, channels) if channels > 1 else pixels.reshape(height, width)
    )


def rgb_from_raw(
    data: bytes | np.ndarray,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: bool = False,
) -> np.ndarray:
    """A colour sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8, mono8) as ``(H, W, 3)`` RGB uint8."""
    if encoding not in RGB_ENCODINGS:
        raise CodecError(
            f"unsupported colour encoding {encoding!r} (supported: {', '.join(RGB_ENCODINGS)})"
        )
    pixels = raw_image_array(data, height, width, encoding, step, is_bigendian)
    if encoding == "mono8":
        return np.repeat(pixels[:, :, None], 3, axis=2)
    if encoding.startswith("bgr"):
        return np.ascontiguousarray(pixels[:, :, 2::-1])
    return np.ascontiguousarray(pixels[:, :, :3])


def depth_from_raw(
    data: bytes | np.ndarray,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: bool = False,
    units_per_m: float = MM_PER_M,
) -> np.ndarray:
    """A depth sensor_msgs/Image as float32 metres, NaN where invalid (0 or non-finite).

    16UC1/mono16 hold ``units_per_m`` units per metre (ROS: millimetres); 32FC1 holds metres.
    """
    if encoding not in DEPTH_ENCODINGS:
        raise CodecError(
            f"unsupported depth encoding {encoding!r} (supported: {', '.join(DEPTH_ENCODINGS)})"
        )
    pixels = raw_image_array(data, height, width, encoding, step, is_bigendian)
    if encoding == "32FC1":
        return _invalid_to_nan(pixels.astype(np.float32, copy=False))
    return _invalid_to_nan((pixels / units_per_m).astype(np.float32))


def _invalid_to_nan(depth: np.ndarray) -> np.ndarray:
    depth = np.array(depth, dtype=np.float32, copy=True)
    with np.errstate(invalid="ignore"):
        depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    return depth


def mask_from_raw(
    data: bytes | np.ndarray,
    height: int,
    width: int,
    encoding: str,
    step: int,
    is_bigendian: bool = False,
) -> np.ndarray:
    """An instance-mask image (16UC1, 0 = none, k = object index k-1) as int32 with -1 = none."""
    if encoding not in ("16UC1", "mono16", "8UC1", "mono8"):
        raise CodecError(f"unsupported instance-mask encoding {encoding!r} (expected 16UC1)")
    pixels = raw_image_array(data, height, width, encoding, step, is_bigendian)
    return pixels.astype(np.int32) - 1


def rgb_to_raw(rgb: np.ndarray) -> tuple[str, int, np.ndarray]:
    """``(encoding, step, flat uint8 data)`` of an rgb8 sensor_msgs/Image."""
    rgb = _check_rgb(rgb)
    return "rgb8", rgb.shape[1] * 3, np.ascontiguousarray(rgb).reshape(-1)


def depth_to_raw(depth: np.ndarray) -> tuple[str, int, np.ndarray]:
    """``(encoding, step, flat uint8 data)`` of a 32FC1 (metres) sensor_msgs/Image.

    The float32 values are written unchanged (NaN stays NaN).
    """
    depth = _check_depth(depth).astype("<f4", copy=False)
    return "32FC1", depth.shape[1] * 4, np.ascontiguousarray(depth).view(np.uint8).reshape(-1)


def mask_to_raw(mask: np.ndarray) -> tuple[str, int, np.ndarray]:
    """``(encoding, step, flat uint8 data)`` of a 16UC1 instance mask (object index + 1)."""
    mask = np.asarray(mask)
    if mask.ndim != 2 or not np.issubdtype(mask.dtype, np.integer):
        raise CodecError(
            f"an instance mask must be a 2-D integer array, got {mask.dtype} {mask.shape}"
        )
    if mask.size and (mask.min() < -1 or mask.max() > 65534):
        raise CodecError("instance-mask values must lie in [-1, 65534] to fit 16UC1")
    raw = (mask.astype(np.int64) + 1).astype("<u2")
    return "16UC1", mask.shape[1] * 2, np.ascontiguousarray(raw).view(np.uint8).reshape(-1)


def _check_rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise CodecError(f"an RGB image must be (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}")
    return rgb


def _check_depth(depth: np.ndarray) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise CodecError(f"a depth image must be (H, W) float, got {depth.dtype} {depth.shape}")
    return depth


# ---------------------------------------------------------------- CompressedImage (colour)


def compressed_codec(fmt: str) -> str:
    """``"jpeg"`` or ``"png"``: the codec a CompressedImage ``format`` string names.

    Accepts image_transport's ``"rgb8; jpeg compressed bgr8"`` as well as a bare
    ``"jpeg"``/``"jpg"``/``"png"``.
    """
    text = fmt.lower()
    if "compresseddepth" in text:
        raise CodecError(f"format {fmt!r} is compressedDepth, not a colour image")
    if "jpeg" in text or "jpg" in text:
        return "jpeg"
    if "png" in text:
        return "png"
    raise CodecError(f"unsupported CompressedImage format {fmt!r} (supported: jpeg, png)")


def rgb_from_compressed(
    data: bytes | np.ndarray, fmt: str, where: str = "a CompressedImage"
) -> np.ndarray:
    """A colour CompressedImage (JPEG or PNG) as ``(H, W, 3)`` RGB uint8.

    A payload that decodes with the decoder's complaints (a damaged JPEG) is used, and the
    complaint logged naming ``where``."""
    codec = compressed_codec(fmt)
    bgr, said = decode_image_bytes(bytes(data), cv2.IMREAD_COLOR)
    if bgr is None:
        raise CodecError(f"the {codec} payload ({len(data)} bytes) does not decode ({said})")
    if said:
        decoded_with_complaints(where, said)
    # image_transport compresses colour as bgr8; "compressed rgb8" means the channels
    # went into the codec in RGB order, so OpenCV's "BGR" output is already RGB.
    if fmt.lower().rstrip().endswith("compressed rgb8"):
        return np.ascontiguousarray(bgr)
    return np.ascontiguousarray(bgr[:, :, ::-1])


def rgb_to_compressed(rgb: np.ndarray, codec: str, jpeg_quality: int = 90) -> tuple[str, bytes]:
    """``(format, data)`` of an rgb8 CompressedImage in image_transport's convention."""
    rgb = _check_rgb(rgb)
    bgr = np.ascontiguousarray(rgb[:, :, ::-1])
    if codec == "png":
        ok, buf = cv2.imencode(".png", bgr)
    elif codec == "jpeg":
        if not 1 <= jpeg_quality <= 100:
            raise CodecError(f"jpeg quality {jpeg_quality} is outside 1..100")
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        raise CodecError(f"unsupported compression {codec!r} (supported: jpeg, png)")
    if not ok:
        raise CodecError(f"OpenCV could not encode a {rgb.shape} image as {codec}")
    return f"rgb8; {codec} compressed bgr8", buf.tobytes()


# ---------------------------------------------------------------- compressedDepth


def depth_from_compressed(
    data: bytes | np.ndarray, fmt: str, units_per_m: float = MM_PER_M
) -> np.ndarray:
    """A compressedDepth CompressedImage as float32 metres, NaN where invalid.

    ``fmt`` is ``"<encoding>; compressedDepth[ png]"``. The payload is the 12-byte header
    ``<iff`` (format, depthQuantA, depthQuantB) then a 16-bit PNG. For 16UC1 the PNG holds
    ``units_per_m`` units per metre (millimetres); for 32FC1 it holds quantised inverse
    depth ``v`` with ``depth = A / (v - B)`` and ``v = 0`` invalid.
    """
    encoding, _, transport = (part.strip() for part in fmt.partition(";"))
    if "compresseddepth" not in transport.lower():
        raise CodecError(f"format {fmt!r} is not compressedDepth")
    method = transport.lower().replace("compresseddepth", "").strip() or "png"
    if method != "png":
        raise CodecError(f"unsupported compressedDepth method {method!r} in {fmt!r} (only png)")
    if encoding not in DEPTH_ENCODINGS:
        raise CodecError(f"unsupported compressedDepth encoding {encoding!r} in {fmt!r}")
    raw = bytes(data)
    # Very old compressed_depth_image_transport wrote the PNG without the header.
    if raw[:8] == PNG_SIGNATURE:
        quant_a, quant_b, png = None, None, raw
    else:
        if len(raw) < _DEPTH_HEADER.size + len(PNG_SIGNATURE):
            raise CodecError(f"compressedDepth payload of {len(raw)} bytes is too short")
        _, quant_a, quant_b = _DEPTH_HEADER.unpack_from(raw)
        png = raw[_DEPTH_HEADER.size :]
        if png[:8] != PNG_SIGNATURE:
            raise CodecError("compressedDepth payload does not hold a PNG after its header")
    pixels, said = decode_image_bytes(png, cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise CodecError(f"compressedDepth PNG does not decode ({said})")
    if pixels.ndim != 2 or pixels.dtype != np.uint16:
        raise CodecError("compressedDepth PNG does not decode to a 16-bit single-channel image")
    if said:
        decoded_with_complaints("a compressedDepth PNG", said)
    if encoding != "32FC1":
        return _invalid_to_nan((pixels / units_per_m).astype(np.float32))
    if quant_a is None:
        raise CodecError("32FC1 compressedDepth needs the quantisation header")
    v = pixels.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (quant_a / (v - quant_b)).astype(np.float32)
    depth[pixels == 0] = np.nan
    return _invalid_to_nan(depth)


def depth_to_compressed(
    depth: np.ndarray,
    encoding: str = "16UC1",
    units_per_m: float = MM_PER_M,
    depth_quantization: float = DEFAULT_DEPTH_QUANTIZATION,
    depth_max_m: float = DEFAULT_DEPTH_MAX_M,
) -> tuple[str, bytes]:
    """``(format, data)`` of a compressedDepth CompressedImage (PNG).

    ``"16UC1"`` rounds depth to the nearest ``1 / units_per_m`` metre (1 mm); invalid
    depth (NaN, <= 0) and depth beyond 65535 units (65.535 m) become 0 (invalid).
    ``"32FC1"`` stores quantised inverse depth ``v = round(A / depth + B)`` with
    ``A = q (q + 1)``, ``B = 1 - A / depth_max_m`` (``q = depth_quantization``), as
    compressed_depth_image_transport does: ``depth = A / (v - B)`` with an error of at
    most ``depth^2 / (2 A)`` (0.2 mm at 2 m); depth at or beyond ``depth_max_m`` and
    closer than ``A / (65535 - B)`` becomes invalid.
    """
    depth = _check_depth(depth).astype(np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    if encoding in ("16UC1", "mono16"):
        units = np.zeros(depth.shape, dtype=np.float64)
        units[valid] = np.rint(depth[valid] * units_per_m)
        units[units > 65535] = 0
        pixels = units.astype(np.uint16)
        quant = (0.0, 0.0)
    elif encoding == "32FC1":
        quant_a = depth_quantization * (depth_quantization + 1.0)
        quant_b = 1.0 - quant_a / depth_max_m
        v = np.zeros(depth.shape, dtype=np.float64)
        valid &= depth < depth_max_m
        v[valid] = np.rint(quant_a / depth[valid] + quant_b)
        v[(v < 1) | (v > 65535)] = 0
        pixels = v.astype(np.uint16)
        quant = (quant_a, quant_b)
    else:
        raise CodecError(f"unsupported compressedDepth encoding {encoding!r} (16UC1 or 32FC1)")
    ok, buf = cv2.imencode(".png", pixels)
    if not ok:
        raise CodecError(f"OpenCV could not encode a {depth.shape} depth image as PNG")
    header = _DEPTH_HEADER.pack(0, *quant)
    return f"{encoding}; compressedDepth png", header + buf.tobytes()
