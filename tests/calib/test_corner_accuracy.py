"""Sub-pixel corner accuracy on the virtual rig at half scale, and what it does to the calibration.

Regression for the half-scale (1504 x 1000) calibration that came out 0.025% long in f and
~1 px off in the principal point (reconstruction 0.45 mm mean error, 0.07 mm with the true
calibration). Measured cause: ``cornerSubPix`` on the raw gamma-encoded 8-bit image is
pixel-locked (its error follows the sub-pixel phase of the corner); 0.038 px RMS against the
true projections, nearly all of it deterministic, so it does not average out over 15 views.
Refining in linear light on a smoothed copy (``bctscan/calib/_corners.py``) halves it.

Numbers (default scene, seed 0, scale 0.5), before -> after the fix:
corner residual with the TRUE K/D 0.038 -> 0.018 px; fx1 +0.022% -> +0.011%, fy1 +0.025% ->
+0.011%; principal points up to 0.96 -> 0.42 px off; reconstruction mean 0.45 -> 0.19 mm.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.calib import find_board
from bctscan.calib._corners import board_object_points
from bctscan.io import read_image
from bctscan.sim import load_truth


def _board(capture):
    import json

    return json.loads((capture / "calib" / "board.json").read_text())


def test_corners_agree_with_true_projections_at_half_scale(sim_small):
    """With the TRUE intrinsics, only each view's pose is fitted: what is left is corner error."""
    t = load_truth(sim_small)
    b = _board(sim_small)
    obj = board_object_points(b["cols"], b["rows"], b["square_mm"]).astype(np.float64)
    res = []
    for side, K, D in (("left", t.K1, t.D1), ("right", t.K2, t.D2)):
        paths = sorted((sim_small / "calib").glob(f"{side}_*.jpg"))
        assert len(paths) >= 12
        for p in paths:
            view = find_board(read_image(p), b["cols"], b["rows"])
            assert view is not None, p.name
            c = view.corners.reshape(-1, 1, 2).astype(np.float64)
            ok, rv, tv = cv2.solvePnP(obj, c, K, D)
            assert ok
            rv, tv = cv2.solvePnPRefineLM(obj, c, K, D, rv, tv)
            proj, _ = cv2.projectPoints(obj, rv, tv, K, D)
            res.append((proj - c).reshape(-1, 2))
    r = np.concatenate(res)
    rms = float(np.sqrt(np.mean(np.sum(r**2, axis=1))))
    # raw cornerSubPix: 0.038 px; in linear light on a smoothed copy: 0.018 px
    assert rms < 0.027, f"corner error {rms:.4f} px against the true projections"
    assert np.all(np.abs(r.mean(axis=0)) < 0.01), "no common shift (pixel-centre convention)"


def test_half_scale_calibration_recovers_focal_length_and_principal_point(calib_small, sim_small):
    t = load_truth(sim_small)
    for K, Kt in ((calib_small.K1, t.K1), (calib_small.K2, t.K2)):
        for i in (0, 1):
            # before the fix: +0.0224% / +0.0249% (left); after: +0.0110% / +0.0113%.
            # Across render seeds 0-7 the left fx error is now within 0.015% (was 0.022%).
            err = abs(K[i, i] / Kt[i, i] - 1)
            assert err < 1.5e-4, f"focal length {K[i, i]:.3f} vs true {Kt[i, i]:.3f} ({err:.4%})"
        # before: up to 0.96 px off; after: at most 0.42 px
        assert np.all(np.abs(K[:2, 2] - Kt[:2, 2]) < 0.6), (K[:2, 2], Kt[:2, 2])
    assert abs(calib_small.baseline_mm - np.linalg.norm(t.T)) < 0.05


@pytest.mark.slow
def test_half_scale_reconstruction_with_estimated_calibration(calib_small, sim_small):
    """The symptom: 0.45 mm mean error before the fix (0.07 mm with the true calibration)."""
    from bctscan.assess import surface_accuracy
    from bctscan.recon import reconstruct

    left = read_image(sim_small / "left.jpg")
    right = read_image(sim_small / "right.jpg")
    acc = surface_accuracy(reconstruct(left, right, calib_small).vertices, load_truth(sim_small))
    assert acc.mean < 0.3, acc.format()
