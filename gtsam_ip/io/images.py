"""Image files shared by the folder formats (TUM, Open3D/Redwood): colour, depth, masks.

Decoding goes through OpenCV (imported on first use); every failure names the file.
Depth images hold raw integer units (``depth_scale`` per metre, 0 = invalid); in memory
depth is float32 metres with NaN for invalid.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gtsam_ip.errors import FormatError, InputError
from gtsam_ip.types import Intrinsics


def _imread(path: Path) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise InputError(path, "no such image file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise FormatError(path, "cannot decode the image (corrupt or not an image)")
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
