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
from PySide6.QtCore import Qt, QTimer, QUrl, Signal
from PySide6.QtGui import QAction, QDesktopServices, QKeySequence
from PySide6.QtWidgets import (
    QHBoxLayout, QLabel, QMainWindow, QPushButton, QStackedWidget, QVBoxLayout, QWidget,
)

from bctscan_ui import errors
from bctscan_ui.capture import CapturePage
from bctscan_ui.patient import PatientPanel
from bctscan_ui.projector import QtProjector
from bctscan_ui.result import ResultView
from bctscan_ui.review import ReviewPage
from bctscan_ui.rig_status import RigStatusBar
from bctscan_ui.session import (
    CAPTURED, CLEARED, POSITIONING, PROCESSING, SAVED, VISIT, Session, SessionError,
)
from bctscan_ui.session import PATIENT as PATIENT_STATE
from bctscan_ui.session import QA as QA_STATE
from bctscan_ui.session import RESULT as RESULT_STATE
from bctscan_ui.settings import Settings
from bctscan_ui.verdict import judge
from bctscan_ui.workers import Job, cancel_all

log = logging.getLogger("bctscan_ui.main")

PATIENT, CAPTURE, REVIEW, RESULT = range(4)

#: How often the rig status is refreshed while the app is idle, ms.
STATUS_INTERVAL_MS = 15000
#: How often the positioning preview is refreshed, ms.
PREVIEW_INTERVAL_MS = 500


#: The window's default size: fits a 1366x768 laptop screen with a task bar and a title bar.
DEFAULT_SIZE = (1280, 700)


def default_size(screen=None):
    """:data:`DEFAULT_SIZE`, or less where the screen's free area is smaller."""
    from PySide6.QtCore import QSize

    w, h = DEFAULT_SIZE
    if screen is not None:
        free = screen.availableGeometry()
        w, h = min(w, free.width() - 16), min(h, free.height() - 48)  # leave room for the frame
    return QSize(max(640, w), max(480, h))


def remove_working_capture(path, captures_dir) -> bool:
    """Delete a capture folder from the working folder (never anything outside it).

    The study's archive keeps its own copy of every saved capture; the working copy is only
    needed while the scan is on screen. Returns True when something was deleted.
    """
    import shutil

    if not path or not captures_dir:
        return False
    p, root = Path(path).resolve(), Path(captures_dir).resolve()
    if p == root or root not in p.parents or not p.is_dir():
        return False
    shutil.rmtree(p, ignore_errors=True)
    log.info("working capture %s deleted", p.name)
    return not p.exists()


@dataclass
class Shot:
    """A capture on disk plus what the checks found."""

    folder: object  # bctscan.rig.CaptureFolder
    left: np.ndarray
    right: np.ndarray
    qa: object  # bctscan.recon.CaptureQA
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
        self.session = Session()
        self._t_process: float | None = None
        self.verdict = None  # ui.verdict.Verdict of the result on screen
        self._lock_dialog = None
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
        self.change_patient.clicked.connect(self.change_patient_clicked)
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
        self.locked_cover = QLabel("Locked. Type your password to go on.")
        self.locked_cover.setObjectName("lockedCover")
        self.locked_cover.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.locked_cover.hide()
        root.addWidget(self.locked_cover, 1)
        self.status_bar = RigStatusBar()
        root.addWidget(self.status_bar)
        self.setCentralWidget(central)

        self.patient_panel.chosen.connect(self.on_chosen)
        self.patient_panel.found.connect(self.on_found)
        self.patient_panel.forgotten.connect(self.on_forgotten)
        self.session.subscribe(self._render)
        self.capture_page.capture_requested.connect(self.capture)
        self.capture_page.back_requested.connect(self.back_to_visits)
        self.review_page.retake_requested.connect(self.retake)
        self.review_page.process_requested.connect(self.process)
        self.review_page.cancel_requested.connect(self.cancel_processing)
        self.result_view.accept_requested.connect(self.accept)
        self.result_view.retake_requested.connect(self.retake)
        self.status_bar.recheck.connect(self.reopen_rig)

        self._build_menus()
        self._build_keys()
        from bctscan_ui.lock import IdleWatcher

        self.idle = IdleWatcher(self.settings.idle_lock_minutes, self)
        self.idle.idle.connect(self.lock)
        self.idle.stop()  # counts from the first login
        from PySide6.QtWidgets import QApplication

        QApplication.instance().installEventFilter(self.idle)
        QApplication.instance().installEventFilter(self)  # Enter presses the focused button
        self.status_timer = QTimer(self)
        self.status_timer.setInterval(STATUS_INTERVAL_MS)
        self.status_timer.timeout.connect(self.refresh_status)
        self.preview_timer = QTimer(self)
        self.preview_timer.setInterval(PREVIEW_INTERVAL_MS)
        self.preview_timer.timeout.connect(self.refresh_preview)
        self.resize(default_size(self.screen()))
        self.prewarmed = False
        QTimer.singleShot(0, self.reopen_rig)
        QTimer.singleShot(300, self.prewarm)

    def prewarm(self) -> None:
        """Import the heavy modules (VTK, matplotlib, the pipeline) in a worker after start-up,
        so that neither start-up nor the first result pays for them on the GUI thread."""

        def work(progress, cancel):
            import importlib

            from bctscan_ui.procworker import shared

            # the worker process: the pipeline and the comparisons run there
            shared().warm(["bctscan.recon", "bctscan.assess", "bctscan.sim", "bctscan_ui.processing"])
            # this process: the 3D view and the plots
            for name in ("trimesh", "matplotlib.figure", "matplotlib.backends.backend_qtagg",
                         "pyvista", "pyvistaqt", "bctscan.recon", "bctscan.report"):
                if cancel.is_set():
                    break
                importlib.import_module(name)
            return True

        def done(_):
            self.prewarmed = True
            if self.stack.currentIndex() == CAPTURE:
                QTimer.singleShot(0, self.result_view.prepare)

        self._run("prewarm", work, done=done, failed=lambda exc: log.warning("prewarm failed: %r", exc))

    # ------------------------------------------------------------------ keyboard
    def _build_keys(self) -> None:
        """Space captures (only where capturing is possible), Esc cancels processing, R
        retakes; Enter accepts on the result screen (see :meth:`keyPressEvent`)."""
        from PySide6.QtGui import QShortcut

        # the capture page's own Space shortcut gives way to this one: one place decides
        self.capture_page.shortcut.setEnabled(False)
        self.keys = {}
        for name, key, slot in (("space", Qt.Key.Key_Space, self.on_space),
                                ("escape", Qt.Key.Key_Escape, self.on_escape),
                                ("retake", Qt.Key.Key_R, self.on_retake_key)):
            sc = QShortcut(QKeySequence(key), self)
            sc.setContext(Qt.ShortcutContext.WindowShortcut)
            sc.activated.connect(slot)
            self.keys[name] = sc

    def eventFilter(self, obj, event) -> bool:  # noqa: N802
        """Enter on a focused button of this window presses it (only the key that reached the
        button itself: an Enter a line edit passed on never presses the next button)."""
        from PySide6.QtCore import QEvent
        from PySide6.QtWidgets import QPushButton

        if (event.type() == QEvent.Type.KeyPress and event.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter)
                and isinstance(obj, QPushButton) and obj.window() is self and obj.isEnabled()
                and obj.parent() is not self.result_view and not event.isAutoRepeat()):
            obj.click()
            return True
        return False

    def on_space(self) -> None:
        """Capture when the capture screen can capture; nothing anywhere else."""
        if self.stack.currentIndex() == CAPTURE and self.capture_page.capture_button.isEnabled():
            self.capture()

    def on_escape(self) -> None:
        if "process" in self.jobs:
            self.cancel_processing()

    def on_retake_key(self) -> None:
        if self.session.state in (QA_STATE, PROCESSING) or (
                self.session.state == RESULT_STATE and self.result_view.ready()):
            self.retake()

    def keyPressEvent(self, event) -> None:  # noqa: N802
        """Enter presses the focused button (Space is the capture key only); on the result
        screen it accepts (once the input guard has passed)."""
        if event.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            if self.session.state == RESULT_STATE:
                self.accept()
                event.accept()
                return
        super().keyPressEvent(event)

    # ------------------------------------------------------------------ menus / tools
    def _build_menus(self) -> None:
        m = self.menuBar()
        f = m.addMenu("&File")
        a = QAction("&Settings…", self)
        a.setObjectName("actionSettings")
        a.triggered.connect(self.open_settings)
        f.addAction(a)
        self.action_accounts = QAction("&Accounts…", self)
        self.action_accounts.setObjectName("actionAccounts")
        self.action_accounts.triggered.connect(self.open_accounts)
        self.action_accounts.setEnabled(False)
        f.addAction(self.action_accounts)
        self.action_logout = QAction("&Log out", self)
        self.action_logout.setObjectName("actionLogout")
        self.action_logout.triggered.connect(self.logout)
        self.action_logout.setEnabled(False)
        f.addAction(self.action_logout)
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
        from bctscan_ui.logsetup import log_path

        QDesktopServices.openUrl(QUrl.fromLocalFile(str(log_path().parent)))

    def open_settings(self) -> None:
        from bctscan_ui.settings_dialog import SettingsDialog

        dlg = SettingsDialog(self.settings, self)
        before = self._settings_snapshot()
        dlg.accepted.connect(lambda: self.on_settings_changed(before))
        dlg.open()
        self._dialog = dlg

    def _settings_snapshot(self) -> dict:
        s = self.settings
        return {"study": s.study, "rig": (s.rig_profile, s.scene, s.scale), "calibration": s.calibration}

    def on_settings_changed(self, before: dict | None = None) -> None:
        """Apply saved settings. Only a different study logs out, and it says so."""
        before = before or {}
        now = self._settings_snapshot()
        self.projector.screen_index = self.settings.projector_screen
        self.idle.set_minutes(self.settings.idle_lock_minutes)
        if not self.logged_in:
            self.idle.stop()
        if now["study"] != before.get("study", now["study"]):
            from bctscan_ui.studyloc import display

            self.go_patient()
            self._close_study()
            where = display(self.settings.study)
            self._logged_out(f"The study is now {where}. Log in to that study to scan.")
            self.settings_message = self.patient_panel.message.text()
            log.info("study changed to %s", where)
            self.study_for_ui()
        if now["rig"] != before.get("rig") or now["calibration"] != before.get("calibration"):
            self.reopen_rig()
        else:
            self.refresh_status()

    def open_calibration(self) -> None:
        from bctscan_ui.calib_wizard import CalibrationWizard

        dlg = CalibrationWizard(self.settings, rig=self.handle.rig if self.handle else None, parent=self)
        dlg.saved.connect(lambda _path: self.refresh_status())
        dlg.show()
        self._dialog = dlg

    def open_reprocess(self) -> None:
        from bctscan_ui.reprocess import ReprocessDialog

        dlg = ReprocessDialog(self.settings, self)
        dlg.show()
        self._dialog = dlg

    def open_validation(self) -> None:
        from bctscan_ui.validation import ValidationWindow

        dlg = ValidationWindow(self.settings, self)
        dlg.show()
        self._dialog = dlg

    # ------------------------------------------------------------------ errors
    def fail(self, exc: BaseException, title: str = "Problem") -> None:
        errors.report(exc, title=title, parent=self)

    # ------------------------------------------------------------------ study store
    def study(self):
        """The study store adapter, opened on first use (SQLAlchemy is not a start-up cost).

        Never creates a study: a location without one raises :class:`ui.studyloc.MissingStudy`
        (:meth:`study_for_ui` then asks whether to create one there).
        """
        if self._study is None:
            from bctscan_ui import studyloc
            from bctscan_ui.study import StudyAdapter

            self._study = StudyAdapter(studyloc.open_existing(self.settings.study))
        return self._study

    @property
    def logged_in(self) -> bool:
        return self._study is not None and self._study.operator is not None

    def study_for_ui(self, then=None):
        """The study if someone is logged in; otherwise open the login dialog and return None."""
        from bctscan_ui.studyloc import MissingStudy

        try:
            adapter = self.study()
        except MissingStudy as exc:
            self._ask_create_study(exc.where)
            return None
        except Exception as exc:
            self.fail(exc, "The study could not be opened")
            return None
        if adapter.operator is not None:
            return adapter
        from bctscan_ui.login import LoginDialog
        from bctscan_ui.studyloc import display

        dlg = LoginDialog(adapter, self.settings.operator, self, where=display(self.settings.study))
        dlg.logged_in.connect(self._logged_in)
        dlg.open()
        self._login_dialog = dlg
        return None

    def _ask_create_study(self, where: str) -> None:
        """No study at the chosen place: create one only if the user says so."""
        from PySide6.QtWidgets import QDialog, QLabel, QPushButton, QVBoxLayout

        box = QDialog(self)
        box.setObjectName("createStudyBox")
        box.setWindowTitle("No study here")
        lay = QVBoxLayout(box)
        text = QLabel(f"<b>There is no study at {where}.</b><br>If the study is elsewhere (a shared "
                      "drive that is not connected?), choose its folder in Settings. Only create a "
                      "new study for a new project.")
        text.setWordWrap(True)
        lay.addWidget(text)
        create = QPushButton(f"Create a new study here: {where}")
        create.setObjectName("createStudy")
        settings = QPushButton("Open Settings")
        settings.setObjectName("createStudySettings")
        cancel = QPushButton("Cancel")
        cancel.setObjectName("cancelCreate")
        for b in (cancel, settings, create):
            lay.addWidget(b)
        cancel.setDefault(True)
        cancel.clicked.connect(box.reject)
        settings.clicked.connect(lambda: (box.accept(), self.open_settings()))
        create.clicked.connect(lambda: (box.accept(), self._create_study()))
        box.open()
        self._create_box = box

    def _create_study(self) -> None:
        from bctscan_ui import studyloc
        from bctscan_ui.study import StudyAdapter

        try:
            self._study = StudyAdapter(studyloc.create(self.settings.study))
        except Exception as exc:
            self.fail(exc, "The study could not be created")
            return
        log.info("new study created at %s", studyloc.display(self.settings.study))
        self.study_for_ui()  # the first-run form: the administrator account

    def login(self, username: str, password: str) -> None:
        """Log in without the dialog (tests, scripted demos)."""
        self._logged_in(self.study().login(username, password))

    def _logged_in(self, op) -> None:
        self.settings.operator = op.username
        self.operator_label.setText(f"{op.username} ({op.role})")
        self.login_button.hide()
        self.action_logout.setEnabled(True)
        self.action_accounts.setEnabled(op.role == "admin")
        if self.session.state in (PATIENT_STATE, VISIT, CLEARED, SAVED):
            self.patient_panel.message.setText(f"Logged in as {op.username}. Type the patient's study ID.")
            self.patient_panel.id_edit.setFocus()
        self.idle.restart()
        self._render()

    def logout(self) -> None:
        """Log out: the scan in progress is discarded and the patient cleared."""
        if "accept" in self.jobs:
            return
        self.go_patient()
        if self._study is not None:
            self._study.study.logout()
        self._logged_out("Logged out. Log in (top right) to scan.")

    def _logged_out(self, message: str) -> None:
        self.operator_label.setText("Not logged in")
        self.login_button.show()
        self.action_logout.setEnabled(False)
        self.action_accounts.setEnabled(False)
        self.idle.stop()
        self.patient_panel.clear(message)
        self._render()

    def _close_study(self) -> None:
        if self._study is not None:
            self._study.close()
            self._study = None
        self.operator_label.setText("Not logged in")
        self.login_button.show()
        if hasattr(self, "action_logout"):
            self.action_logout.setEnabled(False)
            self.action_accounts.setEnabled(False)

    # ------------------------------------------------------------------ idle lock
    def lock(self) -> None:
        """Cover the window until the operator's password is typed again (the scan stays)."""
        if not self.logged_in or getattr(self, "_lock_dialog", None) is not None:
            return
        from bctscan_ui.lock import LockDialog

        username = self._study.operator.username
        dlg = LockDialog(self._study, username, self.settings.idle_lock_minutes, self)
        dlg.unlocked.connect(self._unlocked)
        dlg.switch_user.connect(self._switch_user)
        # nothing of the patient stays on screen behind the dialog
        self.stack.hide()
        self.locked_cover.show()
        self.who.setText("Locked")
        dlg.open()
        self._lock_dialog = dlg
        log.info("locked after %g minutes without use", self.settings.idle_lock_minutes)

    def _uncover(self) -> None:
        self.locked_cover.hide()
        self.stack.show()
        self._render()
        if self.session.state == RESULT_STATE:
            self.result_view.restart_guard()

    def _unlocked(self) -> None:
        self._lock_dialog = None
        self._uncover()
        self.idle.restart()
        log.info("unlocked by %s", getattr(self._study.operator, "username", "?"))

    def _switch_user(self) -> None:
        self._lock_dialog = None
        self._uncover()
        self.logout()
        self.study_for_ui()

    def open_accounts(self) -> None:
        if not self.logged_in or self._study.operator.role != "admin":
            return
        from bctscan_ui.accounts import AccountsDialog

        dlg = AccountsDialog(self._study.study, self)
        dlg.open()
        self._dialog = dlg

    # ------------------------------------------------------------------ rig
    def _run(self, key: str, fn, *, done=None, failed=None, cancelled=None, progress=None,
             quiet: bool = False) -> Job | None:
        if self._closing:
            return None
        job = Job(fn, name=key, parent=self, quiet=quiet)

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
            from bctscan_ui.rigs import open_rig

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
        from bctscan_ui.rigs import RigHandle

        self.fail(exc, "The rig could not be opened")
        self._rig_opened(RigHandle(None, "none", problems=[f"no rig: {exc}"]))

    def refresh_status(self) -> None:
        if "status" in self.jobs or "capture" in self.jobs:
            return
        handle, calib, note = self.handle, self.settings.calibration, self.projector.note

        def work(progress, cancel):
            from bctscan_ui.rig_status import calibration_item, collect_state

            state = collect_state(handle, calib, note)
            _, _, cal = calibration_item(calib)
            return state, cal

        self._run("status", work, done=self._status_ready, quiet=True)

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
        if not why and not self.logged_in:
            why = "Log in to capture (the button at the top right)."
        if not why and not self.session.can_capture:
            why = "Choose the patient and visit first."
        self.capture_page.set_blocked(why)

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
        pages = {PATIENT_STATE: PATIENT, VISIT: PATIENT, CLEARED: PATIENT, SAVED: PATIENT,
                 POSITIONING: CAPTURE, CAPTURED: REVIEW, QA_STATE: REVIEW, PROCESSING: REVIEW,
                 RESULT_STATE: RESULT}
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

        box = QMessageBox(QMessageBox.Icon.Question, "Drop this scan?",
                          f"The scan of {self.session.patient_id} is not saved. Drop it and change "
                          "patient?", parent=self)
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
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.clear()
        self.patient_panel.clear("Type the patient's study ID.")
        self.stage_changed.emit("patient")

    def back_to_visits(self) -> None:
        """Back from the capture screen to this patient's visits (the patient stays)."""
        if "accept" in self.jobs or "capture" in self.jobs or self.session.state not in (POSITIONING, CAPTURED, QA_STATE, RESULT_STATE):
            return
        if "process" in self.jobs:
            self.cancel_processing()
        self.preview_timer.stop()
        self.projector.hide()
        self.result_view.clear()
        self._discard_scan()
        self.session.back_to_visit()
        self.patient_panel.message.setText(f"Choose or add the visit for {self.session.patient_id}.")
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
            self.patient_panel.message.setText("Find the patient again (press Find / create), then "
                                               "choose the visit.")
            return
        self.go_capture()

    def go_capture(self) -> None:
        self.result_view.clear()
        self.capture_page.title.setText(f"Position the patient ({self.patient.study_id})"
                                        if self.patient else "Position the patient")
        self._render()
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

        self._run("preview", work, done=show, failed=lambda exc: log.warning("preview failed: %s", exc),
                  quiet=True)

    def capture(self) -> None:
        if ("capture" in self.jobs or self.capture_blocker() or not self.session.can_capture
                or not self.logged_in):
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

            from bctscan_ui.procworker import shared

            progress("shoot", 0.0)
            try:
                shot = rig.capture(render_slide(rig.profile.pattern))
            finally:
                projector.hide()
            progress("save", 0.5)
            from bctscan_ui.rigs import capture_extras

            folder = write_capture(dest, shot, rig.profile, extra_files=capture_extras(rig),
                                   meta={"calibration_id": calib_id, "visit_id": visit_id,
                                         "app": "bctscan-gui"})
            left, right = folder.read("left"), folder.read("right")
            progress("check", 0.8)
            qa = shared().call("bctscan.recon:run_capture_checks", left, right, shot.skew_s)
            from bctscan_ui.capture import thumbnail

            out = Shot(folder, left, right, qa, shot.skew_s)
            out.thumbs = (thumbnail(left), thumbnail(right))  # scaled here, not on the GUI thread
            return out

        taken_for = (self.session.patient_id, visit_id)
        self._run("capture", work, done=lambda shot: self._captured(shot, taken_for),
                  failed=self._capture_failed)

    def _capture_failed(self, exc) -> None:
        self.capture_page.set_busy(False)
        self._update_capture_enabled()
        self.fail(exc, "The picture could not be taken")
        self.refresh_status()

    def _captured(self, shot: Shot, taken_for=None) -> None:
        self.capture_page.set_busy(False)
        now = (self.session.patient_id, getattr(self.visit, "id", None))
        if self.session.state != POSITIONING or (taken_for is not None and taken_for != now):
            # the nurse left the capture screen meanwhile (maybe for another patient): these
            # pictures belong to nobody on screen now
            log.info("pictures taken for %s dropped: the session moved on", taken_for)
            remove_working_capture(shot.folder.path, self.settings.captures_dir)
            self._update_capture_enabled()
            return
        self.review_page.reset()
        self.review_page.lay_out_stages(self._has_previous_visit())
        self.session.captured(shot)
        log.info("captured %s; QA %s", shot.folder.path, shot.qa.as_dict()["checks"])
        self.review_page.set_images(*getattr(shot, "thumbs", (shot.left, shot.right)))
        self.review_page.set_qa(shot.qa)
        self.session.checked()
        self.stage_changed.emit("review")
        if shot.qa.ok:
            QTimer.singleShot(50, self.process)  # after the review page is on screen

    def retake(self) -> None:
        if "accept" in self.jobs or self.session.state not in (CAPTURED, QA_STATE, PROCESSING, RESULT_STATE):
            return
        if "process" in self.jobs:
            self.cancel_processing()
        self._discard_scan()
        self.session.retake()
        self.go_capture()

    def process(self) -> None:
        if self.session.state != QA_STATE or "process" in self.jobs:
            return
        if self.calibration is None:
            self.fail(RuntimeError("no calibration"), "No calibration")
            return
        scan = self.session.processing()
        shot, calib = scan.shot, self.calibration
        patient, visit = self.patient, self.visit
        study = self._study

        def work(progress, cancel):
            from bctscan_ui.procworker import shared

            prev = self._previous_surface(study, patient, visit)  # store reads, off the GUI thread
            # surface, then the comparisons (last visit, reference/truth, contour error), all in
            # the worker process; the 3D view is only put in the window once they are done
            return shared().call("bctscan_ui.processing:process_shot", shot.left, shot.right, calib,
                                 progress=progress, cancel=cancel, previous=prev,
                                 side_path=shot.folder.side_path, capture_dir=shot.folder.path)

        self.review_page.set_processing(True, with_previous=self._has_previous_visit())
        self.stage_changed.emit("processing")
        self._t_process = time.perf_counter()
        self._run("process", work, done=lambda out: self._processed(scan, out),
                  failed=self._process_failed, cancelled=self._process_cancelled,
                  progress=self.review_page.stages.update_stage)

    def _has_previous_visit(self) -> bool:
        """True when an earlier visit of this patient exists (the comparison is a stage then)."""
        visits = getattr(self.patient_panel, "visits", []) or []
        return any(getattr(v, "captures", 0) and getattr(v, "id", None) != getattr(self.visit, "id", None)
                   for v in visits)

    def cancel_processing(self) -> None:
        job = self.jobs.get("process")
        if job is not None:
            job.cancel()
            self.review_page.set_message("Cancelling…")

    def _process_cancelled(self) -> None:
        if self.session.state == PROCESSING:
            self.session.processing_stopped()
        self.review_page.set_processing(False)
        self.review_page.set_cancelled()
        self._update_title()
        self.stage_changed.emit("cancelled")

    def _process_failed(self, exc) -> None:
        if self.session.state == PROCESSING:
            self.session.processing_stopped()
        self.review_page.set_processing(False)
        self.review_page.set_message("The surface could not be computed. Please retake.")
        self.review_page.title.setText("Please retake: the surface could not be computed.")
        self._update_title()
        self.fail(exc, "Processing failed")
        self.stage_changed.emit("failed")

    def _processed(self, scan, out) -> None:
        self.stage_changed.emit("surface-ready")
        self.review_page.stages.finish()
        self.review_page.set_processing(False)
        try:
            self.session.processed(scan, out)
        except SessionError:  # a result for a scan that was retaken meanwhile
            log.info("result of an earlier scan ignored")
            return
        t0, self._t_process = self._t_process, None
        took = time.perf_counter() - t0 if t0 is not None else None  # the whole wait
        if took is not None and not out.view.summary.startswith("Ready in"):
            out.view.summary = f"Ready in {took:.0f} s. " + out.view.summary
        verdict = judge(out.recon, getattr(out.view.contour, "error", None), scan.shot.qa.failed())
        self.verdict = verdict
        who = f"{self.patient.study_id} · {self.visit.label}" if self.patient else ""
        self.result_view.set_result(out.view, f"Result {who}", verdict=verdict)
        self.stage_changed.emit("result")

    def _previous_surface(self, study, patient, visit):
        """(vertices, faces, label) of this patient's latest earlier accepted surface, or None."""
        if study is None or patient is None or visit is None:
            return None
        try:
            return study.previous_surface(patient, visit)
        except Exception:
            log.exception("previous surface lookup failed")
            return None

    def accept(self) -> None:
        """Accept and save; a surface whose verdict is not good needs "Save anyway" first."""
        if self.session.state != RESULT_STATE or "accept" in self.jobs or not self.result_view.ready():
            return
        if not self.result_view.good:
            self._confirm_save_anyway()
            return
        self._save()

    def _confirm_save_anyway(self) -> None:
        from PySide6.QtWidgets import QMessageBox

        box = QMessageBox(QMessageBox.Icon.Warning, "Save this surface anyway?",
                          "This surface did not pass its own check. A retake is better.", parent=self)
        box.setObjectName("saveAnywayBox")
        box.setInformativeText(self.result_view.verdict.text())
        retake = box.addButton("Retake", QMessageBox.ButtonRole.RejectRole)
        anyway = box.addButton("Save anyway", QMessageBox.ButtonRole.AcceptRole)
        anyway.setObjectName("saveAnyway")
        box.setDefaultButton(retake)
        box.setEscapeButton(retake)

        def chosen(button) -> None:
            if button is anyway:
                self._save(anyway=True)
            else:
                self.retake()

        box.buttonClicked.connect(chosen)
        box.open()
        self._confirm_box = box

    def _save(self, anyway: bool = False) -> None:
        try:
            patient, visit, scan = self.session.save_target()
        except SessionError as exc:
            log.error("save refused: %s", exc)
            self.fail(exc, "Not saved")
            return
        study = self.study()
        if study is None or study.operator is None:
            self.fail(RuntimeError("not logged in"), "Log in to save")
            return
        self.result_view.set_saving(True)
        recon = self.session.recon
        calib_path = self.settings.calibration
        metrics = dict(self.output.metrics) if self.output is not None else {}
        if self.verdict is not None:
            metrics["verdict"] = self.verdict.as_dict()  # what the nurse was told
        if anyway:
            metrics["saved_despite_verdict"] = True
        shot = scan.shot

        def work(progress, cancel):
            return study.save_result(patient, visit, shot.folder, shot.qa.as_dict(), recon, calib_path,
                                     metrics=metrics)

        self._run("accept", work, done=lambda saved: self._accepted(scan, saved), failed=self._accept_failed)

    def _accept_failed(self, exc) -> None:
        self.result_view.set_saving(False)
        self.fail(exc, "The result could not be saved")

    def _accepted(self, scan, saved) -> None:
        log.info("accepted and stored: %s", saved)
        who = f"{scan.patient_id}, {getattr(self.visit, 'label', '')}"
        self.session.saved(scan, saved)
        self.result_view.clear()
        remove_working_capture(getattr(scan.shot.folder, "path", None), self.settings.captures_dir)
        self.session.clear()
        self.patient_panel.clear(f"Saved: {who}. Type the next patient's study ID.")
        self.stage_changed.emit("saved")

    # ------------------------------------------------------------------ closing
    def closeEvent(self, event) -> None:  # noqa: N802
        self._closing = True
        self.idle.stop()
        from PySide6.QtWidgets import QApplication

        QApplication.instance().removeEventFilter(self.idle)
        QApplication.instance().removeEventFilter(self)
        self.status_timer.stop()
        self.preview_timer.stop()
        from bctscan_ui.procworker import stop_shared

        for job in list(self.jobs.values()):
            job.cancel()
        stop_shared()  # ends the worker process: a call waiting on it returns at once
        cancel_all(wait_ms=60000)
        self.projector.window.close()
        self.result_view.mesh_view.close_view()
        self._close_study()
        super().closeEvent(event)
