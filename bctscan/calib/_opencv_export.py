"""A calibration as OpenCV ``cv2.FileStorage`` YAML, for programs built on OpenCV.

The file holds the names OpenCV's own stereo sample writes (``intrinsics.yml`` and
``extrinsics.yml`` together): ``K1 D1 K2 D2`` (camera matrices, px; distortion as a row),
``R T`` (left to right, ``x_right = R @ x_left + T``, mm), ``R1 R2 P1 P2 Q`` (the
rectification saved in the calibration, ``cv2.stereoRectify`` with its ``rectify_alpha``) and
``image_width`` / ``image_height`` (px), plus ``rms_px`` and the calibration's ``id``.
Read it with ``fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ); fs.getNode("K1").mat()``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from bctscan.calib._format import StereoCalibration
from bctscan.errors import InputError

#: Matrices written, in order.
MATRICES = ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q")

_SUFFIXES = (".yml", ".yaml")


def write_opencv_yaml(cal: StereoCalibration, path: str | Path) -> None:
    """Write ``cal`` as ``cv2.FileStorage`` YAML, atomically.

    Parameters
    ----------
    cal : StereoCalibration
    path : path
        ``*.yml`` or ``*.yaml``.

    Raises
    ------
    InputError
        Another suffix, or the folder cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() not in _SUFFIXES:
        raise InputError(f"{path}: the OpenCV file is YAML; name it *.yml or *.yaml")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        fs = cv2.FileStorage(tmp, cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(cal.image_size[0]))
        fs.write("image_height", int(cal.image_size[1]))
        for name in MATRICES:
            a = np.asarray(getattr(cal, name), dtype=np.float64)
            if name in ("D1", "D2"):
                a = a.reshape(1, -1)
            elif name == "T":
                a = a.reshape(3, 1)
            fs.write(name, a)
        fs.write("rms_px", float(cal.rms_px))
        fs.write("calibration_id", cal.id)
        fs.release()
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_opencv_yaml(path: str | Path) -> dict[str, Any]:
    """Read a file written by :func:`write_opencv_yaml` back with ``cv2.FileStorage``.

    Parameters
    ----------
    path : str or Path
        The YAML file.

    Returns
    -------
    dict
        ``{"image_size": (w, h), "K1": (3, 3), "D1": (n,), ..., "T": (3,), "Q": (4, 4)}``
        float64 arrays, and ``"rms_px"``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"OpenCV calibration {path} does not exist")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened() or fs.getNode("K1").empty():
            raise InputError(f"{path} is not an OpenCV stereo calibration (no K1)")
        out = {
            "image_size": (
                int(fs.getNode("image_width").real()),
                int(fs.getNode("image_height").real()),
            ),
            "rms_px": float(fs.getNode("rms_px").real()),
        }
        for name in MATRICES:
            a = fs.getNode(name).mat()
            if a is None:
                raise InputError(f"{path}: {name} is missing")
            a = np.asarray(a, np.float64)
            out[name] = a.ravel() if name in ("D1", "D2", "T") else a
        return out
    finally:
        fs.release()
