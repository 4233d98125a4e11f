"""The wizard's incremental calibration with a ChArUco board: partial views count, the layout
is found once, the result matches the batch ChArUco calibration of the same pictures."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.calib import CalibrationSession, calibrate_charuco, parse_charuco
from bctscan.errors import CalibrationError
from bctscan.io import read_image
from tests.fixtures_calib import SyntheticRig
from tests.fixtures_charuco import render_charuco_pairs

SPEC = parse_charuco("charuco:11x8:40:30:DICT_5X5_100")


@pytest.fixture(scope="module")
def rig():
    return SyntheticRig.default(0.4)


@pytest.fixture(scope="module")
def legacy(rig, tmp_path_factory):
    return render_charuco_pairs(
        tmp_path_factory.mktemp("charuco_session"), rig, SPEC, legacy=True, seed=5
    )


def test_session_calibrates_a_legacy_charuco_board_like_the_batch(legacy, rig):
    session = CalibrationSession.for_charuco(SPEC)
    results = [
        session.add_pair(read_image(lp, grey=True), read_image(rp, grey=True), lp.stem)
        for lp, rp in zip(legacy.left, legacy.right)
    ]
    assert sum(r.ok for r in results) == len(session.good_pairs) >= 11
    assert any("pre-4.6 layout" in r.message for r in results if r.ok)
    assert session.running_rms() is not None and session.running_rms() < 0.2
    cal = session.calibrate()
    batch = calibrate_charuco(legacy.left, legacy.right, SPEC)
    assert cal.board == batch.board and cal.board["legacy"] is True
    assert abs(cal.K1[0, 0] / rig.K1[0, 0] - 1) < 0.001
    assert abs(cal.baseline_mm - np.linalg.norm(rig.T)) < 0.4
    assert abs(cal.rms_px - batch.rms_px) < 0.01
    # the advice reads the partial views' own board points (tilts, coverage)
    assert all("tilt the board more" not in a for a in session.advice())


def test_pair_with_too_few_common_corners_is_named(legacy):
    session = CalibrationSession.for_charuco(SPEC)
    left = read_image(legacy.left[0], grey=True)
    blank = np.full_like(left, 128)
    r = session.add_pair(left, blank, "p1")
    assert not r.ok and "right image" in r.message and "dictionary" in r.message
    with pytest.raises(CalibrationError, match="at least"):
        session.calibrate()
