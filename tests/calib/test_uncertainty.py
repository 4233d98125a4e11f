"""Parameter standard deviations: reported, saved, consistent with re-sampling, and a
calibration the views do not determine is refused whatever ``--min-views`` says."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from bctscan.calib import StereoCalibration, find_board, solve_stereo
from bctscan.calib._stereo import consistent_order
from bctscan.cli import main
from bctscan.errors import BctscanError, CalibrationError
from bctscan.io import read_image
from tests.fixtures_calib import SyntheticRig, render_stereo_boards

REFUSED = BctscanError.exit_code  # what the command line returns for a refused input


def _corners(left, right, cols=9, rows=6):
    views = []
    for lp, rp in zip(left, right):
        bl, br = find_board(read_image(lp), cols, rows), find_board(read_image(rp), cols, rows)
        if bl is not None and br is not None:
            views.append(
                (lp.name, bl.corners, consistent_order(bl.corners, br.corners, cols, rows))
            )
    return views


@pytest.fixture(scope="module")
def real_pairs(shared_data):
    d = shared_data / "opencv-stereo-chessboard"
    left, right = sorted(d.glob("left*.jpg")), sorted(d.glob("right*.jpg"))
    if len(left) != 13 or len(right) != 13:
        pytest.skip(f"{d} does not hold the 13 classic pairs")
    return left, right


@pytest.fixture(scope="module")
def synthetic_views(synthetic_stereo_boards):
    b = synthetic_stereo_boards
    return _corners(b.left, b.right), b


def test_one_real_pair_is_refused_by_the_cli_even_with_min_views_1(real_pairs, tmp_path, capsys):
    left, right = real_pairs
    out = tmp_path / "calib.json"
    rc = main(
        [
            "calibrate",
            "--left",
            str(left[0]),
            "--right",
            str(right[0]),
            "--board",
            "9x6",
            "--square",
            "25",
            "--min-views",
            "1",
            "-o",
            str(out),
            "--also-opencv",
            str(tmp_path / "c.yml"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == REFUSED
    assert err.count("\n") == 1 and err.startswith(
        "bctscan calibrate: error: the 1 pair(s) do not determine"
    )
    assert "left focal length std" in err and "baseline std" in err
    assert "shoot more pairs" in err and "tilt the board" in err and "corners" in err
    assert list(tmp_path.iterdir()) == []


def test_full_real_set_passes_and_reports_its_deviations(real_pairs, tmp_path, capsys):
    left, right = real_pairs
    out = tmp_path / "calib.json"
    d = left[0].parent
    rc = main(
        [
            "calibrate",
            "--left",
            str(d / "left*.jpg"),
            "--right",
            str(d / "right*.jpg"),
            "--board",
            "9x6",
            "--square",
            "25",
            "-o",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "standard deviations:" in text and "  left: fx " in text and "  baseline " in text
    cal = StereoCalibration.load(out)
    u = cal.uncertainty
    for name, K in (("left", cal.K1), ("right", cal.K2)):
        assert 0 < u[name]["fx"] / K[0, 0] < 0.003  # 0.35 px of 534 px measured
        assert 0 < u[name]["cx"] < 2.0
        assert u[name]["k1"] > 0
    assert 0 < u["baseline_mm"] / cal.baseline_mm < 0.003
    assert all(0 < v < 0.5 for v in u["rotation_deg"])
    assert json.loads(out.read_text())["uncertainty"]["left"]["fx"] == pytest.approx(
        u["left"]["fx"]
    )


def test_two_nearly_square_on_views_are_refused(tmp_path):
    """Two views held almost square to the cameras leave focal length and distance entangled."""
    b = render_stereo_boards(
        tmp_path, SyntheticRig.default(0.5), n_views=2, max_tilt_deg=3.0, seed=4
    )
    views = _corners(b.left, b.right)
    assert len(views) == 2
    with pytest.raises(
        CalibrationError,
        match=r"the 2 pair\(s\) do not determine the calibration \(.*focal length std",
    ):
        solve_stereo(views, 9, 6, 30.0, b.rig.size, min_views=1)


def test_one_rendered_view_is_refused(synthetic_views):
    views, b = synthetic_views
    with pytest.raises(CalibrationError, match="do not determine"):
        solve_stereo(views[:1], 9, 6, 30.0, b.rig.size, min_views=1)


def test_reported_deviation_matches_bootstrap_scatter_and_true_error(synthetic_views):
    """Rough check: views re-drawn with replacement scatter as much as the Jacobian says."""
    views, b = synthetic_views
    cal = solve_stereo(views, 9, 6, 30.0, b.rig.size, min_views=1)
    u = cal.uncertainty
    rng = np.random.default_rng(1)
    fx, cx, base = [], [], []
    for _ in range(16):
        idx = rng.integers(0, len(views), len(views))
        vs = [(f"{views[i][0]}#{j}",) + views[i][1:] for j, i in enumerate(idx)]
        c = solve_stereo(vs, 9, 6, 30.0, b.rig.size, min_views=1, require_determined=False)
        fx.append(c.K1[0, 0])
        cx.append(c.K1[0, 2])
        base.append(c.baseline_mm)
    for scatter, reported in (
        (np.std(fx, ddof=1), u["left"]["fx"]),
        (np.std(cx, ddof=1), u["left"]["cx"]),
        (np.std(base, ddof=1), u["baseline_mm"]),
    ):
        assert 0.4 < scatter / reported < 2.5, (scatter, reported)
    # and the true error is of the size the deviation says
    assert abs(cal.K1[0, 0] - b.rig.K1[0, 0]) < 4 * u["left"]["fx"]
    assert abs(cal.baseline_mm - np.linalg.norm(b.rig.T)) < 4 * u["baseline_mm"] + 0.05


def test_old_file_without_deviations_loads_and_unconstrained_is_null(tmp_path, synthetic_views):
    views, b = synthetic_views
    cal = solve_stereo(views, 9, 6, 30.0, b.rig.size)
    d = cal.to_dict()
    d.pop("uncertainty")
    p = tmp_path / "old.json"
    p.write_text(json.dumps(d))
    old = StereoCalibration.load(p)
    assert old.uncertainty == {} and old.id == cal.id
    # a preview calibration from one view keeps unconstrained deviations as JSON null
    one = solve_stereo(views[:1], 9, 6, 30.0, b.rig.size, min_views=1, require_determined=False)
    p2 = tmp_path / "one.json"
    one.save(p2)
    assert json.loads(p2.read_text())["uncertainty"]["left"]["fx"] is None
    assert StereoCalibration.load(p2).uncertainty["left"]["fx"] is None


def test_real_pairs_bootstrap_scatter_is_within_a_few_reported_deviations(real_pairs):
    """On real webcam pairs corner errors are correlated within a view, so re-drawn views
    scatter more than the Jacobian says (1.7-3.4x measured): the deviations are a lower bound,
    but of the right order."""
    views = _corners(*real_pairs)
    cal = solve_stereo(views, 9, 6, 25.0, (640, 480))
    u = cal.uncertainty
    rng = np.random.default_rng(0)
    fx, base = [], []
    for _ in range(12):
        idx = rng.integers(0, len(views), len(views))
        vs = [(f"{views[i][0]}#{j}",) + views[i][1:] for j, i in enumerate(idx)]
        c = solve_stereo(
            vs, 9, 6, 25.0, (640, 480), min_views=1, require_determined=False, max_rms_px=10
        )
        fx.append(c.K1[0, 0])
        base.append(c.baseline_mm)
    for scatter, reported in (
        (np.std(fx, ddof=1), u["left"]["fx"]),
        (np.std(base, ddof=1), u["baseline_mm"]),
    ):
        assert 0.7 < scatter / reported < 6.0, (scatter, reported)


def test_left_intrinsics_deviations_agree_with_opencv_mono_calibration(real_pairs):
    """``cv2.calibrateCameraExtended`` on the left images alone: the stereo fit, which adds the
    right images with shared board poses, may only be a little tighter (0.35 vs 0.46 px on fx)."""
    from bctscan.calib import board_object_points

    views = _corners(*real_pairs)
    cal = solve_stereo(views, 9, 6, 25.0, (640, 480))
    obj = [board_object_points(9, 6, 25.0)] * len(views)
    ipl = [v[1].reshape(-1, 1, 2) for v in views]
    std = cv2.calibrateCameraExtended(obj, ipl, (640, 480), None, None)[5].ravel()
    for i, name in enumerate(("fx", "fy", "cx", "cy", "k1")):
        assert 0.5 < cal.uncertainty["left"][name] / std[i] < 1.2, (
            name,
            cal.uncertainty["left"][name],
            std[i],
        )
