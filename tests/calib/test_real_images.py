"""Calibration on real photographs: OpenCV's classic 9x6 stereo pairs (../shared/data).

The peer is the procedure of OpenCV's ``samples/cpp/stereo_calib.cpp``, re-implemented here
from its description (not from our code): board search at 1x then 2x, ``cornerSubPix`` with an
11x11 half-window, ``initCameraMatrix2D`` and one ``stereoCalibrate`` with the sample's flags.
It reaches about 0.6 px on these images.

Findings (asserted below):

- ``model="opencv-sample"`` with the sample's corner window reproduces the peer's RMS within
  2% (the machinery is the same).
- Our default is better, not equal: its RMS is about a third of the peer's (0.23 vs 0.60 px; 0.19
  with ``corner_refine="raw"``),
  from (a) corner refinement whose window stays clear of the neighbouring corners (the
  sample's 23x23 window lets some corners drift by 4-7 px on these 640x480 images), and (b) a
  lens model with separate focal lengths and tangential distortion. That this is not
  over-fitting is shown on held-out pairs: predicting each left-out pair's right-image
  corners from its left-image corners through the calibration is more accurate with ours.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan._cvcompat import undistort_points
from bctscan.calib import board_object_points, calibrate_stereo, find_board, solve_stereo
from bctscan.calib._stereo import consistent_order
from bctscan.io import read_image

COLS, ROWS = 9, 6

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


@pytest.fixture(scope="module")
def pairs(shared_data):
    d = shared_data / "opencv-stereo-chessboard"
    left, right = sorted(d.glob("left*.jpg")), sorted(d.glob("right*.jpg"))
    if len(left) != 13 or len(right) != 13:
        pytest.skip(f"{d} does not hold the 13 classic pairs")
    return left, right


def _sample_corners(path):
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    for scale in (1, 2):
        timg = img if scale == 1 else cv2.resize(img, None, fx=scale, fy=scale)
        found, c = cv2.findChessboardCorners(
            timg, (COLS, ROWS), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
        if found:
            c = (c / scale).astype(np.float32)
            break
    if not found:
        return None, img.shape[::-1]
    c = cv2.cornerSubPix(
        img, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 0.01)
    )
    return c, img.shape[::-1]


def _sample_solve(obj, ipl, ipr, size):
    K1 = cv2.initCameraMatrix2D(obj, ipl, size, 0)
    K2 = cv2.initCameraMatrix2D(obj, ipr, size, 0)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(
        obj,
        ipl,
        ipr,
        K1,
        None,
        K2,
        None,
        size,
        flags=_SAMPLE_FLAGS,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-5),
    )
    return rms, K1, D1, K2, D2, R, T


@pytest.fixture(scope="module")
def peer(pairs):
    """The sample's procedure: its corners, its model, its RMS."""
    ipl, ipr = [], []
    for lp, rp in zip(*pairs):
        (cl, size), (cr, _) = _sample_corners(lp), _sample_corners(rp)
        if cl is not None and cr is not None:
            ipl.append(cl)
            ipr.append(cr)
    obj = [board_object_points(COLS, ROWS, 1.0)] * len(ipl)
    rms, *_ = _sample_solve(obj, ipl, ipr, size)
    return {"rms": rms, "ipl": ipl, "ipr": ipr, "size": size}


@pytest.fixture(scope="module")
def ours(pairs):
    return calibrate_stereo(*pairs, COLS, ROWS, 1.0)


def test_the_peer_is_the_sample_we_know(peer):
    assert len(peer["ipl"]) == 13
    assert 0.55 < peer["rms"] < 0.65, "OpenCV's sample reaches about 0.6 px here"


def test_sample_model_reproduces_the_sample_within_2_percent(pairs, peer):
    # the sample refines with cornerSubPix on the raw pixels (ours: in linear light, smoothed)
    cal = calibrate_stereo(
        *pairs, COLS, ROWS, 1.0, model="opencv-sample", subpix_window=11, corner_refine="raw"
    )
    assert len(cal.views_used) == 13 and cal.views_rejected == []
    assert cal.rms_px == pytest.approx(peer["rms"], rel=0.02)
    assert len(cal.D1) == 8 and cal.D1[2] == 0 and cal.D1[3] == 0  # rational, no tangential
    assert cal.K1[0, 0] == pytest.approx(cal.K2[0, 0])  # CALIB_SAME_FOCAL_LENGTH


def test_default_is_better_than_the_sample_on_the_same_pairs(ours, peer):
    assert ours.views_used == [
        f"left{i:02d}.jpg" for i in (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14)
    ]
    assert ours.views_rejected == []
    assert ours.rms_px < 0.5 * peer["rms"]
    assert ours.rms_px < 0.3


def _held_out_error(views_l, views_r, size, solve):
    """RMS (px) of each left-out pair's right corners predicted from its left corners."""
    obj1 = board_object_points(COLS, ROWS, 1.0)
    sq = []
    for k in range(len(views_l)):
        keep = [i for i in range(len(views_l)) if i != k]
        K1, D1, K2, D2, R, T = solve([views_l[i] for i in keep], [views_r[i] for i in keep])
        ok, rv, tv = cv2.solvePnP(obj1, views_l[k].reshape(-1, 1, 2), K1, D1)
        Rb = cv2.Rodrigues(rv)[0]
        pr, _ = cv2.projectPoints(obj1, cv2.Rodrigues(R @ Rb)[0], R @ tv + T.reshape(3, 1), K2, D2)
        sq.append(np.sum((pr.reshape(-1, 2) - views_r[k].reshape(-1, 2)) ** 2, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(sq))))


def test_default_also_predicts_held_out_pairs_better(pairs, peer):
    """Leave-one-out: the lower RMS is real accuracy, not extra parameters fitting noise."""
    size = peer["size"]
    obj = board_object_points(COLS, ROWS, 1.0)

    def peer_solve(ipl, ipr):
        return _sample_solve([obj] * len(ipl), ipl, ipr, size)[1:]

    ipl, ipr = [], []
    for lp, rp in zip(*pairs):
        cl = find_board(read_image(lp), COLS, ROWS).corners
        cr = consistent_order(cl, find_board(read_image(rp), COLS, ROWS).corners, COLS, ROWS)
        ipl.append(cl)
        ipr.append(cr)

    def our_solve(vl, vr):
        views = [(f"v{i}", a, b) for i, (a, b) in enumerate(zip(vl, vr))]
        c = solve_stereo(views, COLS, ROWS, 1.0, size, max_rms_px=np.inf, min_views=3)
        return c.K1, c.D1, c.K2, c.D2, c.R, c.T

    err_peer = _held_out_error(peer["ipl"], peer["ipr"], size, peer_solve)
    err_ours = _held_out_error(ipl, ipr, size, our_solve)
    assert err_ours < 0.7 * err_peer, (err_ours, err_peer)


def test_real_baseline_is_plausible(ours):
    """Side-by-side webcams a few board squares apart; the right camera on +x of the left."""
    T = ours.T
    assert T[0] < 0, "x_right = R x_left + T: a camera to the right has T_x < 0"
    assert abs(T[0]) > 0.98 * np.linalg.norm(T), "baseline nearly along x"
    assert 2.5 < ours.baseline_mm < 4.5, "in board squares (square_mm=1): about 3.3"
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(ours.R)[0]))
    assert angle < 5, "the two cameras are nearly parallel"
    assert ours.K1[0, 0] == pytest.approx(ours.K2[0, 0], rel=0.05)


def test_rectification_puts_real_corners_on_one_row(ours, pairs):
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    dys = []
    for lp, rp in zip(*pairs):
        cl = find_board(read_image(lp), COLS, ROWS).corners
        cr = consistent_order(cl, find_board(read_image(rp), COLS, ROWS).corners, COLS, ROWS)
        rl = undistort_points(
            cl.reshape(-1, 1, 2), ours.K1, ours.D1, ours.R1, ours.P1, criteria=crit
        )
        rr = undistort_points(
            cr.reshape(-1, 1, 2), ours.K2, ours.D2, ours.R2, ours.P2, criteria=crit
        )
        dys.append(np.abs(rl[:, 0, 1] - rr[:, 0, 1]))
    dy = np.concatenate(dys)
    assert dy.mean() < 0.5
    assert dy.mean() < 0.15
