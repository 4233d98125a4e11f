"""Accuracy against the virtual rig's ground truth, calibration ESTIMATED from the
rendered chessboards (never the true parameters). Error = point-to-triangle distance of every
vertex to the true surface; coverage = visible true surface with a vertex within 3 mm.

Run: ``.venv/bin/python -m pytest -q -p no:cacheprovider -m slow tests/recon/test_accuracy.py``
(the full-size scenes take minutes to render the first time; they are cached).
"""

from __future__ import annotations

import pytest

from bctscan.assess import HARD_SCENE_TARGETS, LIGHT_SKIN_TARGETS, surface_accuracy
from bctscan.recon import reconstruct_files
from bctscan.sim import load_truth

pytestmark = pytest.mark.slow


def _run(capture, calib):
    rec = reconstruct_files(capture / "left.jpg", capture / "right.jpg", calib)
    rep = surface_accuracy(rec.vertices, load_truth(capture))
    print(f"\n{capture}:\n{rep.format()}\nqa: {rec.qa}\ntimings: {rec.timings}")
    return rec, rep


def test_light_skin_scene(sim_default, calib_default):
    _, rep = _run(sim_default, calib_default)
    assert rep.meets(LIGHT_SKIN_TARGETS), rep.failures(LIGHT_SKIN_TARGETS)


def test_hard_scene(sim_hard):
    from tests.fixtures_calib import calibrate_capture

    _, rep = _run(sim_hard, calibrate_capture(sim_hard))
    assert rep.meets(HARD_SCENE_TARGETS), rep.failures(HARD_SCENE_TARGETS)


def test_small_scene_is_sane(sim_small, calib_small):
    """Half-size default scene: no gross errors, good coverage (the estimated calibration at
    this size is less exact, so the mean is looser)."""
    _, rep = _run(sim_small, calib_small)
    assert rep.n_gross == 0
    assert rep.coverage > 0.85
