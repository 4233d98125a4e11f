"""A visit's landmarks in their tables: one row per point (x, y, z mm, auto/manual,
confidence, who placed it and when), the document the caller saved handed back unchanged,
bad sets refused before anything is written, and a purge takes them with the visit."""

from __future__ import annotations

import copy

import pytest
from sqlalchemy import func, select

from bctscan.errors import InputError, StoreError
from bctscan.store._models import LandmarkRow, LandmarkSetRow
from tests.store.store_helpers import PASSWORD, fake_shot
from tests.store.test_save_scan import _landmark_doc


def _rows(study, visit_id):
    q = select(LandmarkRow).where(LandmarkRow.visit_id == visit_id).order_by(LandmarkRow.name)
    return study._tx(lambda s: list(s.scalars(q)), write=False)


@pytest.fixture
def scan(study, profile):
    """A visit with a capture and a stored surface, the nurse logged in."""
    study.login("nurse", PASSWORD)
    v = study.add_visit(study.find_or_create_patient("LM-1"), "post-op")
    r = study.add_reconstruction(study.add_capture(v, fake_shot(5), profile), b"ply", params={})
    return v, r


def test_saved_landmarks_are_rows_and_come_back_as_saved(study, scan):
    v, r = scan
    doc = _landmark_doc()
    rec = study.save_visit_landmarks(v, doc, reconstruction=r)
    assert rec["placed_by"] == "nurse" and rec["reconstruction_id"] == r.id
    assert study.visit_landmarks(v) == rec and rec["landmarks"] == doc
    rows = _rows(study, v.id)
    assert [x.name for x in rows] == sorted([*doc["landmarks"], "midline"])
    notch = next(x for x in rows if x.name == "sternal_notch")
    assert (notch.x_mm, notch.y_mm, notch.z_mm) == tuple(
        doc["landmarks"]["sternal_notch"]["position_mm"]
    )
    assert (notch.method, notch.confidence, notch.normal_x) == ("manual", 0.5, None)
    mid = next(x for x in rows if x.name == "midline")
    assert (mid.normal_x, mid.normal_y, mid.normal_z, mid.method) == (1.0, 0.0, 0.0, "auto")
    assert {x.placed_by for x in rows} == {study.operator.id}

    study.login("admin", PASSWORD)  # moved again by someone else: the set is replaced
    moved = copy.deepcopy(doc)
    moved["landmarks"]["imf_left"]["position_mm"] = [1.0, 2.0, 3.0]
    del moved["midline"]
    again = study.save_visit_landmarks(v, moved, reconstruction=r.id)
    assert study.visit_landmarks(v) == again and again["placed_by"] == "admin"
    assert [x.name for x in _rows(study, v.id)] == sorted(moved["landmarks"])
    n_sets = study._tx(
        lambda s: s.scalar(select(func.count()).select_from(LandmarkSetRow)), write=False
    )
    assert n_sets == 1


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["landmarks"]["imf_left"].update(position_mm=[1.0, 2.0]), "three numbers"),
        (lambda d: d["landmarks"]["imf_left"].update(position_mm=[1.0, "x", 2]), "three numbers"),
        (lambda d: d["landmarks"]["imf_left"].update(position_mm=[1, 2, float("nan")]), "finite"),
        (lambda d: d["landmarks"]["imf_left"].update(source="guessed"), "neither 'auto'"),
        (lambda d: d["midline"].update(normal=None), "midline normal"),
        (lambda d: d.update(landmarks=[1, 2]), "Landmarks.as_dict"),
    ],
)
def test_a_bad_set_is_refused_and_nothing_is_written(study, scan, change, message):
    v, r = scan
    study.save_visit_landmarks(v, _landmark_doc(), reconstruction=r)
    before = study.visit_landmarks(v)
    bad = _landmark_doc()
    change(bad)
    with pytest.raises(InputError, match=message):
        study.save_visit_landmarks(v, bad, reconstruction=r)
    assert study.visit_landmarks(v) == before


def test_landmarks_on_a_surface_not_in_the_study_are_refused(study, scan):
    v, _ = scan
    with pytest.raises(StoreError, match="reconstruction nope is not in study"):
        study.save_visit_landmarks(v, _landmark_doc(), reconstruction="nope")
    assert study.visit_landmarks(v) is None and _rows(study, v.id) == []


def test_a_purge_takes_the_visits_landmarks_with_it(study, scan):
    v, r = scan
    study.save_visit_landmarks(v, _landmark_doc(), reconstruction=r)
    study.login("admin", PASSWORD)
    study.purge_patient("LM-1", reason="consent withdrawn")
    assert _rows(study, v.id) == []
    assert study._tx(lambda s: s.get(LandmarkSetRow, v.id), write=False) is None
    assert study.verify().ok
