"""calibrate_stereo on the virtual rig's rendered chessboards recovers the rig's true geometry.

The rig calibration test, through our own calibration (``calib_small`` / ``calib_default``
fixtures: estimated from the rendered ``calib/`` views, never from the true parameters).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.sim import load_truth


def _check(cal, capture):
    t = load_truth(capture)
    assert cal.views_rejected == [], "the board is found in every rendered view"
    assert len(cal.views_used) >= 12
    assert cal.rms_px < 0.3
    for K, Kt in ((cal.K1, t.K1), (cal.K2, t.K2)):
        assert abs(K[0, 0] / Kt[0, 0] - 1) < 0.005
        assert abs(K[1, 1] / Kt[1, 1] - 1) < 0.005
    assert abs(cal.baseline_mm - np.linalg.norm(t.T)) < 1.0
    assert np.linalg.norm(cal.T - np.ravel(t.T)) < 3.0
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(cal.R @ np.asarray(t.R).T)[0]))
    assert angle < 0.2
    assert cal.quality["rectified_row_error_px"]["mean"] < 0.1


def test_small_scene_calibration_recovers_truth(calib_small, sim_small):
    _check(calib_small, sim_small)


@pytest.mark.slow
def test_full_size_calibration_recovers_truth(calib_default, sim_default):
    _check(calib_default, sim_default)
    assert tuple(calib_default.image_size) == (3008, 2000)


def test_calibration_is_cached_beside_the_scene(calib_small, sim_small):
    from tests.fixtures_calib import calib_cache_path, calibrate_capture

    again = calibrate_capture(sim_small)
    assert again.id == calib_small.id
    cache = calib_cache_path(sim_small)
    assert cache.is_file() and cache.parent == sim_small.parent
    assert not [p for p in sim_small.rglob("*") if "calib-" in p.name], (
        "nothing written inside the capture"
    )
