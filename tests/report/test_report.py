"""Plots, the PDF report and mesh exports: written, valid, atomic."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
import trimesh

from bctscan.assess import LIGHT_SKIN_TARGETS, contour_error, surface_accuracy, vertex_normals
from bctscan.errors import InputError
from bctscan.report import (
    export_mesh,
    plot_contour_error,
    plot_error_histogram,
    plot_error_map,
    write_report_pdf,
)
from tests.fixtures_assess import torso_mesh


@pytest.fixture(scope="module")
def case(synth_truth):
    v, f, _ = torso_mesh(161, 120, front_only=True)
    vn = vertex_normals(v, f)
    rng = np.random.default_rng(0)
    v = v + vn * (0.15 + 0.05 * rng.standard_normal(len(v)))[:, None]
    rep = surface_accuracy(v, synth_truth)
    ce = contour_error(v, f, synth_truth, reference=synth_truth)
    return v, f, rep, ce


def _png_size(path):
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None, f"{path} does not decode"
    return img.shape[1], img.shape[0]


def test_plots_are_written_and_decode(tmp_path, case):
    v, f, rep, ce = case
    plot_contour_error([ce, ce], tmp_path / "contour.png", labels=["a", "b"])
    assert _png_size(tmp_path / "contour.png") == (960, 540)  # 8 x 4.5 in at 120 dpi
    plot_error_histogram(rep, tmp_path / "hist.png")
    assert _png_size(tmp_path / "hist.png") == (840, 504)
    fig = plot_error_map(v, f, rep.errors, tmp_path / "map.png")
    w, h = fig.get_size_inches() * fig.dpi
    assert _png_size(tmp_path / "map.png") == (round(w), round(h))
    # a big mesh goes the binned way; a signed map is fine too
    plot_error_map(
        v, None, rep.errors - 0.15, tmp_path / "map_signed.png", signed=True, label="change (mm)"
    )
    assert _png_size(tmp_path / "map_signed.png")[0] > 0
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]


def test_figure_text_has_units_and_titles(case):
    _, _, rep, ce = case
    ax = plot_contour_error(ce).axes[0]
    assert "mm" in ax.get_xlabel() and "mm" in ax.get_ylabel() and ax.get_title()
    assert any("ROI" in t.get_text() for t in ax.get_legend().get_texts())
    ax = plot_error_histogram(rep).axes[0]
    assert "mm" in ax.get_xlabel() and ax.get_legend() is not None


def test_pdf_report(tmp_path, case):
    v, f, rep, ce = case
    p = write_report_pdf(
        tmp_path / "r.pdf",
        accuracy=rep,
        contours=ce,
        vertices=v,
        faces=f,
        meta={"capture": "synthetic"},
        targets=[LIGHT_SKIN_TARGETS],
    )
    data = p.read_bytes()
    assert data.startswith(b"%PDF") and data.rstrip().endswith(b"%%EOF") and len(data) > 10_000
    assert (
        data.count(b"/Type /Page\n") + data.count(b"/Type /Page ") + data.count(b"/Type/Page") >= 1
    )


@pytest.mark.parametrize("suffix", [".ply", ".stl", ".obj"])
def test_exports_round_trip(tmp_path, case, suffix):
    v, f, _, _ = case
    p = export_mesh(tmp_path / f"m{suffix}", v, f)
    assert p.stat().st_size > 0
    m = trimesh.load(str(p), process=False)
    if suffix == ".stl":  # STL stores triangles: vertices repeat per face
        assert len(m.faces) == len(f)
        np.testing.assert_allclose(m.triangles, v[f], atol=1e-3)  # float32 in STL
    else:
        assert len(m.vertices) == len(v) and len(m.faces) == len(f)
        np.testing.assert_allclose(m.vertices, v, atol=1e-6 if suffix == ".ply" else 1e-4)
    if suffix == ".ply":
        assert b"binary_little_endian" in p.read_bytes()[:200]


def test_failed_export_leaves_nothing(tmp_path, monkeypatch, case):
    v, f, _, _ = case
    target = tmp_path / "m.ply"
    with pytest.raises(InputError):
        export_mesh(target, v, np.array([[0, 1, len(v) + 5]]))
    with pytest.raises(InputError, match="suffix|use a"):
        export_mesh(tmp_path / "m.xyz", v, f)

    import bctscan.io

    real_fsync = os.fsync

    def failing_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bctscan.io.os, "fsync", failing_fsync)
    with pytest.raises(OSError):
        export_mesh(target, v, f)
    with pytest.raises(OSError):
        plot_error_histogram(np.abs(np.random.default_rng(0).normal(size=100)), tmp_path / "h.png")
    monkeypatch.setattr(bctscan.io.os, "fsync", real_fsync)
    assert os.listdir(tmp_path) == []
    # an existing good file survives a failed overwrite
    export_mesh(target, v, f)
    before = target.read_bytes()
    monkeypatch.setattr(bctscan.io.os, "fsync", failing_fsync)
    with pytest.raises(OSError):
        export_mesh(target, v + 1.0, f)
    assert target.read_bytes() == before and os.listdir(tmp_path) == ["m.ply"]


def test_bad_plot_input(tmp_path):
    with pytest.raises(InputError, match="no errors"):
        plot_error_histogram(np.array([np.nan]))
    with pytest.raises(InputError):
        plot_error_map(np.zeros((3, 3)), None, np.zeros(4))
    with pytest.raises(InputError, match="png"):
        plot_error_histogram(np.ones(10), tmp_path / "x.jpg")
