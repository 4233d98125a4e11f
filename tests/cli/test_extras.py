"""Optional parts: a feature whose extra is missing says so in one line; the core does not
need them. The missing packages are simulated at the import boundary (``sys.modules`` entry
set to None makes ``import`` fail exactly as for an absent package)."""

from __future__ import annotations

import importlib.util
import sys

import pytest

from bctscan.cli import main
from bctscan.errors import MissingExtraError


def test_gui_without_the_gui_extra_names_it(monkeypatch, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "PySide6" else real(n, *a)
    )
    assert main(["gui", "--startup-check"]) != 0
    err = capsys.readouterr().err.strip()
    assert "bctscan[gui]" in err and "PySide6" in err and len(err.splitlines()) == 1


def test_rendering_without_the_ray_tracer_names_the_extra_and_truth_still_reads(
    monkeypatch, tmp_path
):
    from bctscan.sim import load_truth, matrix_cases, named_scene, simulate, true_calibration

    capture = tmp_path / "capture"
    simulate(
        named_scene("default"), capture, scale=0.25, calibration=False
    )  # rendered while it can
    monkeypatch.setitem(sys.modules, "trimesh.ray.ray_pyembree", None)
    monkeypatch.delitem(sys.modules, "bctscan.sim._render", raising=False)
    monkeypatch.delitem(sys.modules, "bctscan.sim._simulate", raising=False)
    with pytest.raises(MissingExtraError, match=r"bctscan\[sim\]"):
        from bctscan.sim import World  # noqa: F401
    # what does not render keeps working: the matrix's scenes, a capture's truth and calibration
    assert len(matrix_cases()) >= 35
    assert load_truth(capture).vertices.shape[1] == 3
    assert tuple(true_calibration(capture).image_size) == (752, 500)


def test_dask_batch_without_the_dask_extra_names_it(monkeypatch):
    from bctscan.batch._run import run_dask

    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(MissingExtraError, match=r"bctscan\[dask\]"):
        run_dask([], None)
