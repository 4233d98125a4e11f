"""The main window: patient -> capture -> check -> process -> result -> accept.

Pages (a QStackedWidget) follow the nurse's day; the rig status bar is always visible at the
bottom. Every long step runs in a :class:`ui.workers.Job`; the GUI thread only lays out
widgets. Researcher/engineer screens (calibration, reprocess, mannequin validation, settings)
live in the Tools menu.
"""

from __future__ import annotations

import datetime as _dt
import logging
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PySide6.QtCore import QTimer, QUrl, Signal
from PySide6.QtGui import QAction, QDesktopServices, QKeySequence
from PySide6.QtWidgets import (
    QHBoxLayout, QLabel, QMainWindow, QPushButton, QStackedWidget, QVBoxLayout, QWidget,
)

from ui import errors
from ui.capture import CapturePage
from ui.patient import PatientPanel
from ui.projector import QtProjector
from ui.result import ResultView
from ui.review import ReviewPage
from ui.rig_status import RigStatusBar
from ui.settings import Settings
from ui.workers import Job, cancel_all

log = logging.getLogger("ui.main")

PATIENT, CAPTURE, REVIEW, RESULT = range(4)

#: How often the rig status is refreshed while the app is idle, ms.
STATUS_INTERVAL_MS = 15000
#: How often the positioning preview is refreshed, ms.
PREVIEW_INTERVAL_MS = 500


@dataclass
class Shot:
    """A capture on disk plus what the checks found."""

    folder: object  # bctscan.rig.CaptureFolder
    left: np.ndarray
    right: np.ndarray
    qa: object  # ui.qa.QAResult
    skew_s: float
    thumbs: tuple | None = None


class MainWindow(QMainWindow):
    """The clinic app.

    Parameters
    ----------
    settings : Settings
    rig_opener : callable, optional
        ``rig_opener(settings, projector) -> RigHandle``; default :func:`ui.rigs.open_rig`.
        Tests pass one that returns a rig with a missing camera.
    """

    rig_changed = Signal()
    stage_changed = Signal(str)

    def __init__(self, settings: Settings | None = None, rig_opener=None) -> None:
        super().__init__()
        self.setObjectName("mainWindow")
        self.setWindowTitle("bctscan — torso scanner")
        self.settings = settings or Settings()
        self._rig_opener = rig_opener
        self.handle = None
        self.rig_state = None
        self._study = None
        self.patient = None
        self.visit = None
        self.shot: Shot | None = None
        self.recon = None
        self.output = None
        self.result_data = None
        self.calibration = None
        self.jobs: dict[str, Job] = {}
        self._closing = False
        self.projector = QtProjector(self.settings.projector_screen, self)

        central = QWidget()
        root = QVBoxLayout(central)
        root.setContentsMargins(0, 0, 0, 0)
        root.setSpacing(0)
        header = QWidget()
        header.setObjectName("header")
        hl = QHBoxLayout(header)
        hl.setContentsMargins(16, 6, 16, 6)
        self.who = QLabel("No patient chosen")
        self.who.setObjectName("who")
        hl.addWidget(self.who, 1)
        self.operator_label = QLabel("Not logged in")
        self.operator_label.setObjectName("operatorLabel")
        hl.addWidget(self.operator_label)
        self.login_button = QPushButton("Log in")
        self.login_button.setObjectName("loginButton")
        self.login_button.clicked.connect(lambda: self.study_for_ui())
        hl.addWidget(self.login_button)
        self.change_patient = QPushButton("Change patient")
        self.change_patient.setObjectName("changePatient")
        self.change_patient.clicked.connect(self.go_patient)
        hl.addWidget(self.change_patient)
        self.change_patient.hide()
        root.addWidget(header)

        self.stack = QStackedWidget()
        self.patient_panel = PatientPanel(self.study_for_ui, self.fail)
        self.capture_page = CapturePage()
        self.review_page = ReviewPage()
        self.result_view = ResultView()
        for w in (self.patient_panel, self.capture_page, self.review_page, self.result_view):
            self.stack.addWidget(w)
        root.addWidget(self.stack, 1)
        self.status_bar = RigStatusBar()
        root.addWidget(self.status_bar)
        self.setCentralWidget(central)

        self.patient_panel.chosen.connect(self.on_chosen)
        self.capture_page.capture_requested.connect(self.capture)
        self.capture_page.back_requested.connect(self.go_patient)
        self.review_page.retake_requested.connect(self.retake)
        self.review_page.process_requested.connect(self.process)
        self.review_page.cancel_requested.connect(self.cancel_processing)
        self.result_view.accept_requested.connect(self.accept)
        self.result_view.retake_requested.connect(self.retake)
        self.status_bar.recheck.connect(self.reopen_rig)

        self._build_menus()
        self.status_timer = QTimer(self)
        self.status_timer.setInterval(STATUS_INTERVAL_MS)
        self.status_timer.timeout.connect(self.refresh_status)
        self.preview_timer = QTimer(self)
        self.preview_timer.setInterval(PREVIEW_INTERVAL_MS)
        self.preview_timer.timeout.connect(self.refresh_preview)
        self.resize(1280, 800)
        self.prewarmed = False
        QTimer.singleShot(0, self.reopen_rig)
        QTimer.singleShot(300, self.prewarm)

    def prewarm(self) -> None:
        """Import the heavy modules (VTK, matplotlib, the pipeline) in a worker after start-up,
        so that neither start-up nor the first result pays for them on the GUI thread."""

        def work(progress, cancel):
            import importlib

            from ui.procworker import shared

            # the worker process: the pipeline and the comparisons run there
            shared().warm(["bctscan.recon", "bctscan.assess", "bctscan.sim", "ui.processing", "ui.qa"])
            # this process: the 3D view and the plots
            for name in ("trimesh", "matplotlib.figure", "matplotlib.backends.backend_qtagg",
                         "pyvista", "pyvistaqt"):
                if cancel.is_set():
                    break
                importlib.import_module(name)
            return True

        def done(_):
            self.prewarmed = True
            if self.stack.currentIndex() == CAPTURE:
                QTimer.singleShot(0, self.result_view.prepare)

        self._run("prewarm", work, done=done, failed=lambda exc: log.warning("prewarm failed: %r", exc))

    # ------------------------------------------------------------------ menus / tools
    def _build_menus(self) -> None:
        m = self.menuBar()
        f = m.addMenu("&File")
        a = QAction("&Settings…", self)
        a.setObjectName("actionSettings")
        a.triggered.connect(self.open_settings)
        f.addAction(a)
        f.addSeparator()
        q = QAction("&Quit", self)
        q.setShortcut(QKeySequence.StandardKey.Quit)
        q.triggered.connect(self.close)
        f.addAction(q)
        t = m.addMenu("&Tools")
        for text, slot, name in (
            ("&Calibrate the cameras…", self.open_calibration, "actionCalibrate"),
            ("&Reprocess an image pair…", self.open_reprocess, "actionReprocess"),
            ("&Mannequin validation…", self.open_validation, "actionValidation"),
        ):
            a = QAction(text, self)
            a.setObjectName(name)
            a.triggered.connect(slot)
            t.addAction(a)
        h = m.addMenu("&Help")
        a = QAction("Open the &log folder", self)
        a.triggered.connect(self.open_log_folder)
        h.addAction(a)

    def open_log_folder(self) -> None:
        from ui.logsetup import log_path

        QDesktopServices.openUrl(QUrl.fromLocalFile(str(log_path().parent)))

    def open_settings(self) -> None:
        from ui.settings_dialog import SettingsDialog

        dlg = SettingsDialog(self.settings, self)
        dlg.accepted.connect(self.on_settings_changed)
        dlg.open()
        self._dialog = dlg

    def on_settings_changed(self) -> None:
        self.projector.screen_index = self.settings.projector_screen
        self._close_study()
        self.reopen_rig()

    def open_calibration(self) -> None:
        from ui.calib_wizard import CalibrationWizard

        dlg = CalibrationWizard(self.settings, rig=self.handle.rig if self.handle else None, parent=self)
        dlg.saved.connect(lambda _path: self.refresh_status())
        dlg.show()
        self._dialog = dlg

    def open_reprocess(self) -> None:
        from ui.reprocess import ReprocessDialog

        dlg = ReprocessDialog(self.settings, self)
        dlg.show()
        self._dialog = dlg

    def open_validation(self) -> None:
        from ui.validation import ValidationWindow

        dlg = ValidationWindow(self.settings, self)
        dlg.show()
        self._dialog = dlg

    # ------------------------------------------------------------------ errors
    def fail(self, exc: BaseException, title: str = "Problem") -> None:
        errors.report(exc, title=title, parent=self)

    # ------------------------------------------------------------------ study store
    def study(self):
        """The study store adapter, opened on first use (SQLAlchemy is not a start-up cost)."""
        if self._study is None:
            from ui.study import StudyAdapter

            self._study = StudyAdapter.open(self.settings.study, operator=self.settings.operator)
        return self._study

    def study_for_ui(self, then=None):
        """The study if someone is logged in; otherwise open the login dialog and return None."""
        try:
            adapter = self.study()
        except Exception as exc:
            self.fail(exc, "The study could not be opened")
            return None
        if adapter.operator is not None:
            return adapter
        from ui.login import LoginDialog

        dlg = LoginDialog(adapter, self.settings.operator, self)
        dlg.logged_in.connect(self._logged_in)
        dlg.open()
        self._login_dialog = dlg
        return None

    def login(self, username: str, password: str) -> None:
        """Log in without the dialog (tests, scripted demos)."""
        self._logged_in(self.study().login(username, password))

    def _logged_in(self, op) -> None:
        self.settings.operator = op.username
        self.operator_label.setText(f"{op.username} ({op.role})")
        self.login_button.hide()
        self.patient_panel.message.setText(f"Logged in as {op.username}. Type the patient's study ID.")
        self.patient_panel.id_edit.setFocus()

    def _close_study(self) -> None:
        if self._study is not None:
            self._study.close()
            self._study = None
            self.operator_label.setText("Not logged in")
            self.login_button.show()

    # ------------------------------------------------------------------ rig
    def _run(self, key: str, fn, *, done=None, failed=None, cancelled=None, progress=None) -> Job | None:
        if self._closing:
            return None
        job = Job(fn, name=key, parent=self)

        def forget():  # before the handlers run, so they may start the next job of this kind
            if self.jobs.get(key) is job:
                del self.jobs[key]

        def wrap(handler):
            def call(*args):
                forget()
                if handler is not None:
                    handler(*args)
            return call

        job.done.connect(wrap(done))
        job.failed.connect(wrap(failed or (lambda exc: self.fail(exc))))
        job.cancelled.connect(wrap(cancelled))
        if progress:
            job.progress.connect(progress)
        job.finished.connect(forget)
        self.jobs[key] = job
        job.start()
        return job

    def reopen_rig(self) -> None:
        """(Re)detect cameras and open the rig off the GUI thread, then refresh the status."""
        if "rig" in self.jobs:
            return
        self.status_bar.set_checking()
        settings, projector = self.settings, self.projector
        opener = self._rig_opener

        def work(progress, cancel):
            from ui.rigs import open_rig

            if opener is not None:
                return opener(settings, projector)
            return open_rig(settings.rig_profile, settings.scene, settings.scale, projector)

        self._run("rig", work, done=self._rig_opened, failed=self._rig_failed)

    def _rig_opened(self, handle) -> None:
        self.handle = handle
        log.info("rig: %s %s %s", handle.kind, handle.note, handle.problems)
        self.rig_changed.emit()
        self.refresh_status()
        self.status_timer.start()

    def _rig_failed(self, exc) -> None:
        from ui.rigs import RigHandle

        self.fail(exc, "The rig could not be opened")
        self._rig_opened(RigHandle(None, "none", problems=[f"no rig: {exc}"]))

    def refresh_status(self) -> None:
        if "status" in self.jobs or "capture" in self.jobs:
            return
        handle, calib, note = self.handle, self.settings.calibration, self.projector.note

        def work(progress, cancel):
            from ui.rig_status import calibration_item, collect_state

            state = collect_state(handle, calib, note)
            _, _, cal = calibration_item(calib)
            return state, cal

        self._run("status", work, done=self._status_ready)

    def _status_ready(self, result) -> None:
        state, cal = result
        self.rig_state, self.calibration = state, cal
        self.status_bar.set_state(state)
        self._update_capture_enabled()

    def capture_blocker(self) -> str:
        """Why Capture is disabled now ('' when it is enabled)."""
        if self.handle is None or self.rig_state is None:
            return "Checking the rig…"
        if self.handle.rig is None or not self.rig_state.ready:
            first = self.rig_state.todo[0] if self.rig_state.todo else "see the red line at the bottom"
            return "Cannot capture: " + first[0].lower() + first[1:]
        if self.calibration is None:
            return "Cannot capture without a calibration: Tools > Calibrate the cameras."
        return ""

    def _update_capture_enabled(self) -> None:
        if "capture" in self.jobs:
            return
        why = self.capture_blocker()
        self.capture_page.set_busy(bool(why), "Capture" if not why else why)
        self.capture_page.capture_button.setEnabled(not why)

    # ------------------------------------------------------------------ flow
    def go_patient(self) -> None:
        if "process" in self.jobs:
            self.cancel_processing()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self.stack.setCurrentIndex(PATIENT)
        self.change_patient.hide()
        self.stage_changed.emit("patient")

    def on_chosen(self, patient, visit) -> None:
        self.patient, self.visit = patient, visit
        self.who.setText(f"Patient <b>{patient.study_id}</b> · {visit.label}")
        self.go_capture()

    def go_capture(self) -> None:
        self.result_view.clear()
        self.stack.setCurrentIndex(CAPTURE)
        self.change_patient.show()
        self.capture_page.title.setText(f"Position the patient ({self.patient.study_id})"
                                        if self.patient else "Position the patient")
        self._update_capture_enabled()
        self.capture_page.capture_button.setFocus()
        self.preview_timer.start()
        self.refresh_preview()
        if self.prewarmed:  # build the 3D view while the nurse positions the patient
            QTimer.singleShot(100, self.result_view.prepare)
        self.stage_changed.emit("capture")

    def refresh_preview(self) -> None:
        if self.stack.currentIndex() != CAPTURE or "preview" in self.jobs or "capture" in self.jobs:
            return
        rig = self.handle.rig if self.handle else None
        cam = getattr(rig, "left", None)
        if cam is None:
            self.capture_page.preview.set_image(None, "No preview: the left camera is not available.")
            return

        def work(progress, cancel):
            return cam.preview()

        def show(img):
            if img is None:
                virtual = self.handle is not None and self.handle.kind == "virtual"
                self.capture_page.preview.set_image(
                    None, "The virtual rig gives no live preview: the mannequin stands on its mark."
                    if virtual else "This camera gives no live preview: check the position through "
                    "the viewfinder, using the guide lines on the floor.")
                self.preview_timer.stop()
            else:
                self.capture_page.preview.set_image(img, "")

        self._run("preview", work, done=show, failed=lambda exc: log.warning("preview failed: %s", exc))

    def capture(self) -> None:
        if "capture" in self.jobs or self.capture_blocker():
            return
        self.preview_timer.stop()
        self.capture_page.set_busy(True)
        rig = self.handle.rig
        dest = Path(self.settings.captures_dir) / (
            _dt.datetime.now().strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:8])
        calib_id = self.calibration.id if self.calibration is not None else None
        visit_id = getattr(self.visit, "id", None)
        projector = self.projector

        def work(progress, cancel):
            from bctscan.rig import render_slide, write_capture

            from ui.procworker import shared

            progress("shoot", 0.0)
            try:
                shot = rig.capture(render_slide(rig.profile.pattern))
            finally:
                projector.hide()
            progress("save", 0.5)
            from ui.rigs import capture_extras

            folder = write_capture(dest, shot, rig.profile, extra_files=capture_extras(rig),
                                   meta={"calibration_id": calib_id, "visit_id": visit_id,
                                         "app": "bctscan-gui"})
            left, right = folder.read("left"), folder.read("right")
            progress("check", 0.8)
            qa = shared().call("ui.qa:run_checks", left, right, shot.skew_s)
            from ui.capture import thumbnail

            out = Shot(folder, left, right, qa, shot.skew_s)
            out.thumbs = (thumbnail(left), thumbnail(right))  # scaled here, not on the GUI thread
            return out

        self._run("capture", work, done=self._captured, failed=self._capture_failed)

    def _capture_failed(self, exc) -> None:
        self.capture_page.set_busy(False)
        self._update_capture_enabled()
        self.fail(exc, "The picture could not be taken")
        self.refresh_status()

    def _captured(self, shot: Shot) -> None:
        self.shot = shot
        self.capture_page.set_busy(False)
        log.info("captured %s; QA %s", shot.folder.path, shot.qa.as_dict()["checks"])
        self.review_page.reset()
        self.stack.setCurrentIndex(REVIEW)
        self.review_page.set_images(*getattr(shot, "thumbs", (shot.left, shot.right)))
        self.review_page.set_qa(shot.qa)
        self.stage_changed.emit("review")
        if shot.qa.ok:
            QTimer.singleShot(50, self.process)  # after the review page is on screen

    def retake(self) -> None:
        if "process" in self.jobs:
            self.cancel_processing()
        self.output = None
        self.shot = None
        self.recon = None
        self.go_capture()

    def process(self) -> None:
        if self.shot is None or "process" in self.jobs:
            return
        if self.calibration is None:
            self.fail(RuntimeError("no calibration"), "No calibration")
            return
        shot, calib = self.shot, self.calibration

        def work(progress, cancel):
            from ui.procworker import shared

            prev = self._previous_surface()  # store reads, off the GUI thread
            # surface, then the comparisons (last visit, reference/truth, contour error), all in
            # the worker process; the 3D view is only put in the window once they are done
            return shared().call("ui.processing:process_shot", shot.left, shot.right, calib,
                                 progress=progress, cancel=cancel, previous=prev,
                                 side_path=shot.folder.side_path, capture_dir=shot.folder.path)

        self.review_page.set_processing(True)
        self.stage_changed.emit("processing")
        self._t_process = time.perf_counter()
        self._run("process", work, done=self._processed, failed=self._process_failed,
                  cancelled=self._process_cancelled, progress=self.review_page.stages.update_stage)

    def cancel_processing(self) -> None:
        job = self.jobs.get("process")
        if job is not None:
            job.cancel()
            self.review_page.set_message("Cancelling…")

    def _process_cancelled(self) -> None:
        self.review_page.set_processing(False)
        self.review_page.set_message("Processing cancelled. Retake, or process again.")
        self.review_page.process_button.setText("Process again")
        self.review_page.process_button.show()
        self.stage_changed.emit("cancelled")

    def _process_failed(self, exc) -> None:
        self.review_page.set_processing(False)
        self.review_page.set_message("The surface could not be computed. Please retake.")
        self.fail(exc, "Processing failed")
        self.stage_changed.emit("failed")

    def _processed(self, out) -> None:
        self.stage_changed.emit("surface-ready")
        self.review_page.stages.finish()
        self.review_page.set_processing(False)
        self.output = out
        self.recon, self.result_data = out.recon, out.view
        self.stack.setCurrentIndex(RESULT)
        who = f"{self.patient.study_id} · {self.visit.label}" if self.patient else ""
        self.result_view.set_result(out.view, f"Result {who}")
        self.result_view.accept_button.setEnabled(True)
        self.stage_changed.emit("result")

    def _previous_surface(self):
        """(vertices, faces, label) of this patient's latest earlier accepted surface, or None."""
        if self.patient is None or self.visit is None:
            return None
        try:
            return self.study().previous_surface(self.patient, self.visit)
        except Exception:
            log.exception("previous surface lookup failed")
            return None

    def accept(self) -> None:
        if self.shot is None or self.recon is None or "accept" in self.jobs:
            return
        self.result_view.accept_button.setEnabled(False)
        study, patient, visit, shot, recon = self.study(), self.patient, self.visit, self.shot, self.recon
        calib_path = self.settings.calibration

        metrics = dict(self.output.metrics) if self.output is not None else None

        def work(progress, cancel):
            return study.save_result(patient, visit, shot.folder, shot.qa.as_dict(), recon, calib_path,
                                     metrics=metrics)

        self._run("accept", work, done=self._accepted, failed=self._accept_failed)

    def _accept_failed(self, exc) -> None:
        self.result_view.accept_button.setEnabled(True)
        self.fail(exc, "The result could not be saved")

    def _accepted(self, saved) -> None:
        self.last_saved = saved
        log.info("accepted and stored: %s", saved)
        self.shot, self.recon = None, None
        self.patient_panel.reload_visits()
        self.patient_panel.message.setText(
            f"Saved: {self.patient.study_id}, {self.visit.label}. Choose the next patient or visit.")
        self.result_view.clear()
        self.stack.setCurrentIndex(PATIENT)
        self.stage_changed.emit("saved")

    # ------------------------------------------------------------------ closing
    def closeEvent(self, event) -> None:  # noqa: N802
        self._closing = True
        self.status_timer.stop()
        self.preview_timer.stop()
        from ui.procworker import stop_shared

        for job in list(self.jobs.values()):
            job.cancel()
        stop_shared()  # ends the worker process: a call waiting on it returns at once
        cancel_all(wait_ms=60000)
        self.projector.window.close()
        self.result_view.mesh_view.close_view()
        self._close_study()
        super().closeEvent(event)
