"""OpenCV FileStorage YAML: written by ``calibrate --also-opencv`` and ``calib export``, read
back by ``cv2.FileStorage`` identically."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bctscan.calib import StereoCalibration, read_opencv_yaml
from bctscan.cli import main
from bctscan.errors import BctscanError

REFUSED = BctscanError.exit_code  # what the command line returns for a refused input


@pytest.fixture(scope="module")
def calibrated(synthetic_stereo_boards, tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    b = synthetic_stereo_boards
    folder = b.left[0].parent
    out, yml = d / "calib.json", d / "also.yml"
    rc = main(
        [
            "calibrate",
            "--left",
            str(folder / "left_*.jpg"),
            "--right",
            str(folder / "right_*.jpg"),
            "--board",
            "9x6",
            "--square",
            "30",
            "-o",
            str(out),
            "--also-opencv",
            str(yml),
        ]
    )
    assert rc == 0
    return StereoCalibration.load(out), out, yml


def _check_identical(cal, yml):
    fs = cv2.FileStorage(str(yml), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    assert (
        int(fs.getNode("image_width").real()),
        int(fs.getNode("image_height").real()),
    ) == cal.image_size
    for name in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        a = fs.getNode(name).mat()
        assert a is not None, name
        want = np.asarray(getattr(cal, name), np.float64)
        assert a.size == want.size, name
        assert np.array_equal(a.ravel(), want.ravel()), name  # bit for bit
    assert fs.getNode("K1").mat().shape == (3, 3) and fs.getNode("T").mat().shape == (3, 1)
    assert fs.getNode("calibration_id").string() == cal.id
    fs.release()


def test_also_opencv_reads_back_identically(calibrated):
    cal, _, yml = calibrated
    _check_identical(cal, yml)
    # the rectification is cv2.stereoRectify's for the saved cameras and alpha
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        cal.K1,
        cal.D1,
        cal.K2,
        cal.D2,
        cal.image_size,
        cal.R,
        cal.T.reshape(3, 1),
        flags=0,
        alpha=cal.rectify_alpha,
    )
    back = read_opencv_yaml(yml)
    for name, want in (("R1", R1), ("R2", R2), ("P1", P1), ("P2", P2), ("Q", Q)):
        assert np.allclose(back[name], want, atol=1e-9 * max(1.0, np.abs(want).max())), name
    assert back["image_size"] == cal.image_size and back["D1"].shape == cal.D1.shape


def test_calib_export_command(calibrated, tmp_path, capsys):
    cal, out, _ = calibrated
    yml = tmp_path / "sub" / "calib.yaml"
    assert main(["calib", "export", str(out), "-o", str(yml)]) == 0
    assert capsys.readouterr().out.startswith(
        f"wrote {yml}: OpenCV FileStorage YAML of calibration {cal.id}"
    )
    _check_identical(cal, yml)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["calib", "export", "{out}", "-o", "{tmp}/c.json"], "name it *.yml"),
        (["calib", "export", "{tmp}/none.json", "-o", "{tmp}/c.yml"], "cannot read calibration"),
        (["calib"], "say what to do with the calibration"),
    ],
)
def test_export_errors_are_one_line(calibrated, tmp_path, capsys, argv, words):
    _, out, _ = calibrated
    assert main([a.format(out=out, tmp=tmp_path) for a in argv]) == REFUSED
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert list(tmp_path.iterdir()) == []


def test_also_opencv_bad_suffix_is_refused_before_calibrating(calibrated, tmp_path, capsys):
    _, out, _ = calibrated
    rc = main(
        [
            "calibrate",
            "--left",
            "x",
            "--right",
            "y",
            "--board",
            "9x6",
            "--square",
            "30",
            "-o",
            str(tmp_path / "c.json"),
            "--also-opencv",
            str(tmp_path / "c.xml"),
        ]
    )
    assert rc == REFUSED
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--also-opencv" in err and "name it *.yml" in err
    assert list(tmp_path.iterdir()) == []
