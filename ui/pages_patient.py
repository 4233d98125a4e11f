"""The patient page's part of the flow: the session's rendering, changing patient, choosing the
visit, going back to the visits.

Part of :class:`ui.main_window.MainWindow` through :class:`ui.pages.PagesMixin`.
"""

from __future__ import annotations

import logging

from .session import (
    CAPTURED,
    CLEARED,
    POSITIONING,
    PROCESSING,
    SAVED,
    STORED,
    VISIT,
    Session,
    SessionError,
)
from .session import PATIENT as PATIENT_STATE
from .session import QA as QA_STATE
from .session import RESULT as RESULT_STATE
from .window_common import (
    CAPTURE,
    PATIENT,
    RESULT,
    REVIEW,
    Shot,
    WindowPart,
    remove_working_capture,
)

log = logging.getLogger("bctscan_ui.main")


class PatientPagesMixin(WindowPart):
    """The session's state on screen, and the patient page's steps."""

    # ------------------------------------------------------------------ session
    @property
    def patient(self):
        return self.session.patient

    @property
    def visit(self):
        return self.session.visit

    @property
    def shot(self) -> Shot | None:
        return self.session.shot

    @property
    def output(self):
        return self.session.output

    @property
    def recon(self):
        return self.session.recon

    @property
    def last_saved(self):
        return self.session.last_saved

    def _render(self, session: Session | None = None) -> None:
        """Show the session: the page for its state, the header, what may be pressed."""
        s = self.session
        pages = {
            PATIENT_STATE: PATIENT,
            VISIT: PATIENT,
            CLEARED: PATIENT,
            SAVED: PATIENT,
            POSITIONING: CAPTURE,
            CAPTURED: REVIEW,
            QA_STATE: REVIEW,
            PROCESSING: REVIEW,
            RESULT_STATE: RESULT,
            STORED: RESULT,
        }
        self.stack.setCurrentIndex(pages[s.state])
        if getattr(self, "_lock_dialog", None) is not None:
            self.who.setText("Locked")  # nothing of the patient while locked
        elif s.patient is None:
            self.who.setText("No patient chosen")
        else:
            label = f" · {s.visit.label}" if s.visit is not None else ""
            self.who.setText(f"Patient <b>{s.patient_id}</b>{label}")
        self.change_patient.setVisible(s.state not in (PATIENT_STATE, VISIT, CLEARED, SAVED))
        self._update_capture_enabled()
        self._update_title()

    def _update_title(self) -> None:
        s = self.session
        busy = " — processing…" if s.state == PROCESSING else ""
        who = f" — {s.patient_id}" if s.patient is not None else ""
        self.setWindowTitle(f"bctscan — torso scanner{who}{busy}")

    def _discard_scan(self) -> None:
        """Delete the current scan's working folder (a saved scan lives on in the archive)."""
        shot = self.session.shot
        if shot is None:
            return
        remove_working_capture(getattr(shot.folder, "path", None), self.settings.captures_dir)

    # ------------------------------------------------------------------ flow
    def change_patient_clicked(self) -> None:
        """Change patient; a result not saved yet is only dropped after asking."""
        if self.session.state != RESULT_STATE:
            self.go_patient()
            return
        from PySide6.QtWidgets import QMessageBox

        box = QMessageBox(
            QMessageBox.Icon.Question,
            "Drop this scan?",
            f"The scan of {self.session.patient_id} is not saved. Drop it and change patient?",
            parent=self,
        )
        box.setObjectName("dropScanBox")
        keep = box.addButton("Keep it", QMessageBox.ButtonRole.RejectRole)
        drop = box.addButton("Drop it and change patient", QMessageBox.ButtonRole.DestructiveRole)
        drop.setObjectName("dropScan")
        box.setDefaultButton(keep)
        box.setEscapeButton(keep)
        box.buttonClicked.connect(lambda b: self.go_patient() if b is drop else None)
        box.open()
        self._drop_box = box

    def go_patient(self) -> None:
        """Change patient: stop whatever runs, discard the scan, clear the patient."""
        if "accept" in self.jobs:
            return  # a save is running: it finishes first
        if "process" in self.jobs:
            self.cancel_processing()
        self._history_todo = []  # that patient's reads stop
        for key in ("visit-measures", "result-measures", "open-result"):
            job = self.jobs.get(key)
            if job is not None:
                job.cancel()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.clear()
        self.patient_panel.clear("Type the patient's study ID.")
        self.stage_changed.emit("patient")

    def back_to_visits(self) -> None:
        """Back from the capture screen to this patient's visits (the patient stays)."""
        if (
            "accept" in self.jobs
            or "capture" in self.jobs
            or self.session.state not in (POSITIONING, CAPTURED, QA_STATE, RESULT_STATE, STORED)
        ):
            return
        if "process" in self.jobs:
            self.cancel_processing()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.back_to_visit()
        self.patient_panel.message.setText(
            f"Choose or add the visit for {self.session.patient_id}."
        )
        self.stage_changed.emit("patient")

    def on_found(self, patient) -> None:
        if self.session.state in (PATIENT_STATE, VISIT, CLEARED):
            self.session.choose_patient(patient)

    def on_forgotten(self) -> None:
        if self.session.state in (PATIENT_STATE, VISIT, CLEARED):
            self.session.forget_patient()

    def on_chosen(self, patient, visit) -> None:
        try:
            self.session.choose_visit(patient, visit)
        except SessionError as exc:
            log.error("visit refused: %s", exc)
            self.patient_panel.message.setText(
                "Find the patient again (press Find / create), then choose the visit."
            )
            return
        self.go_capture()
