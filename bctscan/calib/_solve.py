"""Stereo calibration from corners already found: fit, outliers, refusals, rectification.

:func:`solve_stereo` is the solver behind :func:`bctscan.calib.calibrate_stereo` (chessboard
files), :func:`bctscan.calib.calibrate_charuco` (partial ChArUco views) and the wizard's
:class:`bctscan.calib.CalibrationSession`:

1. Calibrate (see ``model`` below), then drop *outlier views* — pairs whose per-view RMS is
   more than :data:`OUTLIER_FACTOR` times the median (and above :data:`OUTLIER_FLOOR_PX`),
   typically a board that moved between the two exposures, motion blur, or a mis-ordered
   corner grid — and calibrate again on the rest.
2. Refuse (:class:`~bctscan.errors.CalibrationError`, with what to re-shoot) when fewer than
   ``min_views`` pairs are usable, the stereo RMS is above ``max_rms_px``, or the views do not
   determine the focal lengths, principal points or baseline (their standard deviations from
   the fit's Jacobian, saved as ``uncertainty``, above the limits of
   :mod:`bctscan.calib._uncertainty`), whatever ``min_views`` allows.
3. ``cv2.stereoRectify`` *without* ``CALIB_ZERO_DISPARITY``: the cameras converge (toe-in),
   so forcing one principal point on both rectified images would push the two views apart
   and keep only ~28% of the source pixels at alpha 0 (measured on the paper's rig); with
   each its own ``cx`` (``P2[0, 2] != P1[0, 2]``; ``Q`` and ``cv2.triangulatePoints`` with
   P1/P2 account for it, a hand-made ``d -> Z`` must use ``x_l - x_r - (cx1 - cx2)``) about
   89% are kept at alpha 0 and all at alpha 1. ``alpha`` defaults to :data:`DEFAULT_ALPHA`
   (see there for the choice); ``quality`` reports ``source_kept_fraction`` (share of each
   camera's pixels inside its rectified image) and ``rectified_valid_roi``.

Lens models (``model``):

``"standard"`` (default)
    Each camera calibrated on its own (Zhang, ``cv2.calibrateCamera``) with the 5-term
    Brown–Conrady model (k1 k2 p1 p2 k3, free principal point, free aspect), then all
    intrinsics and the extrinsics refined together by ``cv2.stereoCalibrate``
    (``CALIB_USE_INTRINSIC_GUESS``). This is the model the virtual rig renders with and what a
    DSLR with a prime lens needs (decentred elements make p1 p2 non-zero).
``"opencv-sample"``
    Exactly the model of OpenCV's ``samples/cpp/stereo_calib.cpp``: ``initCameraMatrix2D``
    then one ``stereoCalibrate`` with ``CALIB_FIX_ASPECT_RATIO | CALIB_ZERO_TANGENT_DIST |
    CALIB_USE_INTRINSIC_GUESS | CALIB_SAME_FOCAL_LENGTH | CALIB_RATIONAL_MODEL | CALIB_FIX_K3 |
    CALIB_FIX_K4 | CALIB_FIX_K5`` (8 distortion terms, of which k1 k2 k6 are free). It forces
    both cameras to one focal length and no tangential distortion, so on real pairs its RMS
    is higher (0.605 px vs 0.456 px on OpenCV's own 13 classic pairs, 0.442 with
    ``corner_refine="raw"``; also on held-out views,
    see ``tests/calib/test_real_images.py``). Offered to compare with that sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from bctscan._cvcompat import undistort_points
from bctscan._progress import Progress
from bctscan.calib._corners import board_object_points
from bctscan.calib._format import StereoCalibration
from bctscan.calib._uncertainty import json_safe, stereo_uncertainty, undetermined
from bctscan.errors import CalibrationError, InputError

#: A stereo RMS above this is refused, px. Good DSLR chessboard calibrations are 0.1-0.5 px;
#: OpenCV's sample gets 0.6 px from its 640x480 webcam pairs.
DEFAULT_MAX_RMS_PX = 1.0

#: Fewer usable pairs than this are refused (12-20 are recommended).
DEFAULT_MIN_VIEWS = 6

#: A view whose per-view RMS exceeds OUTLIER_FACTOR x the median (and OUTLIER_FLOOR_PX) is dropped.
OUTLIER_FACTOR = 3.0
OUTLIER_FLOOR_PX = 0.25

#: Rectification alpha (0: only valid pixels, 1: all source pixels). 0, because on the virtual
#: rig's default scene (3008x2000, 400 mm baseline, converging at 1.3 m) it keeps 100% of the
#: torso pixels both cameras see, in both rectified images, with no undefined (black) border a
#: stripe detector could mistake for a stripe, at a rectified focal length of 4566 px (the
#: cameras' own: 4442 px; alpha 1 would shrink it to 4105 px, 8% coarser, for image corners
#: the torso does not reach). It drops ~10% of each source frame's corners. Pass alpha=1 for a
#: subject that fills the whole frame.
DEFAULT_ALPHA = 0.0

MODELS = ("standard", "opencv-sample")

_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-6)
_SAMPLE_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5)
_SAMPLE_FLAGS = (
    cv2.CALIB_FIX_ASPECT_RATIO
    | cv2.CALIB_ZERO_TANGENT_DIST
    | cv2.CALIB_USE_INTRINSIC_GUESS
    | cv2.CALIB_SAME_FOCAL_LENGTH
    | cv2.CALIB_RATIONAL_MODEL
    | cv2.CALIB_FIX_K3
    | cv2.CALIB_FIX_K4
    | cv2.CALIB_FIX_K5
)


def _check_board(cols: Any, rows: Any, square_mm: Any) -> tuple[int, int, float]:
    try:
        if int(cols) != cols or int(rows) != rows:
            raise ValueError("not whole")
        cols, rows, square_mm = int(cols), int(rows), float(square_mm)
    except (TypeError, ValueError):
        raise InputError(
            f"board must be whole inner-corner counts and a square size in mm, "
            f"not {cols!r} x {rows!r}, {square_mm!r}"
        ) from None
    if cols < 2 or rows < 2:
        raise InputError(
            f"board {cols}x{rows}: count INNER corners, at least 2 each way (e.g. 9x6)"
        )
    if not (np.isfinite(square_mm) and square_mm > 0):
        raise InputError(f"board square size must be a positive length in mm, not {square_mm}")
    return cols, rows, square_mm


def _per_view_rms(
    obj: Sequence[np.ndarray],
    ipts: Sequence[np.ndarray],
    K: np.ndarray,
    D: np.ndarray,
    rvecs: Sequence[np.ndarray],
    tvecs: Sequence[np.ndarray],
) -> np.ndarray:
    out = []
    for o, p, r, t in zip(obj, ipts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, r, t, K, D)
        out.append(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2, axis=1))))
    return np.array(out)


def _trim_distortion(D: np.ndarray, n: int) -> np.ndarray:
    """OpenCV may hand back 14 terms; keep ``n`` when the rest are zero."""
    D = np.asarray(D, float).ravel()
    if len(D) > n and not np.any(D[n:]):
        D = D[:n]
    return D


def _solve(
    obj: list[Any],
    ipl: list[Any],
    ipr: list[Any],
    size: tuple[int, int],
    model: str,
) -> dict[str, Any]:
    """One calibration; returns dict with K1 D1 K2 D2 R T, rms, per-view (N, 2), mono RMS."""
    K1: Any
    K2: Any
    D1: Any
    D2: Any
    if model == "opencv-sample":
        K1 = cv2.initCameraMatrix2D(obj, ipl, size, 0)
        K2 = cv2.initCameraMatrix2D(obj, ipr, size, 0)
        D1 = np.zeros(8)
        D2 = np.zeros(8)
        flags, crit = _SAMPLE_FLAGS, _SAMPLE_CRITERIA
        mono = (float("nan"), float("nan"))
    else:
        r1, K1, D1, rv1, tv1 = cv2.calibrateCamera(obj, ipl, size, None, None, criteria=_CRITERIA)
        r2, K2, D2, rv2, tv2 = cv2.calibrateCamera(obj, ipr, size, None, None, criteria=_CRITERIA)
        mono = (float(r1), float(r2))
        flags, crit = cv2.CALIB_USE_INTRINSIC_GUESS, _CRITERIA
    # OpenCV's stubs make R and T required inputs; the function takes None (it estimates them)
    out = cv2.stereoCalibrateExtended(  # type: ignore[call-overload]
        obj, ipl, ipr, K1, D1, K2, D2, size, None, None, flags=flags, criteria=crit
    )
    rms, K1, D1, K2, D2, R, T = out[:7]
    rvecs, tvecs = out[9], out[10]
    D1, D2 = (_trim_distortion(D, 8 if model == "opencv-sample" else 5) for D in (D1, D2))
    per_view = np.asarray(out[-1], dtype=np.float64).reshape(-1, 2)
    return {
        "rms": float(rms),
        "K1": K1,
        "D1": D1,
        "K2": K2,
        "D2": D2,
        "R": R,
        "T": np.asarray(T, float).ravel(),
        "per_view": per_view,
        "mono": mono,
        "rvecs": list(rvecs),
        "tvecs": list(tvecs),
    }


def _coverage(points: list[np.ndarray], size: tuple[int, int], cells: int = 4) -> float:
    """Share of a cells x cells grid over the image that some board corner falls in."""
    w, h = size
    hit = np.zeros((cells, cells), bool)
    for p in points:
        c = np.clip((p[:, 0] / w * cells).astype(int), 0, cells - 1)
        r = np.clip((p[:, 1] / h * cells).astype(int), 0, cells - 1)
        hit[r, c] = True
    return float(hit.mean())


def solve_stereo(
    views: Sequence[tuple[Any, ...]],
    cols: int,
    rows: int,
    square_mm: float,
    image_size: tuple[int, int],
    *,
    rejected: list[str] | None = None,
    model: str = "standard",
    max_rms_px: float = DEFAULT_MAX_RMS_PX,
    min_views: int = DEFAULT_MIN_VIEWS,
    alpha: float = DEFAULT_ALPHA,
    progress: Progress | None = None,
    require_determined: bool = True,
    board: dict[str, Any] | None = None,
) -> StereoCalibration:
    """Calibrate from corners already found.

    Parameters
    ----------
    views : list of (name, left (N, 2) float32, right (N, 2) float32[, object (N, 3) float32])
        One entry per pair in which the board was found in both images, corners in
        OpenCV's order (see :func:`consistent_order`). A fourth item gives the board points
        (mm) those corners are of (a partial ChArUco view); without it, the whole
        ``cols`` x ``rows`` chessboard.
    cols, rows : int
        Inner corners per board row and column.
    square_mm : float
        Side of one square, mm.
    image_size : (int, int)
        Width, height, px.
    rejected : list of str, optional
        Pairs already dropped (``"name: reason"``); outlier views are appended.
    model, max_rms_px, min_views, alpha, progress
        As for :func:`calibrate_stereo`.
    require_determined : bool
        Refuse (:class:`~bctscan.errors.CalibrationError`) a calibration whose focal
        lengths, principal points or baseline the views do not determine (see
        :mod:`bctscan.calib._uncertainty`). Only a preview (the wizard's running RMS) may
        turn this off.
    board : dict, optional
        Board description saved in the calibration (default: the chessboard's
        ``{"cols", "rows", "square_mm"}``).

    Returns
    -------
    StereoCalibration
        With ``views_used`` / ``views_rejected`` (outliers dropped), quality figures and
        every parameter's standard deviation.

    Raises
    ------
    CalibrationError
        Too few views, an RMS above ``max_rms_px``, or (with ``require_determined``) focal
        lengths, principal points or baseline the views do not determine.
    """
    if model not in MODELS:
        raise InputError(f"unknown calibration model {model!r}; use one of {', '.join(MODELS)}")
    cols, rows, square_mm = _check_board(cols, rows, square_mm)
    rejected = list(rejected or [])
    total = len(views) + len(rejected)
    if len(views) < min_views:
        what = (
            "show enough of the ChArUco board in both images"
            if board and board.get("type") == "charuco"
            else f"show the whole {cols}x{rows} board in both images"
        )
        raise CalibrationError(
            f"only {len(views)} of {total} pairs {what}; at least {min_views} are needed: "
            f"re-shoot 12-20 pairs with the board inside both cameras' views, sharp and evenly lit"
            + (
                f" (not usable: {'; '.join(rejected[:4])}{' ...' if len(rejected) > 4 else ''})"
                if rejected
                else ""
            )
        )
    obj_one = board_object_points(cols, rows, square_mm)
    views = list(views)
    while True:
        names = [v[0] for v in views]
        obj = [
            np.asarray(v[3], np.float32).reshape(-1, 3) if len(v) > 3 else obj_one for v in views
        ]
        ipl = [v[1].reshape(-1, 1, 2).astype(np.float32) for v in views]
        ipr = [v[2].reshape(-1, 1, 2).astype(np.float32) for v in views]
        if progress:
            progress("calibrate", 0.0)
        try:
            sol = _solve(obj, ipl, ipr, image_size, model)
        except cv2.error as exc:
            raise CalibrationError(
                f"OpenCV could not calibrate from these {len(views)} pairs ({exc.err}); "
                f"re-shoot with the board tilted in different directions"
            ) from None
        pv = np.sqrt(np.mean(sol["per_view"] ** 2, axis=1))
        med = float(np.median(pv))
        limit = max(OUTLIER_FACTOR * med, OUTLIER_FLOOR_PX)
        bad = [i for i in np.argsort(-pv) if pv[i] > limit]
        if not bad or len(views) - len(bad) < min_views:
            break
        for i in sorted(bad, reverse=True):
            rejected.append(
                f"{names[i]}: per-view error {pv[i]:.2f} px, far above the median {med:.2f} px "
                f"(board moved between the two shots, blurred, or not flat)"
            )
            del views[i]
    if progress:
        progress("calibrate", 1.0)
    rms = sol["rms"]
    if not np.isfinite(rms) or rms > max_rms_px:
        worst = ", ".join(f"{names[i]} ({pv[i]:.2f} px)" for i in np.argsort(-pv)[:3])
        raise CalibrationError(
            f"stereo RMS {rms:.2f} px is above the {max_rms_px:g} px limit; the calibration is "
            f"not trustworthy. Worst pairs: {worst}. Re-shoot with a flat, rigid board, sharp "
            f"focus, no motion between the left and right exposures"
        )
    K1, D1, K2, D2, R, T = (sol[k] for k in ("K1", "D1", "K2", "D2", "R", "T"))
    unc = stereo_uncertainty(
        obj, ipl, ipr, K1, D1, K2, D2, R, T, sol["rvecs"], sol["tvecs"], model=model
    )
    if require_determined:
        loose = undetermined(unc, K1, K2, float(np.linalg.norm(T)), image_size)
        if loose:
            raise CalibrationError(
                f"the {len(views)} pair(s) do not determine the calibration ({'; '.join(loose)}); "
                f"nothing written: shoot more pairs (12-20), tilt the board 30-45 degrees in "
                f"different directions and bring it near the corners of both pictures"
            )
    R1, R2, P1, P2, Q, roi1, roi2 = cv2.stereoRectify(
        K1, D1, K2, D2, image_size, R, T.reshape(3, 1), flags=0, alpha=alpha
    )
    quality = _quality(views, ipl, ipr, image_size, K1, D1, K2, D2, R1, R2, P1, P2, roi1, roi2)
    quality["mono_rms_px"] = [None if not np.isfinite(m) else m for m in sol["mono"]]
    quality["per_view_rms_px_left_right"] = sol["per_view"].tolist()
    return StereoCalibration(
        image_size=(int(image_size[0]), int(image_size[1])),
        K1=np.asarray(K1, float),
        D1=D1,
        K2=np.asarray(K2, float),
        D2=D2,
        R=np.asarray(R, float),
        T=T,
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        Q=Q,
        rms_px=rms,
        per_view_rms_px=[float(v) for v in pv],
        board=dict(board) if board else {"cols": cols, "rows": rows, "square_mm": square_mm},
        views_used=names,
        views_rejected=rejected,
        model=model,
        rectify_alpha=float(alpha),
        quality=quality,
        uncertainty=json_safe(unc),
    )


def _quality(
    views: Sequence[tuple[Any, ...]],
    ipl: Sequence[np.ndarray],
    ipr: Sequence[np.ndarray],
    size: tuple[int, int],
    K1: np.ndarray,
    D1: np.ndarray,
    K2: np.ndarray,
    D2: np.ndarray,
    R1: np.ndarray,
    R2: np.ndarray,
    P1: np.ndarray,
    P2: np.ndarray,
    roi1: Sequence[int],
    roi2: Sequence[int],
) -> dict[str, Any]:
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    dy_rows: list[np.ndarray] = []
    for a, b in zip(ipl, ipr):
        ra = undistort_points(a, K1, D1, R1, P1, criteria=crit).reshape(-1, 2)
        rb = undistort_points(b, K2, D2, R2, P2, criteria=crit).reshape(-1, 2)
        dy_rows.append(np.abs(ra[:, 1] - rb[:, 1]))
    dy = np.concatenate(dy_rows)
    w, h = size
    kept = min(roi1[2] * roi1[3], roi2[2] * roi2[3]) / float(w * h)
    gx, gy = np.meshgrid(np.arange(0, w, 16.0), np.arange(0, h, 16.0))
    grid = np.stack([gx, gy], -1).reshape(-1, 1, 2)
    src_kept = []
    for K, D, Rr, P in ((K1, D1, R1, P1), (K2, D2, R2, P2)):
        r = undistort_points(grid, K, D, Rr, P, criteria=crit).reshape(-1, 2)
        src_kept.append(
            float(
                np.mean((r[:, 0] >= 0) & (r[:, 0] <= w - 1) & (r[:, 1] >= 0) & (r[:, 1] <= h - 1))
            )
        )
    return {
        "rectified_row_error_px": {"mean": float(dy.mean()), "max": float(dy.max())},
        "image_coverage": {
            "left": _coverage([v[1] for v in views], size),
            "right": _coverage([v[2] for v in views], size),
        },
        "rectified_valid_roi": {"left": [int(x) for x in roi1], "right": [int(x) for x in roi2]},
        "rectified_kept_fraction": float(kept),
        "source_kept_fraction": {"left": src_kept[0], "right": src_kept[1]},
    }
