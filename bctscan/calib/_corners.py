"""Chessboard corner detection: coarse on a downscaled copy, sub-pixel at full resolution.

A 3008x2000 DSLR frame is slow to search for a chessboard (OpenCV's quad search grows with
the pixel count and with the number of dark blobs), while the corner *positions* only need
the full-resolution pixels in a small window around each corner. So the board is searched on
a copy whose long side is at most :data:`DETECT_LONG_SIDE_PX` and every corner is then refined
with ``cv2.cornerSubPix`` on the full-resolution image.

``cv2.findChessboardCorners`` (adaptive threshold + normalisation) is used rather than
``cv2.findChessboardCornersSB``: on OpenCV's classic 640x480 stereo pairs the former takes
4-25 ms per image and finds all 26 boards, the latter 160-580 ms and misses one (right09);
after ``cornerSubPix`` both give the same corners to a fraction of a pixel.

``cornerSubPix`` runs on a linear-light (:data:`SUBPIX_LINEARIZE_GAMMA`), Gaussian-smoothed
(:data:`SUBPIX_PRESMOOTH_SIGMA`) copy, not on the raw pixels. On the raw gamma-encoded pixels
its estimate is *pixel-locked*: pulled towards the pixel grid by an amount that depends on
where the true corner falls inside its pixel. On the virtual rig's chessboards at 1504x1000
the error against the true projections was 0.040 px RMS, correlated 0.68 with
``sin(2 pi frac(x))``, 90% of it identical in two renders with different sensor noise; a
noise-free render still had 0.038 px, one without the tone curve 0.013 px. A deterministic
error does not average out over 15 views: it moved the half-scale focal length by +0.022%
and the principal point by ~1 px (reconstruction 0.45 mm mean error; 0.07 mm with the true
calibration). The pixels integrate (and the lens blurs) light linearly, so the edge profile
is smooth and symmetric in linear light and gamma-encoding gives it a kink; smoothing is
point-symmetric, so it cannot move an X-corner, and it damps what sampling leaves. Together:
0.040 -> 0.019 px RMS, f +0.022% -> +0.011%, reconstruction 0.45 -> 0.19 mm (see
``tests/calib/test_corner_accuracy.py``). On OpenCV's 640x480 webcam pairs (tone curve
unknown, no ground truth) the stereo RMS goes from 0.194 to 0.226 px; ``refine="raw"`` keeps
the old behaviour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np

from bctscan.errors import InputError
from bctscan.io import full_scale

#: The board is searched on a copy downscaled so that its long side is at most this, px.
DETECT_LONG_SIDE_PX = 1200

#: Largest cornerSubPix half-window, full-resolution px (OpenCV's stereo sample uses 11).
MAX_SUBPIX_HALF_WINDOW = 11

#: Adaptive cornerSubPix half-window as a fraction of the smallest corner spacing.
SUBPIX_WINDOW_FRACTION = 0.35

#: Gaussian sigma of the copy cornerSubPix refines on, px (against pixel locking; module
#: docstring). Never more than a fifth of the half-window, so small boards keep their corners.
SUBPIX_PRESMOOTH_SIGMA = 2.0

#: Corners are refined in linear light, ``(v / full_scale) ** gamma`` of the full-precision grey
#: image (module docstring; :func:`refine_image`): camera JPEGs, PNGs and 16-bit TIFFs from a
#: raw converter are display-encoded (sRGB is close to 2.2). RAW files are read linear and not
#: raised again (``find_board(encoded=False)``); 0 turns it off for every image.
SUBPIX_LINEARIZE_GAMMA = 2.2

_LINEARIZE_LUT = (255.0 * (np.arange(256) / 255.0) ** SUBPIX_LINEARIZE_GAMMA).astype(np.float32)

#: ``find_board(refine=...)``: see there.
REFINE_MODES = ("linear", "raw")

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 0.001)
_FIND_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE


@dataclass(frozen=True)
class BoardView:
    """The chessboard as found in one image.

    Attributes
    ----------
    corners : (N, 2) float32
        Inner corners, full-resolution pixel coordinates (x = column, y = row), in OpenCV's
        order: ``cols`` corners along the first board row, then the next row, ...
    image_size : (int, int)
        Width, height of the image, px.
    """

    corners: np.ndarray
    image_size: tuple[int, int]


def to_grey8(img: np.ndarray) -> np.ndarray:
    """Grey uint8 copy of a grey/colour, 8/16-bit image for the (coarse) corner search.

    16-bit images are stretched so that their 0.1th..99.9th percentiles map to 0..255, so a
    12-bit raw stored in 16 bits is not left nearly black and a dim, low-contrast board keeps
    all 256 levels. Sub-pixel refinement does not use this copy (see :func:`refine_image`).

    Parameters
    ----------
    img : (H, W) or (H, W, 3) ndarray
        uint8, uint16 or float image (colour is BGR).

    Returns
    -------
    (H, W) uint8 ndarray
        The grey copy (the image itself when it is grey uint8 already).
    """
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.dtype == np.uint8:
        return img
    a = img.astype(np.float32)
    lo, hi = (float(v) for v in np.percentile(a[::4, ::4], [0.1, 99.9]))
    if hi <= lo:
        lo, hi = 0.0, max(hi, 1.0)
    return np.clip((a - lo) * (255.0 / (hi - lo)), 0, 255).astype(np.uint8)


def refine_image(img: np.ndarray, *, encoded: bool = True) -> np.ndarray:
    """The linear-light copy ``cornerSubPix`` refines on, (H, W) float32 in 0..255.

    Parameters
    ----------
    img : (H, W) or (H, W, 3) uint8/uint16/float ndarray
        As read; 16-bit data keep their precision (divided by :func:`bctscan.io.full_scale`,
        so 12-bit data in 16 bits are recognised), they are not cut to 8 bits first.
    encoded : bool
        The values are display-encoded (JPEG, PNG, TIFF from a raw converter) and are raised
        to :data:`SUBPIX_LINEARIZE_GAMMA`; False for linear data (a RAW file).

    Returns
    -------
    (H, W) float32 ndarray
        Values in 0..255 (linear light).
    """
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    gamma = SUBPIX_LINEARIZE_GAMMA if encoded else 0.0
    if img.dtype == np.uint8:
        return cast(np.ndarray, _LINEARIZE_LUT[img]) if gamma else img.astype(np.float32)
    f = np.clip(img.astype(np.float32) / np.float32(full_scale(img)), 0.0, 1.0)
    return cast(np.ndarray, (255.0 * (f ** np.float32(gamma) if gamma else f)).astype(np.float32))


def board_object_points(cols: int, rows: int, square_mm: float) -> np.ndarray:
    """Board corner coordinates, (cols*rows, 3) float32 mm, z = 0, OpenCV's corner order.

    Parameters
    ----------
    cols, rows : int
        Inner corners per row and column.
    square_mm : float
        A square's side, mm.

    Returns
    -------
    (cols * rows, 3) float32 ndarray
        The corners on the board's plane (z = 0), mm.
    """
    obj = np.zeros((rows * cols, 3), np.float32)
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * float(square_mm)
    return obj


def _min_spacing(corners: np.ndarray, cols: int, rows: int) -> float:
    g = corners.reshape(rows, cols, 2)
    d = []
    if cols > 1:
        d.append(np.linalg.norm(np.diff(g, axis=1), axis=2).min())
    if rows > 1:
        d.append(np.linalg.norm(np.diff(g, axis=0), axis=2).min())
    return float(min(d)) if d else 0.0


def find_board(
    img: np.ndarray,
    cols: int,
    rows: int,
    *,
    subpix_window: int | None = None,
    refine: str = "linear",
    encoded: bool = True,
) -> BoardView | None:
    """Find the chessboard's inner corners to sub-pixel precision, or None.

    Parameters
    ----------
    img : (H, W) or (H, W, 3) uint8/uint16 ndarray
        As read by :func:`bctscan.io.read_image`.
    cols, rows : int
        Inner corners per board row / column (OpenCV's pattern size).
    subpix_window : int, optional
        ``cornerSubPix`` half-window, full-resolution px. Default: adaptive, about a third
        of the smallest corner spacing (at most :data:`MAX_SUBPIX_HALF_WINDOW`). A window
        reaching the neighbouring corners or the board's border lets corners drift: OpenCV's
        stereo sample's fixed 11 (a 23x23 window) moves some corners of its own 640x480
        pairs by 4-7 px and raises the stereo RMS there from 0.19 to 0.44 px.
    refine : {"linear", "raw"}
        ``"linear"`` (default): ``cornerSubPix`` on a linear-light, smoothed copy of the
        full-precision image (:func:`refine_image`); ``"raw"``: on the pixels as they are.
    encoded : bool
        The image is display-encoded (JPEG/PNG/TIFF); False for linear data (a RAW file),
        which is then not linearised again.

    Returns
    -------
    BoardView or None
        None when the whole board is not visible (a partial board is useless for calibration).
    """
    if cols < 2 or rows < 2:
        raise InputError(f"a chessboard needs at least 2x2 inner corners, not {cols}x{rows}")
    if refine not in REFINE_MODES:
        raise InputError(
            f"unknown corner refinement {refine!r}; use one of {', '.join(REFINE_MODES)}"
        )
    grey = to_grey8(img)
    h, w = grey.shape
    scale = max(h, w) / DETECT_LONG_SIDE_PX
    if scale > 1.0:
        small = cv2.resize(grey, (round(w / scale), round(h / scale)), interpolation=cv2.INTER_AREA)
        sx, sy = w / small.shape[1], h / small.shape[0]
        found, c = cv2.findChessboardCorners(
            small, (cols, rows), flags=_FIND_FLAGS | cv2.CALIB_CB_FAST_CHECK
        )
        if found:
            # pixel centres: small (i + 0.5) * s == full (j + 0.5)
            c = ((c.reshape(-1, 2) + 0.5) * np.array([sx, sy], np.float32) - 0.5).astype(np.float32)
        coarse_px = max(sx, sy)
    else:
        # small images: full resolution, then 2x (as OpenCV's stereo sample does)
        found = False
        for up in (1, 2):
            timg = (
                grey
                if up == 1
                else cv2.resize(grey, (w * 2, h * 2), interpolation=cv2.INTER_LINEAR)
            )
            flags = _FIND_FLAGS | (cv2.CALIB_CB_FAST_CHECK if up == 2 else 0)
            found, c = cv2.findChessboardCorners(timg, (cols, rows), flags=flags)
            if found:
                c = (c.reshape(-1, 2) / up).astype(np.float32)
                coarse_px = 1.0
                break
    if not found:
        return None
    c = c.reshape(-1, 2)
    spacing = _min_spacing(c, cols, rows)
    # The window must reach the true corner from the coarse estimate and stay clear of the
    # neighbouring corners and the board's border; OpenCV's sample uses 11 whatever the spacing.
    if subpix_window is None:
        half = int(np.clip(round(spacing * SUBPIX_WINDOW_FRACTION), 3, MAX_SUBPIX_HALF_WINDOW))
        half = max(half, min(MAX_SUBPIX_HALF_WINDOW, int(np.ceil(2 * coarse_px)) + 2))
    else:
        half = int(subpix_window)
    if refine == "raw":
        smooth = (
            grey if img.dtype == np.uint8 and img.ndim == 2 else refine_image(img, encoded=False)
        )
    else:
        lin = refine_image(img, encoded=encoded)
        sigma = min(SUBPIX_PRESMOOTH_SIGMA, half / 5.0)
        smooth = cv2.GaussianBlur(lin, (0, 0), sigma) if sigma > 0 else lin
    refined = cv2.cornerSubPix(
        smooth, c.reshape(-1, 1, 2).copy(), (half, half), (-1, -1), _SUBPIX_CRITERIA
    )
    refined = refined.reshape(-1, 2)
    if not np.all(np.isfinite(refined)) or np.any(
        (refined < -0.5) | (refined > np.array([w - 0.5, h - 0.5]))
    ):
        return None
    return BoardView(refined.astype(np.float32), (w, h))
