"""``bctscan calibrate``: output, summary, and one-line refusals that leave no file."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from bctscan.calib import StereoCalibration
from bctscan.cli import main
from bctscan.errors import BctscanError

REFUSED = BctscanError.exit_code  # what the command line returns for a refused input


@pytest.fixture(scope="module")
def views(synthetic_stereo_boards, tmp_path_factory):
    """The synthetic views, the 3rd pair's right image blanked (board not found)."""
    d = tmp_path_factory.mktemp("cli_views")
    for p in synthetic_stereo_boards.left + synthetic_stereo_boards.right:
        shutil.copy(p, d / p.name)
    cv2.imwrite(str(d / "right_03.jpg"), np.full((1000, 1504), 120, np.uint8))
    (d / "board.json").write_text('{"cols": 9, "rows": 6, "square_mm": 30}')
    return d


def test_json_output_and_file(views, tmp_path, capsys):
    out = tmp_path / "calib.json"
    rc = main(
        [
            "calibrate",
            "--left",
            str(views / "left_*.jpg"),
            "--right",
            str(views / "right_*.jpg"),
            "--board",
            "9x6",
            "--square",
            "30",
            "-o",
            str(out),
            "--json",
        ]
    )
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    doc = json.loads(captured.out)  # exactly one JSON object on stdout
    assert doc["rms_px"] < 0.1
    assert len(doc["views_used"]) == 13 and "left_03.jpg" not in doc["views_used"]
    assert doc["views_rejected"] == [
        "left_03.jpg: board not found in the right image (right_03.jpg)"
    ]
    cal = StereoCalibration.load(out)
    assert cal.id == doc["id"] and cal.rms_px == pytest.approx(doc["rms_px"])
    assert doc["baseline_mm"] == pytest.approx(400.0, abs=1.0)


def test_human_summary_names_dropped_views(views, tmp_path, capsys):
    out = tmp_path / "calib.json"
    rc = main(
        [
            "calibrate",
            "--left",
            str(views / "left_0*.jpg"),
            "--right",
            str(views / "right_0*.jpg"),
            "--board",
            "9X6",
            "--square",
            "30",
            "-o",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert text.startswith(f"wrote {out}: stereo RMS ")
    assert "from 8 pairs (1504x1000)" in text
    assert "dropped 1 pair(s):" in text and "left_03.jpg: board not found" in text


@pytest.mark.parametrize(
    "args, words",
    [
        (["--board", "9by6"], "is not COLSxROWS"),
        (["--board", "1x6"], "at least 2 inner corners"),
        (["--square", "0"], "positive length"),
        (["--left", "NOWHERE/left_*.jpg"], "matches no files"),
        (["--right", "{views}/*.json"], "matches no"),
        (["--output", "{tmp}/calib.yaml"], "name it *.json"),
        (["--min-views", "20"], "at least 20 are needed"),
        (["--max-rms", "0.001"], "above the 0.001 px limit"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_no_file(views, tmp_path, capsys, args, words):
    out = tmp_path / "calib.json"
    base = {
        "--left": str(views / "left_*.jpg"),
        "--right": str(views / "right_*.jpg"),
        "--board": "9x6",
        "--square": "30",
        "--output": str(out),
    }
    for k, v in zip(args[::2], args[1::2]):
        base[k] = v.format(views=views, tmp=tmp_path)
    argv = ["calibrate"] + [x for kv in base.items() for x in kv]
    assert main(argv) == REFUSED
    err = capsys.readouterr().err
    assert words in err, err
    assert err.count("\n") == 1 and err.startswith("bctscan calibrate: error: ")
    assert list(tmp_path.iterdir()) == []


def test_board_not_found_anywhere_and_sizes_differ(tmp_path, capsys):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(3):
        cv2.imwrite(str(d / f"L{i}.png"), np.full((480, 640), 90, np.uint8))
        cv2.imwrite(str(d / f"R{i}.tif"), np.full((480, 640 if i else 600), 90, np.uint16))
    out = tmp_path / "calib.json"
    common = ["--board", "9x6", "--square", "25", "-o", str(out)]
    assert (
        main(["calibrate", "--left", str(d / "L*"), "--right", str(d / "R*"), *common]) == REFUSED
    )
    assert "R0.tif is 600x480 but L0.png is 640x480" in capsys.readouterr().err
    (d / "R0.tif").unlink()
    (d / "L0.png").unlink()
    assert (
        main(["calibrate", "--left", str(d / "L*"), "--right", str(d / "R*"), *common]) == REFUSED
    )
    assert "board was not found in any of the 2 pairs" in capsys.readouterr().err
    assert not out.exists()
