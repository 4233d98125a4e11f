"""Reading and writing images and meshes with messages that name the file."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from bctscan.errors import InputError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


def read_image(path: str | Path, *, grey: bool = True) -> np.ndarray:
    """Read a JPEG, PNG or TIFF, 8 or 16 bit, colour or grey.

    Parameters
    ----------
    path : path
    grey : bool
        Convert colour to grey (luma) if True.

    Returns
    -------
    (H, W) or (H, W, 3) ndarray, uint8 or uint16
        Grey, or BGR colour, at the file's own bit depth.

    Raises
    ------
    InputError
        If the file is missing, truncated or not an image.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"image {path} does not exist")
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(f"image {path} has suffix {path.suffix!r}; use JPEG, PNG or TIFF")
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"cannot read image {path}: {exc.strerror or exc}") from None
    if data.size == 0:
        raise InputError(f"image {path} is empty (0 bytes); re-export or re-capture it")
    if path.suffix.lower() in (".jpg", ".jpeg"):
        # some cameras pad the file with zero bytes after the end-of-image marker
        end = len(data)
        while end > 0 and data[end - 1] == 0:
            end -= 1
        if end < 4 or not (data[end - 2] == 0xFF and data[end - 1] == 0xD9):
            raise InputError(
                f"image {path} is truncated (JPEG end marker missing); copy it again from the camera card"
            )
    flags = cv2.IMREAD_ANYDEPTH | (cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    img = cv2.imdecode(data, flags)
    if img is None:
        raise InputError(f"image {path} cannot be decoded; it is damaged or not an image")
    if img.dtype not in (np.uint8, np.uint16):
        img = cv2.normalize(img, None, 0, 65535, cv2.NORM_MINMAX).astype(np.uint16)
    return img


def to_float01(img: np.ndarray) -> np.ndarray:
    """Scale a uint8/uint16 (or float) image to float32 in [0, 1]."""
    if img.dtype == np.uint8:
        return img.astype(np.float32) / 255.0
    if img.dtype == np.uint16:
        return img.astype(np.float32) / 65535.0
    return img.astype(np.float32)


def _umask() -> int:
    """The process umask, read without changing it (Linux), else the common 022."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file and rename: never half a file.

    The file gets the permissions a plain ``open(path, "w")`` would give it (``0o666`` less
    the umask), not the owner-only ``0o600`` of the temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def encode_image(img: np.ndarray, suffix: str, *, jpeg_quality: int = 95) -> bytes:
    """Encode an array to image file bytes (``.jpg``, ``.png``, ``.tif``)."""
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if suffix.lower() in (".jpg", ".jpeg") else []
    try:
        ok, buf = cv2.imencode(suffix, img, params)
    except cv2.error:
        ok = False
    if not ok:
        raise InputError(f"cannot encode image as {suffix}")
    return buf.tobytes()


def write_image(path: str | Path, img: np.ndarray, *, jpeg_quality: int = 95) -> None:
    """Write an image atomically; format from the suffix."""
    path = Path(path)
    atomic_write_bytes(path, encode_image(img, path.suffix, jpeg_quality=jpeg_quality))
