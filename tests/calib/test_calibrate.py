"""calibrate_stereo on rendered chessboards with known intrinsics, distortion and pose."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from bctscan._cvcompat import undistort_points
from bctscan.calib import StereoCalibration, calibrate_stereo, find_board, pair_paths
from bctscan.calib._stereo import consistent_order
from bctscan.errors import CalibrationError, InputError
from bctscan.io import read_image


@pytest.fixture(scope="module")
def synth_calib(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    return calibrate_stereo(b.left, b.right, b.cols, b.rows, b.square_mm)


def _copy_views(boards, dest, n=None):
    dest.mkdir(parents=True, exist_ok=True)
    left, right = [], []
    for lp, rp in list(zip(boards.left, boards.right))[:n]:
        left.append(dest / lp.name)
        right.append(dest / rp.name)
        shutil.copy(lp, left[-1])
        shutil.copy(rp, right[-1])
    return left, right


def _rotation_angle_deg(Ra, Rb):
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(Ra @ Rb.T)[0])))


def test_recovers_the_true_rig(synth_calib, synthetic_stereo_boards):
    rig = synthetic_stereo_boards.rig
    cal = synth_calib
    assert cal.image_size == rig.size
    for K, Kt in ((cal.K1, rig.K1), (cal.K2, rig.K2)):
        assert abs(K[0, 0] / Kt[0, 0] - 1) < 0.001, "focal length within 0.1%"
        assert abs(K[1, 1] / Kt[1, 1] - 1) < 0.001
        assert np.allclose(K[:2, 2], Kt[:2, 2], atol=2.0), "principal point within 2 px"
    assert abs(cal.baseline_mm - np.linalg.norm(rig.T)) < 0.5, "baseline within 0.5 mm"
    assert np.linalg.norm(cal.T - rig.T) < 2.0
    assert _rotation_angle_deg(cal.R, rig.R) < 0.05
    assert cal.rms_px < 0.1
    assert cal.views_rejected == []
    assert cal.views_used == [p.name for p in synthetic_stereo_boards.left]
    assert len(cal.per_view_rms_px) == len(cal.views_used)
    assert cal.board == {"cols": 9, "rows": 6, "square_mm": 30.0}
    assert cal.model == "standard"


def test_distortion_is_recovered_where_it_matters(synth_calib, synthetic_stereo_boards):
    """k2/k3 trade off against each other; the distortion *field* must match the truth."""
    rig = synthetic_stereo_boards.rig
    w, h = rig.size
    gx, gy = np.meshgrid(np.linspace(0, w - 1, 25), np.linspace(0, h - 1, 17))
    pts = np.stack([gx, gy], -1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    for K, D, Kt, Dt in (
        (synth_calib.K1, synth_calib.D1, rig.K1, rig.D1),
        (synth_calib.K2, synth_calib.D2, rig.K2, rig.D2),
    ):
        est = undistort_points(pts, K, D, None, Kt, criteria=crit)
        true = undistort_points(pts, Kt, Dt, None, Kt, criteria=crit)
        d = (est - true).reshape(-1, 2)
        # a uniform shift is a principal-point / tiny-rotation trade-off absorbed by R and T
        err = np.linalg.norm(d - d.mean(0), axis=1).reshape(gx.shape)
        # within half a pixel where the boards were; the frame's very corners extrapolate
        assert err[2:-2, 2:-2].max() < 0.5
        assert err.max() < 2.0


def test_rectification_puts_corresponding_corners_on_one_row(synth_calib, synthetic_stereo_boards):
    b = synthetic_stereo_boards
    cal = synth_calib
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    dys = []
    for lp, rp in zip(b.left, b.right):
        cl = find_board(read_image(lp), b.cols, b.rows).corners
        cr = consistent_order(
            cl, find_board(read_image(rp), b.cols, b.rows).corners, b.cols, b.rows
        )
        rl = undistort_points(cl.reshape(-1, 1, 2), cal.K1, cal.D1, cal.R1, cal.P1, criteria=crit)
        rr = undistort_points(cr.reshape(-1, 1, 2), cal.K2, cal.D2, cal.R2, cal.P2, criteria=crit)
        dys.append(np.abs(rl[:, 0, 1] - rr[:, 0, 1]))
    dy = np.concatenate(dys)
    assert dy.mean() < 0.1
    assert cal.quality["rectified_row_error_px"]["mean"] == pytest.approx(dy.mean(), abs=1e-3)
    # rectified cameras share focal length; the right one sits at -baseline along x
    assert cal.P1[0, 0] == pytest.approx(cal.P2[0, 0])
    assert cal.P2[0, 3] < 0 and cal.P2[1, 3] == pytest.approx(0, abs=1e-6)
    assert -cal.P2[0, 3] / cal.P2[0, 0] == pytest.approx(cal.baseline_mm, rel=1e-3)


def test_pair_with_board_missing_is_dropped_and_named(synthetic_stereo_boards, tmp_path):
    left, right = _copy_views(synthetic_stereo_boards, tmp_path)
    blank = np.full((1000, 1504), 128, np.uint8)
    cv2.imwrite(str(right[2]), blank)
    cv2.imwrite(str(left[5]), blank)
    cv2.imwrite(str(right[5]), blank)
    b = synthetic_stereo_boards
    cal = calibrate_stereo(left, right, b.cols, b.rows, b.square_mm)
    assert len(cal.views_used) == len(left) - 2
    assert any(
        r.startswith("left_03.jpg: board not found in the right image") for r in cal.views_rejected
    )
    assert any(
        r.startswith("left_06.jpg: board not found in both images") for r in cal.views_rejected
    )
    assert "left_03.jpg" not in cal.views_used


def test_outlier_pair_is_dropped_and_the_rest_recalibrated(synthetic_stereo_boards, tmp_path):
    """A right image from another moment (the board moved) is found but inconsistent."""
    left, right = _copy_views(synthetic_stereo_boards, tmp_path)
    shutil.copy(synthetic_stereo_boards.right[7], right[4])
    b = synthetic_stereo_boards
    cal = calibrate_stereo(left, right, b.cols, b.rows, b.square_mm)
    assert cal.views_used == [p.name for p in left if p.name != "left_05.jpg"]
    assert len(cal.views_rejected) == 1
    assert cal.views_rejected[0].startswith("left_05.jpg: per-view error")
    assert cal.rms_px < 0.1
    assert abs(cal.baseline_mm - np.linalg.norm(b.rig.T)) < 0.5


def test_too_few_pairs_is_refused_with_what_to_reshoot(synthetic_stereo_boards, tmp_path):
    left, right = _copy_views(synthetic_stereo_boards, tmp_path, n=5)
    with pytest.raises(CalibrationError, match=r"only 5 of 5 pairs .* at least 6 .* re-shoot"):
        calibrate_stereo(left, right, 9, 6, 30.0)


def test_high_rms_is_refused(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    with pytest.raises(
        CalibrationError, match=r"stereo RMS .* above the 0.001 px limit.*Worst pairs: left_"
    ):
        calibrate_stereo(b.left, b.right, b.cols, b.rows, b.square_mm, max_rms_px=0.001)


def test_different_image_sizes_are_refused(synthetic_stereo_boards, tmp_path):
    left, right = _copy_views(synthetic_stereo_boards, tmp_path, n=8)
    img = read_image(right[3])
    cv2.imwrite(str(right[3]), cv2.resize(img, (1500, 1000)))
    with pytest.raises(
        CalibrationError, match=r"right_04.jpg is 1500x1000 but left_01.jpg is 1504x1000"
    ):
        calibrate_stereo(left, right, 9, 6, 30.0)
    with pytest.raises(
        CalibrationError, match=r"left_01.jpg is 1504x1000 but the given image size is 3008x2000"
    ):
        calibrate_stereo(left[:1], right[:1], 9, 6, 30.0, image_size=(3008, 2000))


def test_mismatched_counts_and_bad_board_are_refused(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    with pytest.raises(CalibrationError, match="14 left but 13 right"):
        calibrate_stereo(b.left, b.right[:-1], 9, 6, 30.0)
    with pytest.raises(CalibrationError, match="no left calibration images"):
        calibrate_stereo([], b.right, 9, 6, 30.0)
    with pytest.raises(InputError, match="INNER corners"):
        calibrate_stereo(b.left, b.right, 1, 6, 30.0)
    with pytest.raises(InputError, match="whole inner-corner counts"):
        calibrate_stereo(b.left, b.right, 9.5, 6, 30.0)
    with pytest.raises(InputError, match="positive length"):
        calibrate_stereo(b.left, b.right, 9, 6, -3)
    with pytest.raises(InputError, match="unknown calibration model"):
        calibrate_stereo(b.left, b.right, 9, 6, 30.0, model="fisheye")


def test_board_never_found_says_check_the_board_size(tmp_path):
    blank = np.full((1000, 1504), 128, np.uint8)
    left, right = (
        [tmp_path / f"l{i}.png" for i in range(3)],
        [tmp_path / f"r{i}.png" for i in range(3)],
    )
    for p in left + right:
        cv2.imwrite(str(p), blank)
    with pytest.raises(
        CalibrationError, match=r"9x6 board was not found in any of the 3 pairs.*INNER"
    ):
        calibrate_stereo(left, right, 9, 6, 30.0)


def test_16bit_tiff_and_colour_png_give_the_same_calibration(
    synthetic_stereo_boards, synth_calib, tmp_path
):
    b = synthetic_stereo_boards
    left, right = [], []
    for lp, rp in zip(b.left, b.right):
        g = read_image(lp)
        left.append(tmp_path / (lp.stem + ".tif"))
        cv2.imwrite(str(left[-1]), (g.astype(np.uint16) * 257))
        c = cv2.cvtColor(read_image(rp), cv2.COLOR_GRAY2BGR)
        right.append(tmp_path / (rp.stem + ".png"))
        cv2.imwrite(str(right[-1]), c)
    assert read_image(left[0]).dtype == np.uint16
    cal = calibrate_stereo(left, right, b.cols, b.rows, b.square_mm)
    assert cal.views_used == [p.name for p in left]
    assert cal.rms_px == pytest.approx(synth_calib.rms_px, rel=0.05)
    assert cal.baseline_mm == pytest.approx(synth_calib.baseline_mm, abs=0.05)


def test_progress_reports_each_stage(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    calls = []
    calibrate_stereo(b.left[:7], b.right[:7], 9, 6, 30.0, lambda s, f: calls.append((s, f)))
    corners = [f for s, f in calls if s == "corners"]
    assert len(corners) == 14 and corners == sorted(corners) and corners[-1] == 1.0
    assert ("calibrate", 1.0) in calls
    assert {s for s, _ in calls} == {"corners", "calibrate"}


def test_saved_calibration_round_trips(synth_calib, tmp_path):
    p = tmp_path / "calib.json"
    synth_calib.save(p)
    back = StereoCalibration.load(p)
    assert back.id == synth_calib.id
    assert back.views_used == synth_calib.views_used
    assert back.rectify_alpha == synth_calib.rectify_alpha
    assert back.quality["rectified_row_error_px"] == synth_calib.quality["rectified_row_error_px"]
    np.testing.assert_array_equal(back.D1, synth_calib.D1)


def test_pairing_is_by_natural_sorted_name(tmp_path):
    names = ["l10.jpg", "l2.jpg", "l1.jpg"], ["r2.jpg", "r1.jpg", "r10.jpg"]
    pairs = pair_paths([tmp_path / n for n in names[0]], [tmp_path / n for n in names[1]])
    assert [(a.name, b.name) for a, b in pairs] == [
        ("l1.jpg", "r1.jpg"),
        ("l2.jpg", "r2.jpg"),
        ("l10.jpg", "r10.jpg"),
    ]


def test_reversed_corner_grid_is_put_back_in_order():
    left = np.array([[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]], np.float32) * 10
    right = left - [5, 0]
    np.testing.assert_array_equal(consistent_order(left, right[::-1], 3, 2), right)
    np.testing.assert_array_equal(consistent_order(left, right, 3, 2), right)


def test_find_board_on_a_full_size_frame_refines_at_full_resolution(synthetic_stereo_boards):
    """A 2x upscaled (3008x2000) view: coarse search on a smaller copy, corners still sub-pixel."""
    b = synthetic_stereo_boards
    img = read_image(b.left[0])
    big = cv2.resize(img, (3008, 2000), interpolation=cv2.INTER_CUBIC)
    small = find_board(img, 9, 6).corners
    full = find_board(big, 9, 6)
    assert full.image_size == (3008, 2000)
    # pixel centres: full = 2 * small + 0.5
    assert np.abs(full.corners - (2 * small + 0.5)).max() < 0.15
