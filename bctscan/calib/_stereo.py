"""Chessboard stereo calibration from files: pair them, find the boards, solve.

The procedure (:func:`calibrate_stereo`):

1. Pair the left and right files by sorted (natural) name order; every image must have the
   same size.
2. Find the board in every image (:func:`bctscan.calib.find_board`: coarse search on a
   downscaled copy, ``cornerSubPix`` at full resolution), several images at once. A pair is
   used only when the whole board is found in both images; the others are listed, by file
   name and reason, in ``views_rejected``.
3. Solve (:func:`bctscan.calib._solve.solve_stereo`: the lens models, outlier views, the
   refusals and the rectification are described there).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, cast

import numpy as np

from bctscan._progress import Progress
from bctscan.calib._corners import BoardView, find_board
from bctscan.calib._format import StereoCalibration
from bctscan.calib._solve import (
    DEFAULT_ALPHA,
    DEFAULT_MAX_RMS_PX,
    DEFAULT_MIN_VIEWS,
    MODELS,
    _check_board,
    solve_stereo,
)
from bctscan.errors import CalibrationError, InputError
from bctscan.io import is_raw, read_image


def natural_key(path: str | Path) -> list[int | str]:
    """Sort key that orders ``left2.jpg`` before ``left10.jpg``.

    Parameters
    ----------
    path : str or Path
        A file name (only the last part is used).

    Returns
    -------
    list of int and str
        The name split into numbers and lower-case text.
    """
    name = Path(path).name
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def pair_paths(
    left_paths: Sequence[str | Path], right_paths: Sequence[str | Path]
) -> list[tuple[Path, Path]]:
    """Sort both lists by natural name order and pair them; counts must match.

    Parameters
    ----------
    left_paths, right_paths : sequence of str or Path
        The left and right cameras' image files.

    Returns
    -------
    list of (Path, Path)
        ``(left, right)`` pairs, in natural name order.

    Raises
    ------
    CalibrationError
        A list is empty or the counts differ.
    """
    left = sorted((Path(p) for p in left_paths), key=natural_key)
    right = sorted((Path(p) for p in right_paths), key=natural_key)
    if not left or not right:
        which = "left" if not left else "right"
        raise CalibrationError(f"no {which} calibration images given; shoot 12-20 board pairs")
    if len(left) != len(right):
        raise CalibrationError(
            f"{len(left)} left but {len(right)} right calibration images; every left image "
            f"needs the right image taken at the same moment (paired by sorted name)"
        )
    return list(zip(left, right))


def consistent_order(left: np.ndarray, right: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """Right-image corners re-ordered, if needed, to start at the same board corner as the left.

    OpenCV may return a board's corner grid starting from either end (a 180 degree turn of
    the grid). With a side-by-side rig both cameras see the board the same way up, so the
    first-to-last corner direction must agree between the two images.

    Parameters
    ----------
    left, right : (N, 1, 2) or (N, 2) float32 ndarray
        The corners found in the left and right image.
    cols, rows : int
        The board's inner corners per row and column.

    Returns
    -------
    ndarray
        ``right``, reversed when its grid runs the other way (a copy then).
    """
    dl = left[-1] - left[0]
    dr = right[-1] - right[0]
    if float(np.dot(dl, dr)) < 0:
        return right[::-1].copy()
    return right


def _detect(
    path: Path, cols: int, rows: int, window: int | None, refine: str = "linear"
) -> tuple[BoardView | None, tuple[int, int]]:
    img = read_image(path, grey=True)
    size = (img.shape[1], img.shape[0])
    return find_board(
        img, cols, rows, subpix_window=window, refine=refine, encoded=not is_raw(path)
    ), size


def detect_in_pairs(
    pairs: list[tuple[Path, Path]],
    detect: Callable[[Path], tuple[Any, tuple[int, int]]],
    *,
    image_size: tuple[int, int] | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> tuple[list[Any], tuple[int, int]]:
    """Run a board detector on every image of ``pairs`` in threads; check their sizes agree.

    Parameters
    ----------
    pairs : list of (Path, Path)
        The left and right image of each pair.
    detect : callable ``detect(path) -> (found, (width, height))``
        The board detector for one image.
    image_size : (int, int), optional
        Width, height every image must have, px.
    workers : int, optional
        Images searched at once (default: CPU count, at most 8).
    progress : callable(stage: str, fraction: float), optional
        Called with ``"corners"`` and the share of images searched.

    Returns
    -------
    results : list
        ``detect``'s results, left and right of each pair in turn.
    size : (int, int)
        The images' (width, height).

    Raises
    ------
    CalibrationError
        Images of different sizes (or not of ``image_size``).
    """
    flat = [p for pair in pairs for p in pair]
    n = len(flat)
    workers = workers or min(8, os.cpu_count() or 1)
    results: list[Any] = [None] * n
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        futures = [pool.submit(detect, p) for p in flat]
        for i, fut in enumerate(futures):
            results[i] = fut.result()
            if progress:
                progress("corners", (i + 1) / n)
    expected = tuple(image_size) if image_size is not None else tuple(results[0][1])
    for path, (_, size) in zip(flat, results):
        if tuple(size) != expected:
            first = "the given image size" if image_size is not None else flat[0].name
            raise CalibrationError(
                f"calibration images differ in size: {path.name} is {size[0]}x{size[1]} but "
                f"{first} is {expected[0]}x{expected[1]}; shoot all pairs with both cameras at "
                f"the same resolution setting"
            )
    return results, cast(tuple[int, int], expected)


def calibrate_stereo(
    left_paths: Sequence[str | Path],
    right_paths: Sequence[str | Path],
    cols: int,
    rows: int,
    square_mm: float,
    progress: Progress | None = None,
    *,
    image_size: tuple[int, int] | None = None,
    model: str = "standard",
    max_rms_px: float = DEFAULT_MAX_RMS_PX,
    min_views: int = DEFAULT_MIN_VIEWS,
    alpha: float = DEFAULT_ALPHA,
    workers: int | None = None,
    subpix_window: int | None = None,
    corner_refine: str = "linear",
) -> StereoCalibration:
    """Calibrate a stereo pair of cameras from chessboard photographs.

    Parameters
    ----------
    left_paths, right_paths : sequence of path
        JPEG/PNG/TIFF images, 8 or 16 bit, colour or grey. Sorted by natural name order and
        paired by position (``left01`` with ``right01``); the counts must match.
    cols, rows : int
        Inner corners per board row and column (OpenCV's pattern size: 9, 6 for the classic
        board of 10x7 squares).
    square_mm : float
        Side of one square, mm; sets the unit of T (and so of every reconstruction).
    progress : callable(stage: str, fraction: float), optional
        Called with ``"corners"`` as images are searched, then ``"calibrate"``.
    image_size : (int, int), optional
        Width, height every image must have (e.g. the rig profile's), px.
    model : {"standard", "opencv-sample"}
        Lens model (module docstring).
    max_rms_px : float
        Refuse a calibration whose stereo RMS is above this, px.
    min_views : int
        Refuse with fewer usable pairs than this.
    alpha : float
        ``cv2.stereoRectify`` free-scaling parameter for the saved rectification.
    workers : int, optional
        Images searched at once (default: CPU count, at most 8).
    subpix_window : int, optional
        Fixed ``cornerSubPix`` half-window (OpenCV's sample: 11); default adaptive (see
        :func:`bctscan.calib.find_board`).
    corner_refine : {"linear", "raw"}
        ``find_board``'s ``refine``: ``"raw"`` refines on the pixels as they are, as OpenCV's
        sample does (to reproduce it); the default refines in linear light on a smoothed copy.

    Returns
    -------
    StereoCalibration
        ``views_used`` / ``views_rejected`` name the left file of each pair.

    Raises
    ------
    CalibrationError
        Mismatched counts or sizes, too few usable pairs, or an RMS above ``max_rms_px``;
        the message says what to re-shoot.
    InputError
        A file is missing or not a readable image, or the board description is invalid.
    """
    cols, rows, square_mm = _check_board(cols, rows, square_mm)
    if model not in MODELS:
        raise InputError(f"unknown calibration model {model!r}; use one of {', '.join(MODELS)}")
    pairs = pair_paths(left_paths, right_paths)
    results, expected = detect_in_pairs(
        pairs,
        lambda p: _detect(p, cols, rows, subpix_window, corner_refine),
        image_size=image_size,
        workers=workers,
        progress=progress,
    )
    views, rejected = [], []
    for k, (lp, rp) in enumerate(pairs):
        bl, br = results[2 * k][0], results[2 * k + 1][0]
        if bl is None or br is None:
            where = (
                "both images"
                if bl is None and br is None
                else ("the left image" if bl is None else f"the right image ({rp.name})")
            )
            rejected.append(f"{lp.name}: board not found in {where}")
            continue
        views.append((lp.name, bl.corners, consistent_order(bl.corners, br.corners, cols, rows)))
    if not views:
        raise CalibrationError(
            f"the {cols}x{rows} board was not found in any of the {len(pairs)} pairs; check "
            f"--board counts INNER corners (a board of 10x7 squares is 9x6) and that the whole "
            f"board is inside both images, in focus and evenly lit"
        )
    return solve_stereo(
        views,
        cols,
        rows,
        square_mm,
        expected,
        rejected=rejected,
        model=model,
        max_rms_px=max_rms_px,
        min_views=min_views,
        alpha=alpha,
        progress=progress,
    )
