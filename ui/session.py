"""The capture session: who is being scanned and how far the scan has got (Qt-free).

The main window only renders a :class:`Session`; every step of the nurse's day is a
transition here, and a transition that does not fit the current state raises
:class:`SessionError` instead of silently mixing two patients up::

    patient -> visit -> positioning -> captured -> qa -> processing -> result -> saved -> cleared
               visit -> stored -> visit            (an earlier visit's stored result, read only)

``captured`` is the moment the pictures are on disk, ``qa`` once the quick checks have run
(processing starts from there, or the nurse retakes), ``result`` once the surface is on screen.
Every shot remembers the patient and visit it was taken for; :meth:`Session.save_target`
refuses to hand out a target when they are not the session's current ones, so a scan can only
ever be saved under the patient it was taken of.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

PATIENT = "patient"  # no patient chosen yet (or typing a study ID)
VISIT = "visit"  # patient known, choosing the visit
POSITIONING = "positioning"  # on the capture screen
CAPTURED = "captured"  # the pictures are on disk, quick checks running
QA = "qa"  # the quick checks are in
PROCESSING = "processing"  # the surface is being computed
RESULT = "result"  # the surface is on screen
STORED = "stored"  # a visit's stored result is on screen (read only: nothing to save)
SAVED = "saved"  # stored in the study (the session clears itself next)
CLEARED = "cleared"  # ready for the next patient

STATES = (PATIENT, VISIT, POSITIONING, CAPTURED, QA, PROCESSING, RESULT, SAVED, CLEARED, STORED)

_SCAN_IDS = itertools.count(1)


class SessionError(RuntimeError):
    """A step that does not fit the session's current state (a programming error)."""


@dataclass(frozen=True)
class Scan:
    """One capture, bound to the patient and visit it was taken for.

    Attributes
    ----------
    number : int
        Unique within this process: a later scan never has the same number.
    patient_id : str or None
        The patient's study ID when the pictures were taken (always one: the session only
        captures for a chosen patient and visit).
    visit_id : str or None
        The visit's ID when the pictures were taken.
    shot : object
        What the capture produced (``ui.main_window.Shot``).
    """

    number: int
    patient_id: str | None
    visit_id: str | None
    shot: Any


class Session:
    """State of one nurse's scan, from the study ID to the saved surface.

    Parameters
    ----------
    on_change : callable, optional
        ``on_change(session)`` after every transition (the window re-renders).
    """

    def __init__(self, on_change: Callable[[Session], None] | None = None) -> None:
        self._listeners: list[Callable[[Session], None]] = []
        if on_change is not None:
            self._listeners.append(on_change)
        self.state = PATIENT
        self.patient = None
        self.visit = None
        self.scan: Scan | None = None
        self.output = None  # ui.processing.ProcessOutput of the current scan
        self.last_saved = None

    # ------------------------------------------------------------------ observers
    def subscribe(self, fn: Callable[[Session], None]) -> None:
        """Call ``fn(session)`` after every transition."""
        self._listeners.append(fn)

    def _go(self, state: str) -> None:
        self.state = state
        for fn in list(self._listeners):
            fn(self)

    def _require(self, *states: str, action: str) -> None:
        if self.state not in states:
            raise SessionError(
                f"cannot {action} while the session is at '{self.state}' "
                f"(expected {' or '.join(states)})"
            )

    # ------------------------------------------------------------------ views
    @property
    def patient_id(self) -> str | None:
        """The current patient's study ID, or None."""
        return getattr(self.patient, "study_id", None)

    @property
    def shot(self):
        """The current scan's shot, or None."""
        return self.scan.shot if self.scan is not None else None

    @property
    def recon(self):
        """The current scan's reconstruction, or None."""
        return getattr(self.output, "recon", None)

    def header(self) -> str:
        """What the window's header says about the patient (plain text)."""
        if self.patient is None:
            return "No patient chosen"
        if self.visit is None:
            return f"Patient {self.patient_id}"
        return f"Patient {self.patient_id} · {getattr(self.visit, 'label', '')}".rstrip(" ·")

    @property
    def can_capture(self) -> bool:
        """True on the positioning screen (the rig's readiness is the window's business)."""
        return self.state == POSITIONING

    # ------------------------------------------------------------------ transitions
    def choose_patient(self, patient) -> None:
        """A patient was found or created by study ID (drops any visit chosen before)."""
        self._require(PATIENT, VISIT, CLEARED, action="choose a patient")
        self.patient, self.visit = patient, None
        self._go(VISIT)

    def forget_patient(self) -> None:
        """The study ID box no longer names the chosen patient: back to no patient."""
        self._require(PATIENT, VISIT, CLEARED, action="forget the patient")
        if self.patient is not None or self.state != PATIENT:
            self.patient = self.visit = None
            self._go(PATIENT)

    def choose_visit(self, patient, visit) -> None:
        """Patient and visit chosen: go to the positioning screen."""
        self._require(PATIENT, VISIT, CLEARED, action="choose a visit")
        if self.patient is not None and getattr(patient, "study_id", None) != self.patient_id:
            raise SessionError(
                f"the visit is for {getattr(patient, 'study_id', None)}, "
                f"not for the chosen patient {self.patient_id}"
            )
        self.patient, self.visit = patient, visit
        self.scan, self.output = None, None
        self._go(POSITIONING)

    def open_stored(self, patient, visit) -> None:
        """Show ``visit``'s stored result (of the chosen patient): nothing is captured or saved."""
        self._require(VISIT, action="open a stored result")
        if getattr(patient, "study_id", None) != self.patient_id:
            raise SessionError(
                f"the visit is for {getattr(patient, 'study_id', None)}, "
                f"not for the chosen patient {self.patient_id}"
            )
        self.visit = visit
        self.scan, self.output = None, None
        self._go(STORED)

    def captured(self, shot) -> Scan:
        """The pictures are on disk: bind them to the current patient and visit."""
        self._require(POSITIONING, action="take a picture")
        self.scan = Scan(next(_SCAN_IDS), self.patient_id, getattr(self.visit, "id", None), shot)
        self.output = None
        self._go(CAPTURED)
        return self.scan

    def checked(self) -> None:
        """The quick picture checks are in."""
        self._require(CAPTURED, action="show the picture checks")
        self._go(QA)

    def processing(self) -> Scan:
        """The surface is being computed (again, after a Cancel)."""
        self._require(QA, action="process")
        scan = self.scan
        if scan is None:  # QA is only reached with a scan
            raise SessionError("there is no scan to process")
        self.output = None
        self._go(PROCESSING)
        return scan

    def processing_stopped(self) -> None:
        """Processing was cancelled or failed: back at the checks (retake or process again)."""
        self._require(PROCESSING, action="stop processing")
        self.output = None
        self._go(QA)

    def processed(self, scan: Scan, output) -> None:
        """The surface of ``scan`` is ready (ignored for any other scan: it was retaken)."""
        self._require(PROCESSING, action="show a result")
        if scan is not self.scan:
            raise SessionError("this result belongs to an earlier scan")
        self.output = output
        self._go(RESULT)

    def retake(self) -> None:
        """Drop the current scan and go back to positioning."""
        self._require(CAPTURED, QA, PROCESSING, RESULT, POSITIONING, action="retake")
        self.scan, self.output = None, None
        self._go(POSITIONING)

    def back_to_visit(self) -> None:
        """Drop the scan (if any) and go back to choosing this patient's visit."""
        self._require(
            POSITIONING, CAPTURED, QA, PROCESSING, RESULT, STORED, action="go back to the visits"
        )
        self.scan, self.output, self.visit = None, None, None
        self._go(VISIT)

    def save_target(self) -> tuple[Any, Any, Scan]:
        """(patient, visit, scan) to save now; raises SessionError unless the scan on screen
        was taken of this session's patient and visit."""
        self._require(RESULT, action="save")
        scan = self.scan
        if scan is None or self.output is None:
            raise SessionError("there is no result to save")
        if scan.patient_id != self.patient_id or scan.visit_id != getattr(self.visit, "id", None):
            raise SessionError(
                f"this scan was taken of {scan.patient_id}, not of {self.patient_id}"
            )
        return self.patient, self.visit, scan

    def saved(self, scan: Scan, record) -> None:
        """``scan`` is stored: the session is done (then :meth:`clear`)."""
        self._require(RESULT, action="mark as saved")
        if scan is not self.scan:
            raise SessionError("the saved scan is not the one on screen")
        self.last_saved = record
        self._go(SAVED)

    def clear(self) -> None:
        """Forget patient, visit and scan (after a save, or Change patient)."""
        self.patient = self.visit = None
        self.scan, self.output = None, None
        self._go(CLEARED)
