"""``bctscan assess`` end to end on a synthetic capture folder."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from bctscan.assess import vertex_normals
from bctscan.cli import main
from bctscan.report import export_mesh
from tests.fixtures_assess import render_silhouette, side_camera, torso_mesh


@pytest.fixture(scope="module")
def capture(tmp_path_factory, synth_truth):
    d = tmp_path_factory.mktemp("cap")
    (d / "truth").mkdir()
    t = synth_truth
    eye, z = np.eye(3), np.zeros(5)
    np.savez(
        d / "truth" / "truth.npz",
        vertices=t.vertices,
        faces=t.faces.astype(np.int32),
        face_roi=t.face_roi,
        visible=t.visible,
        points=t.points,
        K1=eye,
        D1=z,
        K2=eye,
        D2=z,
        R=eye,
        T=np.array([-300.0, 0, 0]),
        side_K=t.side_K,
        side_R=t.side_R,
        side_T=t.side_T,
        side_D=z,
    )
    K, R, T, size = side_camera()
    cv2.imwrite(
        str(d / "side.jpg"), render_silhouette(t.vertices, t.faces, K, R, T, size, noise=2.0)
    )
    v, f, _ = torso_mesh(161, 120, front_only=True)
    mesh = d / "mesh.ply"
    export_mesh(mesh, v + 0.1 * vertex_normals(v, f), f)
    return d, mesh


def test_table_output(capture, capsys):
    d, mesh = capture
    assert main(["assess", str(mesh), "--truth", str(d)]) == 0
    out = capsys.readouterr().out
    assert "mean" in out and "coverage" in out and "contour error vs side image" in out


def test_json_and_plots(capture, capsys, tmp_path):
    d, mesh = capture
    rc = main(
        [
            "assess",
            str(mesh),
            "--truth",
            str(d),
            "--json",
            "--plots",
            str(tmp_path / "p"),
            "--targets",
            "light",
        ]
    )
    res = json.loads(capsys.readouterr().out)
    assert rc == 0 and res["targets"]["met"], res.get("targets")
    assert res["mean"] == pytest.approx(0.1, abs=0.03) and res["n_gross"] == 0
    assert set(res["contour"]) == {"reference mesh", "side image"}
    assert res["contour"]["reference mesh"]["max_roi"] < 0.5
    for name in ("contour_error.png", "error_histogram.png", "error_map.png", "report.pdf"):
        assert (tmp_path / "p" / name).stat().st_size > 1000


def test_the_numbers_are_the_app_s_surface_check(capture, capsys):
    from bctscan.assess import check_surface
    from bctscan.cli.assess import load_mesh
    from bctscan.sim import load_truth

    d, mesh = capture
    assert main(["assess", str(mesh), "--truth", str(d), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    v, f = load_mesh(mesh)
    app = check_surface(v, f, truth=load_truth(d), contour=False).accuracy.as_dict()
    for k in ("mean", "p95", "max", "coverage", "mean_roi", "n_gross"):
        assert res[k] == app[k], k
    # a subsample (--max-vertices) is a quicker look with its own numbers, said so in the output
    assert main(["assess", str(mesh), "--truth", str(d), "--json", "--max-vertices", "500"]) == 0
    quick = json.loads(capsys.readouterr().out)
    assert quick["n_evaluated"] <= 500 < res["n_evaluated"] and quick["subsample_step"] > 1


def test_missed_targets_exit_1(capture, capsys, tmp_path):
    d, _ = capture
    v, f, _ = torso_mesh(161, 120, front_only=True)
    bad = tmp_path / "bad.stl"
    export_mesh(bad, v + 0.6 * vertex_normals(v, f), f)
    assert main(["assess", str(bad), "--truth", str(d), "--targets", "light"]) == 1
    assert "NOT met" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["missing", "empty", "garbage", "suffix", "notruth"])
def test_bad_input_one_line_exit_2(capture, capsys, tmp_path, case):
    d, mesh = capture
    truth = str(d)
    if case == "missing":
        m = tmp_path / "nope.ply"
    elif case == "empty":
        m = tmp_path / "e.ply"
        m.write_bytes(b"")
    elif case == "garbage":
        m = tmp_path / "g.ply"
        m.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n" + b"\x00" * 7)
    elif case == "suffix":
        m = tmp_path / "m.txt"
        m.write_text("x")
    else:
        m, truth = mesh, str(tmp_path)
    assert main(["assess", str(m), "--truth", truth]) == 3
    err = capsys.readouterr().err.strip()
    assert err.startswith("bctscan assess: error:") and "\n" not in err
