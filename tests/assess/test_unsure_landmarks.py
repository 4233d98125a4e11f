"""Landmarks the scan did not show are called estimates, and so is every distance ending on
one (fast: the virtual torso, no render)."""

from __future__ import annotations

import dataclasses
import json

import pytest

from bctscan.assess import detect_landmarks, measure_torso
from bctscan.assess._landmark_set import UNSURE_BELOW
from bctscan.sim import named_scene
from tests.virtual_torso import camera_torso


@pytest.fixture(scope="module")
def torso():
    v, f, _, _ = camera_torso(named_scene("default"), n_around=220, n_rows=130)
    return v, f, detect_landmarks(v, f)


def _with_fold_hidden(lm):
    conf = dict(lm.confidence, imf_left=0.4)  # what the detector gives a hidden fold
    return dataclasses.replace(lm, confidence=conf)


def test_a_seen_fold_is_not_unsure(torso):
    v, f, lm = torso
    assert lm.unsure == {}
    m = measure_torso(v, f, lm)
    assert m.estimated_distances == []
    assert "unsure" not in m.format()


def test_a_hidden_fold_marks_its_distances(torso):
    v, f, lm = torso
    hidden = _with_fold_hidden(lm)
    assert hidden.confidence["imf_left"] < UNSURE_BELOW
    assert list(hidden.unsure) == ["imf_left"]
    assert "hidden under the breast" in hidden.unsure["imf_left"]
    m = measure_torso(v, f, hidden)
    assert m.estimated_distances == ["nipple_to_fold.left", "nipple_to_fold_surface.left"]
    d = json.loads(json.dumps(m.as_dict()))
    assert d["unsure_landmarks"] == {"imf_left": hidden.unsure["imf_left"]}
    assert d["estimated_distances"] == m.estimated_distances
    text = m.format()
    fold_row = next(r for r in text.splitlines() if r.startswith("nipple to fold"))
    assert fold_row.count("*") == 1  # the left value only
    assert "* imf_left is unsure" in text and "place it by hand" in text


def test_an_unsure_nipple_marks_its_distances_and_the_pbra(torso):
    v, f, lm = torso
    unsure = dataclasses.replace(lm, confidence=dict(lm.confidence, nipple_right=0.35))
    m = measure_torso(v, f, unsure)
    est = m.estimated_distances
    assert "pbra" in est and "sternal_notch_to_nipple.right" in est
    assert not any(e.endswith(".left") for e in est)  # the left nipple's distances stand
    bra_row = next(r for r in m.format().splitlines() if r.startswith("BRA"))
    assert bra_row.endswith("*")
    # a hidden fold alone leaves the pBRA (nipples and notch) as measured
    assert "pbra" not in measure_torso(v, f, _with_fold_hidden(lm)).estimated_distances


def test_a_point_placed_by_hand_is_never_unsure(torso):
    v, f, lm = torso
    hidden = _with_fold_hidden(lm)
    placed = hidden.with_overrides({"imf_left": hidden["imf_left"].tolist()})
    assert placed.source["imf_left"] == "manual" and placed.unsure == {}


def test_the_visit_report_marks_estimates(torso):
    from bctscan.report._visit import _measure_rows

    v, f, lm = torso
    m = measure_torso(v, f, _with_fold_hidden(lm))
    rows = {r[0]: r[1:] for r in _measure_rows(m, 2.0)}
    right, left = rows["nipple – fold (mm)"]
    assert left.startswith("≈") and left.endswith("*")
    assert "*" not in right
    assert "*" not in rows["notch – nipple (mm)"][1]


def test_the_page_and_the_panel_name_what_the_scan_did_not_show():
    from bctscan.assess import not_seen_phrase

    words = {"imf_left": "left fold", "imf_right": "right fold", "nipple_left": "left nipple"}
    assert not_seen_phrase(["imf_left", "imf_right"], words) == (
        "left fold, right fold not seen in this scan (hidden under the breast)"
    )
    # a nipple is not under the breast: no reason given for the lot
    assert not_seen_phrase(["nipple_left", "imf_left"], words) == (
        "left nipple, left fold not seen in this scan"
    )
