"""ChArUco boards: rendered stereo photographs (known cameras, partial views, both layouts)
calibrate to the truth, as well as OpenCV's own ChArUco stereo calibration of the same images."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from bctscan.calib import StereoCalibration, calibrate_charuco, parse_charuco
from bctscan.cli import main
from bctscan.errors import BctscanError, InputError
from tests.fixtures_calib import SyntheticRig
from tests.fixtures_charuco import render_charuco_pairs

REFUSED = BctscanError.exit_code  # what the command line returns for a refused input

SPEC_TEXT = "charuco:11x8:40:30:DICT_5X5_100"  # 8 rows: the legacy layout differs


@pytest.fixture(scope="module")
def rig():
    return SyntheticRig.default(0.4)  # 1203x800 px, f 1777 px, 400 mm baseline


@pytest.fixture(scope="module")
def current(rig, tmp_path_factory):
    return render_charuco_pairs(tmp_path_factory.mktemp("charuco"), rig, parse_charuco(SPEC_TEXT))


@pytest.fixture(scope="module")
def legacy(rig, tmp_path_factory):
    return render_charuco_pairs(
        tmp_path_factory.mktemp("charuco_legacy"),
        rig,
        parse_charuco(SPEC_TEXT),
        legacy=True,
        seed=5,
    )


def _check_truth(cal, rig):
    for K, Kt in ((cal.K1, rig.K1), (cal.K2, rig.K2)):
        assert abs(K[0, 0] / Kt[0, 0] - 1) < 0.001 and abs(K[1, 1] / Kt[1, 1] - 1) < 0.001
        assert np.hypot(*(K[:2, 2] - Kt[:2, 2])) < 3.0
    assert abs(cal.baseline_mm - np.linalg.norm(rig.T)) < 0.4
    assert np.linalg.norm(cal.T - rig.T) < 2.0
    assert np.degrees(np.linalg.norm(cv2.Rodrigues(cal.R @ rig.R.T)[0])) < 0.05
    assert cal.rms_px < 0.2


def test_parse_board_text():
    s = parse_charuco("charuco:25x18:7.5:5.6:DICT_5X5_1000")
    assert (s.cols, s.rows, s.square_mm, s.marker_mm, s.dictionary) == (
        25,
        18,
        7.5,
        5.6,
        "DICT_5X5_1000",
    )
    assert s.board().getChessboardCorners().shape == (24 * 17, 3)
    for text, words in [
        ("charuco:25x18:7.5", "is not charuco:COLSxROWS"),
        ("charuco:25x18:7.5:8:DICT_5X5_1000", "must be smaller than the square"),
        ("charuco:25x18:7.5:5.6:DICT_9X9_1", "unknown ArUco dictionary"),
        ("charuco:25x18:7.5:5.6:DICT_5X5_100", "225 markers but DICT_5X5_100 only 100"),
    ]:
        with pytest.raises(InputError, match=words):
            parse_charuco(text)


def test_partial_views_recover_the_true_rig(current, rig):
    cal = calibrate_charuco(current.left, current.right, parse_charuco(SPEC_TEXT))
    assert current.partial >= 5, "the render puts the board partly outside the picture"
    assert cal.views_rejected == [] and len(cal.views_used) == 12
    n = cal.quality["corners_per_view"]
    assert min(n) < 50 and max(n) <= 70, n  # 10x7 inner corners; partial views add fewer
    assert cal.board["type"] == "charuco" and cal.board["legacy"] is False
    _check_truth(cal, rig)
    assert cal.uncertainty["left"]["fx"] / cal.K1[0, 0] < 0.001


def test_legacy_layout_is_detected_and_recovers_the_rig(legacy, rig):
    cal = calibrate_charuco(legacy.left, legacy.right, parse_charuco(SPEC_TEXT))
    assert cal.board["legacy"] is True
    assert len(cal.views_used) >= 11
    _check_truth(cal, rig)


def test_rms_matches_opencv_charuco_stereo_calibration(current):
    """OpenCV's own route: CharucoDetector, ids matched, calibrateCamera, stereoCalibrate."""
    spec = parse_charuco(SPEC_TEXT)
    board = cv2.aruco.CharucoBoard(
        (11, 8), 40.0, 30.0, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    )
    det = cv2.aruco.CharucoDetector(board)
    allc = board.getChessboardCorners()
    obj, ipl, ipr = [], [], []
    for lp, rp in zip(current.left, current.right):
        cl, il, _, _ = det.detectBoard(cv2.imread(str(lp), cv2.IMREAD_GRAYSCALE))
        cr, ir, _, _ = det.detectBoard(cv2.imread(str(rp), cv2.IMREAD_GRAYSCALE))
        common, a, b = np.intersect1d(il.ravel(), ir.ravel(), return_indices=True)
        obj.append(allc[common].astype(np.float32))
        ipl.append(cl[a].reshape(-1, 1, 2))
        ipr.append(cr[b].reshape(-1, 1, 2))
    size = current.rig.size
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-6)
    _, K1, D1, _, _ = cv2.calibrateCamera(obj, ipl, size, None, None, criteria=crit)
    _, K2, D2, _, _ = cv2.calibrateCamera(obj, ipr, size, None, None, criteria=crit)
    rms_cv = cv2.stereoCalibrate(
        obj, ipl, ipr, K1, D1, K2, D2, size, flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit
    )[0]
    ours = calibrate_charuco(current.left, current.right, spec)
    assert abs(ours.rms_px / rms_cv - 1) < 0.02, (ours.rms_px, rms_cv)


def test_cli_charuco_json_summary_and_refusal(current, tmp_path, capsys):
    d = current.folder
    out = tmp_path / "calib.json"
    args = [
        "calibrate",
        "--left",
        str(d / "left_*.png"),
        "--right",
        str(d / "right_*.png"),
        "--board",
        SPEC_TEXT,
        "-o",
        str(out),
    ]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert (
        "ChArUco board 11x8:40:30:DICT_5X5_100 detected in the current layout (OpenCV 4.6 and "
        "later)" in text
    )
    assert "standard deviations:" in text
    cal = StereoCalibration.load(out)
    assert cal.board["dictionary"] == "DICT_5X5_100" and abs(cal.baseline_mm - 400) < 0.4
    assert main(args + ["--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["board"]["type"] == "charuco" and doc["uncertainty"]["baseline_mm"] > 0
    # one pair: refused whatever --min-views says, nothing written
    out.unlink()
    one = [
        "calibrate",
        "--left",
        str(d / "left_01.png"),
        "--right",
        str(d / "right_01.png"),
        "--board",
        SPEC_TEXT,
        "--min-views",
        "1",
        "-o",
        str(out),
    ]
    assert main(one) == REFUSED
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "do not determine the calibration" in err
    assert not out.exists()
    # a board description that contradicts --square
    assert main(args + ["--square", "25"]) == REFUSED
    assert "contradicts the ChArUco board's 40 mm" in capsys.readouterr().err


def test_board_found_nowhere_is_one_line(tmp_path, capsys):
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"L{i}.png"), np.full((480, 640), 90, np.uint8))
        cv2.imwrite(str(tmp_path / f"R{i}.png"), np.full((480, 640), 90, np.uint8))
    out = tmp_path / "calib.json"
    assert (
        main(
            [
                "calibrate",
                "--left",
                str(tmp_path / "L*"),
                "--right",
                str(tmp_path / "R*"),
                "--board",
                SPEC_TEXT,
                "-o",
                str(out),
            ]
        )
        == REFUSED
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"the ChArUco board {SPEC_TEXT} was not found in any of the 2 pairs" in err
    assert not out.exists()


def test_pairs_without_enough_common_corners_are_named(current, tmp_path):
    import shutil

    from bctscan.calib import find_charuco

    spec = parse_charuco(SPEC_TEXT)
    for p in current.left + current.right:
        shutil.copy(p, tmp_path / p.name)
    blank = cv2.imread(str(tmp_path / "right_02.png"), cv2.IMREAD_GRAYSCALE)
    blank[:, :] = 100  # the board gone from this right image
    cv2.imwrite(str(tmp_path / "right_02.png"), blank)
    img = cv2.imread(str(tmp_path / "right_03.png"), cv2.IMREAD_GRAYSCALE)
    c = find_charuco(img, spec)[False].corners
    near = c[np.argsort(np.linalg.norm(c - c[0], axis=1))[:9]]
    (x0, y0), (x1, y1) = np.maximum(near.min(0) - 45, 0).astype(int), (near.max(0) + 45).astype(int)
    keep = img[y0:y1, x0:x1].copy()
    img[:, :] = 100
    img[y0:y1, x0:x1] = keep  # only a corner of the board left in this right image
    cv2.imwrite(str(tmp_path / "right_03.png"), img)
    cal = calibrate_charuco(
        sorted(tmp_path.glob("left_*.png")), sorted(tmp_path.glob("right_*.png")), spec
    )
    assert cal.views_rejected[0] == "left_02.png: board not found in the right image (right_02.png)"
    assert cal.views_rejected[1].startswith("left_03.png: only ")
    assert "corners seen in both images (at least 12" in cal.views_rejected[1]
    assert len(cal.views_used) == 10
