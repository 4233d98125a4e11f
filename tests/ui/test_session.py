"""The capture session's state machine, without Qt (``ui.session`` is plain Python)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass

import pytest

from bctscan_ui.session import (
    CLEARED,
    POSITIONING,
    PROCESSING,
    QA,
    RESULT,
    SAVED,
    STORED,
    VISIT,
    Session,
    SessionError,
)


@dataclass(frozen=True)
class P:
    study_id: str


@dataclass(frozen=True)
class V:
    id: str
    label: str


def test_the_session_module_does_not_import_qt():
    code = "import sys, ui.session; print(any(m.startswith('PySide6') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def _to_result(s: Session, patient, visit, shot="pictures"):
    s.choose_patient(patient)
    s.choose_visit(patient, visit)
    scan = s.captured(shot)
    s.checked()
    s.processing()
    s.processed(scan, object())
    return scan


def test_two_patients_one_after_the_other_each_scan_saves_under_its_own_patient():
    seen = []
    s = Session(lambda sess: seen.append((sess.state, sess.header())))
    a, b = P("BCT-0001"), P("BCT-0002")
    scan_a = _to_result(s, a, V("v1", "Pre-op 2026-12-01"))
    assert s.state == RESULT and s.header() == "Patient BCT-0001 · Pre-op 2026-12-01"
    patient, visit, scan = s.save_target()
    assert patient is a and scan is scan_a
    s.saved(scan, "record-a")
    assert s.state == SAVED
    s.clear()
    assert s.state == CLEARED and s.patient is None and s.shot is None
    assert s.header() == "No patient chosen"
    scan_b = _to_result(s, b, V("v2", "Post-op 2026-12-15"), shot="other pictures")
    patient, visit, scan = s.save_target()
    assert patient is b and visit.id == "v2" and scan is scan_b and scan.number != scan_a.number
    assert scan.patient_id == "BCT-0002"
    # the header followed the session all the way
    assert ("visit", "Patient BCT-0002") in seen
    assert seen[-1] == (RESULT, "Patient BCT-0002 · Post-op 2026-12-15")


def test_a_scan_of_the_first_patient_can_never_be_saved_under_the_second():
    s = Session()
    a, b = P("BCT-0001"), P("BCT-0002")
    scan_a = _to_result(s, a, V("v1", "Pre-op"))
    # someone swaps the patient behind the session's back: the target is refused
    s.patient = b
    with pytest.raises(SessionError, match="BCT-0001"):
        s.save_target()
    s.patient = a
    s.clear()
    _to_result(s, b, V("v2", "Pre-op"))
    with pytest.raises(SessionError):
        s.saved(scan_a, "late save of the first scan")  # a stale save of the earlier scan
    with pytest.raises(SessionError):
        s.processed(scan_a, object())


def test_steps_out_of_order_are_refused():
    s = Session()
    with pytest.raises(SessionError):
        s.captured("pictures")  # no patient, no visit
    s.choose_patient(P("X1"))
    assert s.state == VISIT
    with pytest.raises(SessionError):
        s.choose_visit(P("X2"), V("v", "Pre-op"))  # a visit of another patient
    s.choose_visit(P("X1"), V("v", "Pre-op"))
    assert s.state == POSITIONING and s.can_capture
    with pytest.raises(SessionError):
        s.save_target()
    s.captured("pictures")
    s.checked()
    s.processing()
    assert s.state == PROCESSING and not s.can_capture
    s.processing_stopped()  # cancelled: back at the checks, the pictures kept
    assert s.state == QA and s.shot == "pictures"
    s.retake()
    assert s.state == POSITIONING and s.shot is None
    s.back_to_visit()  # "◀ Patient": same patient, choose the visit again
    assert s.state == VISIT and s.patient_id == "X1" and s.visit is None
    s.choose_visit(P("X1"), V("v2", "Post-op"))
    assert s.header() == "Patient X1 · Post-op"
    with pytest.raises(SessionError):
        s.choose_patient(P("X3"))  # not while on the capture screen: clear first
    s.clear()
    s.forget_patient()
    assert s.patient is None and s.header() == "No patient chosen"
    assert QA != CLEARED


def test_a_stored_result_is_shown_for_the_chosen_patient_only_and_never_saved():
    s = Session()
    a, b = P("BCT-0001"), P("BCT-0002")
    with pytest.raises(SessionError):  # no patient chosen yet
        s.open_stored(a, V("v1", "Pre-op 2026-03-02"))
    s.choose_patient(a)
    with pytest.raises(SessionError, match="BCT-0002"):
        s.open_stored(b, V("v9", "Pre-op"))
    s.open_stored(a, V("v1", "Pre-op 2026-03-02"))
    assert s.state == STORED and s.header() == "Patient BCT-0001 · Pre-op 2026-03-02"
    assert not s.can_capture and s.shot is None
    with pytest.raises(SessionError):
        s.save_target()  # nothing to accept
    with pytest.raises(SessionError):
        s.captured("pictures")
    s.back_to_visit()
    assert s.state == VISIT and s.patient is a and s.visit is None
