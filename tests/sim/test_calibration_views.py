"""The rendered chessboard views are usable: every corner found, calibration recovers the truth."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from bctscan.sim import load_truth


def _corners(path, pattern):
    g = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    ok, c = cv2.findChessboardCorners(
        g, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if ok:
        c = cv2.cornerSubPix(
            g, c, (5, 5), (-1, -1), (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
        )
    return ok, c, g.shape[::-1]


def _calibrate(capture):
    board = json.loads((capture / "calib/board.json").read_text())
    pattern = (board["cols"], board["rows"])
    obj = np.zeros((pattern[0] * pattern[1], 3), np.float32)
    obj[:, :2] = np.mgrid[0 : pattern[0], 0 : pattern[1]].T.reshape(-1, 2) * board["square_mm"]
    lefts = sorted((capture / "calib").glob("left_*.jpg"))
    assert len(lefts) >= 12
    L, R, O = [], [], []  # noqa: E741 -- left, right and object points, as OpenCV names them
    for lp in lefts:
        okl, cl, size = _corners(lp, pattern)
        okr, cr, _ = _corners(capture / "calib" / lp.name.replace("left", "right"), pattern)
        assert okl and okr, f"corners not found in {lp.name}"
        L.append(cl)
        R.append(cr)
        O.append(obj)
    rms, K1, D1, K2, D2, Rm, T, _, _ = cv2.stereoCalibrate(
        O,
        L,
        R,
        None,
        None,
        None,
        None,
        size,
        flags=0,
        criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-10),
    )
    return rms, K1, K2, Rm, T.ravel()


def _check(capture):
    t = load_truth(capture)
    rms, K1, K2, Rm, T = _calibrate(capture)
    assert rms < 0.5
    for K, Kt in ((K1, t.K1), (K2, t.K2)):
        assert abs(K[0, 0] / Kt[0, 0] - 1) < 0.005
        assert abs(K[1, 1] / Kt[1, 1] - 1) < 0.005
    assert abs(np.linalg.norm(T) - t.baseline_mm) < 1.0
    assert np.linalg.norm(T - t.T) < 3.0
    ang = np.degrees(np.arccos(np.clip((np.trace(Rm.T @ t.R) - 1) / 2, -1, 1)))
    assert ang < 0.2


def test_calibration_recovers_truth_small(sim_small):
    _check(sim_small)


@pytest.mark.slow
def test_calibration_recovers_truth_full_size(sim_default):
    _check(sim_default)
