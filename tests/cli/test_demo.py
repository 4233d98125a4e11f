"""``bctscan demo``: the README's first command, end to end on the virtual rig."""

import json
import shutil
from pathlib import Path

import pytest

from bctscan.cli import main
from bctscan.errors import CalibrationError
from bctscan.validate import SUMMARY_SCHEMA_VERSION, calibrate_capture


def test_demo_reconstructs_and_reports_accuracy_against_truth(tmp_path, sim_small, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    # reuse the session's rendered small scene instead of rendering it again
    shutil.copytree(sim_small, out / "capture-default-seed0-x0.5")
    assert main(["demo", "--out", str(out), "--scale", "0.5", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    acc = summary["accuracy"]
    # a half-size pair is coarser than the product's 3008x2000, but must still be sub-mm on average
    assert acc["mean"] < 1.0 and acc["n_gross"] == 0 and acc["coverage"] > 0.8
    assert Path(summary["calibration"]).is_file()
    mesh = Path(summary["mesh"])
    assert mesh.is_file() and mesh.read_bytes().startswith(b"ply")
    assert {Path(p).name for p in summary["plots"]} >= {
        "error_histogram.png",
        "error_map.png",
        "report.pdf",
    }
    assert set(summary["reconstruction_stages_s"]) >= {"rectify", "triangulate"}
    # the summary file is the same numbers, stamped with its format's version
    (written,) = out.glob("summary-*.json")
    doc = json.loads(written.read_text())
    assert doc["schema_version"] == SUMMARY_SCHEMA_VERSION
    assert doc["accuracy"]["mean"] == acc["mean"]


def test_demo_text_output_names_what_it_wrote(tmp_path, sim_small, capsys):
    out = tmp_path / "demo"
    out.mkdir()
    shutil.copytree(sim_small, out / "capture-default-seed0-x0.5")
    assert main(["demo", "--out", str(out), "--scale", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "accuracy against ground truth" in text and "mesh (PLY)" in text and "coverage" in text


def test_demo_unknown_scene_is_one_line_error(tmp_path, capsys):
    assert (
        main(["demo", "--out", str(tmp_path / "d"), "--scene", "nonesuch", "--scale", "0.25"]) == 3
    )
    err = capsys.readouterr().err
    assert "nonesuch" in err and "Traceback" not in err


def test_a_capture_without_chessboard_views_is_refused_with_what_to_do(tmp_path, sim_small):
    shutil.copytree(sim_small, tmp_path / "cap", ignore=shutil.ignore_patterns("calib"))
    with pytest.raises(CalibrationError, match="has no calib/ chessboard views with a board.json"):
        calibrate_capture(tmp_path / "cap")
