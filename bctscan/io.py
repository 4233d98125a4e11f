"""Reading and writing images and meshes with messages that name the file.

Images are read as the sensor's pixel grid, the grid a calibration was estimated on: an EXIF
orientation tag (a camera held upright, or set to auto-rotate) is *not* applied, only logged
as a warning, since rotating one image of a calibrated pair would break the calibration.
RAW files (:data:`RAW_SUFFIXES`) are demosaicked in linear light with ``rawpy`` (the
``bctscan[raw]`` extra), without white-balance scaling beyond the camera's, auto-brightness or
rotation. 16-bit files holding 12-bit data (all values below 4096) are recognised by
:func:`full_scale`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from pathlib import Path

import cv2
import numpy as np

from bctscan.errors import InputError

log = logging.getLogger(__name__)

#: Camera RAW formats read with ``rawpy`` when the ``bctscan[raw]`` extra is installed.
RAW_SUFFIXES = (".cr2", ".nef", ".arw", ".dng")

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff") + RAW_SUFFIXES

#: EXIF orientation values that turn or mirror the picture, in words.
_ORIENTATION_WORDS = {
    2: "mirrored",
    3: "rotated 180 degrees",
    4: "flipped upside down",
    5: "mirrored and rotated 90 degrees",
    6: "rotated 90 degrees clockwise",
    7: "mirrored and rotated 270 degrees",
    8: "rotated 90 degrees counter-clockwise",
}


def full_scale(a: np.ndarray) -> float:
    """The value a saturated pixel reaches: 255 (8 bit), 4095 (12-bit data in 16), 65535, 1.0.

    Parameters
    ----------
    a : ndarray, uint8 / uint16 / float
        An image as read. A uint16 image whose values are all below 4096 is taken to hold
        12-bit sensor data (a 12-bit camera's TIFF/PNG), not a nearly black 16-bit picture.

    Returns
    -------
    float
    """
    if a.dtype == np.uint8:
        return 255.0
    if a.dtype == np.uint16:
        return 4095.0 if a.size and int(a.max()) <= 4095 else 65535.0
    return 1.0


def is_raw(path: str | Path) -> bool:
    """Whether a file name is a camera RAW file's (:data:`RAW_SUFFIXES`).

    :func:`read_image` returns those in linear light rather than display-encoded.

    Parameters
    ----------
    path : str or Path
        The file name (only its suffix is looked at).

    Returns
    -------
    bool
        True for CR2, NEF, ARW, DNG and the other RAW suffixes.
    """
    return Path(path).suffix.lower() in RAW_SUFFIXES


def exif_orientation(path: str | Path) -> int:
    """The EXIF orientation tag of a JPEG/TIFF/PNG.

    Parameters
    ----------
    path : str or Path
        The image file.

    Returns
    -------
    int
        1-8; 1 when there is none, the header cannot be read or Pillow is missing.
    """
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        return 1
    try:
        with Image.open(path) as im:
            value = im.getexif().get(0x0112, 1)
        return int(value) if int(value) in range(1, 9) else 1
    except Exception:  # noqa: BLE001 - an unreadable header only means no warning
        return 1


def _read_raw(path: Path, grey: bool) -> np.ndarray:
    try:
        import rawpy
    except ImportError:
        raise InputError(
            f"RAW file {path.name}: install bctscan[raw] or set the cameras to JPEG"
        ) from None
    try:
        with rawpy.imread(str(path)) as raw:
            rgb = raw.postprocess(
                gamma=(1, 1),
                no_auto_bright=True,
                output_bps=16,
                use_camera_wb=True,
                user_flip=0,
                output_color=rawpy.ColorSpace.sRGB,
            )
    except Exception as exc:  # noqa: BLE001 - LibRaw's errors are many
        raise InputError(
            f"RAW file {path} cannot be decoded ({type(exc).__name__}); copy it again from the "
            "camera card"
        ) from None
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if grey else bgr


def read_image(path: str | Path, *, grey: bool = True) -> np.ndarray:
    """Read a JPEG, PNG, TIFF (8 or 16 bit) or camera RAW file, colour or grey.

    The pixels are returned as stored: an EXIF orientation is not applied (a warning is
    logged when the file says it is turned). RAW files come back in linear light, 16 bit.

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
        If the file is missing, truncated or not an image; a RAW file without ``rawpy``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"image {path} does not exist")
    if path.suffix.lower() not in IMAGE_SUFFIXES:
        raise InputError(
            f"image {path} has suffix {path.suffix!r}; use JPEG, PNG, TIFF or camera RAW"
        )
    if is_raw(path):
        return _read_raw(path, grey)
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
                f"image {path} is truncated (JPEG end marker missing); copy it again from the "
                "camera card"
            )
    flags = (
        cv2.IMREAD_ANYDEPTH
        | cv2.IMREAD_IGNORE_ORIENTATION
        | (cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    )
    img = cv2.imdecode(data, flags)
    if img is None:
        raise InputError(f"image {path} cannot be decoded; it is damaged or not an image")
    orientation = exif_orientation(path)
    if orientation != 1:
        log.warning(
            "image %s says it is %s (EXIF orientation %d); it is read as stored, the pixel grid "
            "the calibration saw: turn off the camera's auto-rotation",
            path,
            _ORIENTATION_WORDS[orientation],
            orientation,
        )
    if img.dtype not in (np.uint8, np.uint16):
        img = cv2.normalize(img, None, 0, 65535, cv2.NORM_MINMAX).astype(np.uint16)
    return img


def to_float01(img: np.ndarray) -> np.ndarray:
    """Scale a uint8/uint16 (or float) image to float32 in [0, 1] of its :func:`full_scale`.

    12-bit data in a 16-bit file reach 1.0 at 4095.

    Parameters
    ----------
    img : ndarray
        uint8, uint16 or float image.

    Returns
    -------
    float32 ndarray
        The image divided by its full scale (float images are only converted).
    """
    if img.dtype in (np.uint8, np.uint16):
        return img.astype(np.float32) / np.float32(full_scale(img))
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

    Parameters
    ----------
    path : str or Path
        The file to write; its folder is created if missing.
    data : bytes
        The whole content.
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
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def encode_image(img: np.ndarray, suffix: str, *, jpeg_quality: int = 95) -> bytes:
    """Encode an array to image file bytes.

    Parameters
    ----------
    img : ndarray
        Grey (H, W) or BGR (H, W, 3), uint8 or uint16 (PNG, TIFF).
    suffix : str
        ``".jpg"``, ``".png"`` or ``".tif"``: the format.
    jpeg_quality : int
        JPEG quality, 0-100.

    Returns
    -------
    bytes
        The encoded file.

    Raises
    ------
    InputError
        OpenCV cannot encode the array in that format.
    """
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if suffix.lower() in (".jpg", ".jpeg") else []
    try:
        ok, buf = cv2.imencode(suffix, img, params)
    except cv2.error:
        ok = False
    if not ok:
        raise InputError(f"cannot encode image as {suffix}")
    return buf.tobytes()


def write_image(path: str | Path, img: np.ndarray, *, jpeg_quality: int = 95) -> None:
    """Write an image atomically; the format follows the suffix.

    Parameters
    ----------
    path : str or Path
        The file to write (``.jpg``, ``.png``, ``.tif``).
    img : ndarray
        As for :func:`encode_image`.
    jpeg_quality : int
        JPEG quality, 0-100.
    """
    path = Path(path)
    atomic_write_bytes(path, encode_image(img, path.suffix, jpeg_quality=jpeg_quality))
