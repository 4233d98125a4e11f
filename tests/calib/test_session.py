"""CalibrationSession: the GUI wizard's incremental calibration and its advice."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.calib import CalibrationSession, calibrate_stereo
from bctscan.errors import CalibrationError, InputError
from bctscan.io import read_image
from tests.fixtures_calib import SyntheticRig, render_stereo_boards


@pytest.fixture(scope="module")
def images(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    return [(read_image(lp), read_image(rp), lp.stem) for lp, rp in zip(b.left, b.right)]


def test_pairs_are_found_counted_and_calibrated(images, synthetic_stereo_boards):
    s = CalibrationSession(9, 6, 30.0)
    assert s.running_rms() is None
    assert s.advice()[0].startswith("6 more pairs needed")
    r = s.add_pair(*images[0])
    assert r.ok and r.found_left and r.found_right and r.name == "left_01"
    assert "1 good pair" in r.message
    blank = np.full_like(images[1][1], 128)
    r = s.add_pair(images[1][0], blank, "bad")
    assert (r.found_left, r.found_right, r.ok) == (True, False, False)
    assert "board not found in the right image" in r.message
    assert s.good_pairs == ["left_01"]
    assert s.rejected_pairs == ["bad: board not found in the right image"]
    for img in images[1:]:
        assert s.add_pair(*img).ok
    rms = s.running_rms()
    assert rms is not None and rms < 0.1
    cal = s.calibrate()
    b = synthetic_stereo_boards
    ref = calibrate_stereo(b.left, b.right, 9, 6, 30.0)
    assert cal.rms_px == pytest.approx(ref.rms_px, rel=1e-6)
    assert [v + ".jpg" for v in cal.views_used] == ref.views_used
    assert cal.views_rejected == ["bad: board not found in the right image"]
    assert s.advice() == ["enough good views (14); you can calibrate now"]
    s.remove("left_01")
    assert "left_01" not in s.good_pairs and len(s.good_pairs) == 13


def test_running_rms_follows_the_pairs(images):
    s = CalibrationSession(9, 6, 30.0)
    for img in images[:2]:
        s.add_pair(*img)
    assert s.running_rms() is None, "needs 3 pairs"
    s.add_pair(*images[2])
    first = s.running_rms()
    assert first is not None and first < 0.2
    assert s.running_rms() == first  # cached
    s.add_pair(*images[3])
    assert s.running_rms() != first


def test_refusals(images):
    s = CalibrationSession(9, 6, 30.0)
    with pytest.raises(CalibrationError, match="no board pairs yet"):
        s.calibrate()
    for img in images[:4]:
        s.add_pair(*img)
    with pytest.raises(CalibrationError, match="only 4 of 4 pairs .* at least 6"):
        s.calibrate()
    with pytest.raises(InputError, match="left image is 1504x1000 but right is 752x500"):
        s.add_pair(images[0][0], images[0][1][::2, ::2], "half")
    with pytest.raises(InputError, match="earlier pairs were 1504x1000"):
        s.add_pair(images[0][0][::2, ::2], images[0][1][::2, ::2], "half")


def test_advice_for_flat_central_boards(tmp_path):
    """Boards held square to the camera in the middle: tilt more, cover the corners."""
    b = render_stereo_boards(
        tmp_path, SyntheticRig.default(0.5), n_views=4, max_tilt_deg=6, spread=0.1, seed=3
    )
    s = CalibrationSession(9, 6, 30.0)
    for lp, rp in zip(b.left, b.right):
        assert s.add_pair(read_image(lp), read_image(rp)).ok
    tips = s.advice()
    assert tips[0] == "2 more pairs needed (at least 6; 12-20 give a better calibration)"
    assert any(
        t.startswith("cover the image corners") and "top left" in t and "bottom right" in t
        for t in tips
    )
    assert "tilt the board more: turn it about 30-45 degrees left, right, up and down" in tips
    assert not any("closer" in t for t in tips)


def test_advice_when_the_board_is_tiny(images):
    s = CalibrationSession(9, 6, 30.0)

    def shrink(img):
        tiny = cv2.resize(img, (752, 500), interpolation=cv2.INTER_AREA)
        out = np.full_like(img, 100)
        out[250:750, 376:1128] = tiny
        return out

    small = [(shrink(a), shrink(b), n) for a, b, n in images[:3]]
    for img in small:
        r = s.add_pair(*img)
        assert r.ok, r.message
    assert any("bring the board closer" in t for t in s.advice())
