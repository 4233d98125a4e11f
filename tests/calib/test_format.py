"""The calibration file: round trips, older files, damaged files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bctscan.calib import StereoCalibration
from bctscan.calib._format import CALIBRATION_SCHEMA_VERSION
from bctscan.errors import InputError


def _cal(D=(0.1, -0.2, 0.001, 0.002, 0.0)) -> StereoCalibration:
    K = np.array([[4400.0, 0, 1504], [0, 4400, 1000], [0, 0, 1]])
    P1 = np.hstack([K, np.zeros((3, 1))])
    P2 = P1.copy()
    P2[0, 3] = -4400 * 400
    return StereoCalibration(
        image_size=(3008, 2000),
        K1=K,
        D1=np.array(D),
        K2=K.copy(),
        D2=np.array(D),
        R=np.eye(3),
        T=np.array([-400.0, 0, 0]),
        R1=np.eye(3),
        R2=np.eye(3),
        P1=P1,
        P2=P2,
        Q=np.eye(4),
        rms_px=0.2,
        per_view_rms_px=[0.2],
        board={"cols": 9, "rows": 6, "square_mm": 30.0},
        views_used=["left_01.jpg"],
        model="standard",
        rectify_alpha=0.0,
        quality={"x": 1},
    )


@pytest.mark.parametrize("n", [4, 5, 8, 12, 14])
def test_any_opencv_distortion_length_round_trips(tmp_path, n):
    cal = _cal(D=np.linspace(0.01, 0.1, n))
    p = tmp_path / "c.json"
    cal.save(p)
    back = StereoCalibration.load(p)
    assert back.D1.shape == (n,) and back.id == cal.id
    assert back.model == "standard" and back.quality == {"x": 1}


def test_file_without_the_newer_fields_still_loads(tmp_path):
    d = _cal().to_dict()
    for k in ("model", "rectify_alpha", "quality"):
        d.pop(k)
    p = tmp_path / "old.json"
    p.write_text(json.dumps(d))
    back = StereoCalibration.load(p)
    assert back.model == "standard" and back.quality == {} and back.rectify_alpha == 0.0
    assert back.id == _cal().id


def test_a_file_of_a_newer_schema_is_refused_and_an_unversioned_one_read(tmp_path):
    d = _cal().to_dict()
    assert d["schema_version"] == CALIBRATION_SCHEMA_VERSION
    p = tmp_path / "future.json"
    p.write_text(json.dumps({**d, "schema_version": CALIBRATION_SCHEMA_VERSION + 1}))
    with pytest.raises(InputError) as exc:
        StereoCalibration.load(p)
    msg = str(exc.value)
    assert f"calibration {p} has schema version {CALIBRATION_SCHEMA_VERSION + 1}" in msg
    assert f"reads up to version {CALIBRATION_SCHEMA_VERSION}" in msg and "update bctscan" in msg
    p.write_text(json.dumps({**d, "schema_version": "2.0"}))
    with pytest.raises(InputError, match="not a whole number"):
        StereoCalibration.load(p)
    d.pop("schema_version")  # files from before versioning: the first schema
    p.write_text(json.dumps(d))
    assert StereoCalibration.load(p).id == _cal().id


def test_bad_distortion_length_is_refused(tmp_path):
    d = _cal().to_dict()
    d["D2"] = [0.1, 0.2, 0.3]
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"D2 has shape \(3,\)"):
        StereoCalibration.load(p)


def test_not_a_calibration(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("[1, 2]")
    with pytest.raises(InputError, match="not a bctscan stereo calibration"):
        StereoCalibration.load(p)
    p.write_text("garbage")
    with pytest.raises(InputError, match="is not JSON"):
        StereoCalibration.load(p)
    with pytest.raises(InputError, match="cannot read calibration"):
        StereoCalibration.load(tmp_path / "none.json")


def test_image_size_check():
    cal = _cal()
    cal.check_image_size(3008, 2000)
    with pytest.raises(
        InputError, match="calibration is for 3008x2000 images but these are 1504x1000"
    ):
        cal.check_image_size(1504, 1000)
