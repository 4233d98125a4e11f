"""The main window: patient -> capture -> check -> process -> result -> accept.

Pages (a QStackedWidget) follow the nurse's day; the rig status bar is always visible at the
bottom. Every long step runs in a :class:`ui.workers.Job`; the GUI thread only lays out
widgets. Researcher/engineer screens (calibration, reprocess, mannequin validation, settings)
live in the Tools menu.

The window is assembled from its parts: the menus (``ui.menus``), the study access and idle
lock (``ui.study_access``), the pages of the capture flow driven by the capture session and
the visit history (``ui.pages``), the registry of running jobs (``ui.jobs``); this module
builds the widgets and holds the keyboard, the rig and closing.
"""

from __future__ import annotations

import logging

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QPushButton,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from . import errors
from .capture import CapturePage
from .jobs import JobRegistry
from .menus import MenusMixin
from .pages import PagesMixin
from .patient import PatientPanel
from .projector import QtProjector
from .result import ResultView
from .review import ReviewPage
from .rig_status import RigStatusBar
from .session import (
    PROCESSING,
    Session,
)
from .session import QA as QA_STATE
from .session import RESULT as RESULT_STATE
from .settings import Settings
from .study_access import StudyAccessMixin
from .window_common import (  # noqa: F401  (re-exported: tests and ui.session name them here)
    CAPTURE,
    DEFAULT_SIZE,
    PATIENT,
    PREVIEW_INTERVAL_MS,
    RESULT,
    REVIEW,
    STATUS_INTERVAL_MS,
    Shot,
    default_size,
    remove_working_capture,
)
from .workers import Job, cancel_all

log = logging.getLogger("bctscan_ui.main")


class MainWindow(MenusMixin, StudyAccessMixin, PagesMixin, QMainWindow):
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
        self.jobs = JobRegistry(self, lambda exc: self.fail(exc))  # noqa: PLW0108  late-bound: fail may be replaced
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
        self.login_button.clicked.connect(lambda: self.study_for_ui())  # noqa: PLW0108  drops clicked's bool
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
        self.patient_panel.open_requested.connect(self.open_visit_result)
        self.patient_panel.visits_loaded.connect(self.on_visits_loaded)
        self.session.subscribe(self._render)
        self.capture_page.capture_requested.connect(self.capture)
        self.capture_page.back_requested.connect(self.back_to_visits)
        self.capture_page.exposure.check_requested.connect(self.exposure_check)
        self.capture_page.exposure.cancel_requested.connect(self.cancel_exposure_check)
        self.capture_page.exposure.apply_requested.connect(self.apply_exposure)
        self.review_page.retake_requested.connect(self.retake)
        self.review_page.process_requested.connect(self.process)
        self.review_page.cancel_requested.connect(self.cancel_processing)
        self.result_view.accept_requested.connect(self.accept)
        self.result_view.retake_requested.connect(self.retake)
        self.result_view.report_requested.connect(self.report_after_save)
        self.result_view.landmark_panel.save_requested.connect(self.keep_landmarks)
        self.result_view.landmark_panel.saved.connect(self.landmarks_saved)
        self.result_view.back_requested.connect(self.back_to_visits)
        self.status_bar.recheck.connect(self.reopen_rig)

        self._build_menus()
        self._build_keys()
        from .lock import IdleWatcher

        self.idle = IdleWatcher(self.settings.idle_lock_minutes, self)
        self.idle.idle.connect(self.lock)
        self.idle.stop()  # counts from the first login
        from PySide6.QtWidgets import QApplication

        app = QApplication.instance()
        assert app is not None  # a window is only made inside the application
        app.installEventFilter(self.idle)
        app.installEventFilter(self)  # Enter presses the focused button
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

            from .procworker import shared

            # the worker process: the pipeline and the comparisons run there
            shared().warm(
                ["bctscan.recon", "bctscan.assess", "bctscan.sim", "bctscan_ui.processing"]
            )
            # this process: the 3D view and the plots
            for name in (
                "trimesh",
                "matplotlib.figure",
                "matplotlib.backends.backend_qtagg",
                "pyvista",
                "pyvistaqt",
                "bctscan.recon",
                "bctscan.report",
            ):
                if cancel.is_set():
                    break
                importlib.import_module(name)
            return True

        def done(_):
            self.prewarmed = True
            if self.stack.currentIndex() == CAPTURE:
                QTimer.singleShot(0, self.result_view.prepare)

        self._run(
            "prewarm", work, done=done, failed=lambda exc: log.warning("prewarm failed: %r", exc)
        )

    # ------------------------------------------------------------------ keyboard
    def _build_keys(self) -> None:
        """Space captures (only where capturing is possible), Esc cancels processing, R
        retakes; Enter accepts on the result screen (see :meth:`keyPressEvent`)."""
        from PySide6.QtGui import QShortcut

        # the capture page's own Space shortcut gives way to this one: one place decides
        self.capture_page.shortcut.setEnabled(False)
        self.keys = {}
        for name, key, slot in (
            ("space", Qt.Key.Key_Space, self.on_space),
            ("escape", Qt.Key.Key_Escape, self.on_escape),
            ("retake", Qt.Key.Key_R, self.on_retake_key),
        ):
            sc = QShortcut(QKeySequence(key), self)
            sc.setContext(Qt.ShortcutContext.WindowShortcut)
            sc.activated.connect(slot)
            self.keys[name] = sc

    def eventFilter(self, obj, event) -> bool:
        """Enter on a focused button of this window presses it (only the key that reached the
        button itself: an Enter a line edit passed on never presses the next button)."""
        from PySide6.QtCore import QEvent
        from PySide6.QtWidgets import QPushButton

        if (
            event.type() == QEvent.Type.KeyPress
            and event.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter)
            and isinstance(obj, QPushButton)
            and obj.window() is self
            and obj.isEnabled()
            and obj.parent() is not self.result_view
            and not event.isAutoRepeat()
        ):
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
            self.session.state == RESULT_STATE and self.result_view.ready()
        ):
            self.retake()

    def keyPressEvent(self, event) -> None:
        """Enter presses the focused button (Space is the capture key only); on the result
        screen it accepts (once the input guard has passed)."""
        if (
            event.key() in (Qt.Key.Key_Return, Qt.Key.Key_Enter)
            and self.session.state == RESULT_STATE
        ):
            self.accept()
            event.accept()
            return
        super().keyPressEvent(event)

    # ------------------------------------------------------------------ errors
    def fail(self, exc: BaseException, title: str = "Problem") -> None:
        errors.report(exc, title=title, parent=self)

    # ------------------------------------------------------------------ rig
    def _run(
        self,
        key: str,
        fn,
        *,
        done=None,
        failed=None,
        cancelled=None,
        progress=None,
        quiet: bool = False,
    ) -> Job | None:
        """Start ``fn(progress, cancel)`` as the job of kind ``key`` (:class:`ui.jobs.JobRegistry`);
        nothing once the window is closing."""
        if self._closing:
            return None
        return self.jobs.start(
            key, fn, done=done, failed=failed, cancelled=cancelled, progress=progress, quiet=quiet
        )

    def reopen_rig(self) -> None:
        """(Re)detect cameras and open the rig off the GUI thread, then refresh the status."""
        if "rig" in self.jobs:
            return
        self.status_bar.set_checking()
        settings, projector = self.settings, self.projector
        opener = self._rig_opener

        def work(progress, cancel):
            from .exposure_check import stored_white_level, with_white_level
            from .rigs import open_rig

            if opener is not None:
                handle = opener(settings, projector)
            else:
                handle = open_rig(settings.rig_profile, settings.scene, settings.scale, projector)
            alpha = stored_white_level(settings.rig_profile)
            if (
                handle.rig is not None and alpha is not None
            ):  # the virtual rig's profile is its scene's
                handle.rig.profile = with_white_level(handle.rig.profile, alpha)
            return handle

        self._run("rig", work, done=self._rig_opened, failed=self._rig_failed)

    def _rig_opened(self, handle) -> None:
        self.handle = handle
        self._configured_for = None  # another rig (or the same, reopened): set its cameras again
        log.info("rig: %s %s %s", handle.kind, handle.note, handle.problems)
        self.rig_changed.emit()
        self.refresh_status()
        self.status_timer.start()
        if self.session.can_capture:
            self.configure_cameras()

    def _rig_failed(self, exc) -> None:
        from .rigs import RigHandle

        self.fail(exc, "The rig could not be opened")
        self._rig_opened(RigHandle(None, "none", problems=[f"no rig: {exc}"]))

    def refresh_status(self) -> None:
        if any(k in self.jobs for k in ("status", "capture", "exposure", "settings")):
            return
        handle, calib, note = self.handle, self.settings.calibration, self.projector.note

        def work(progress, cancel):
            from .rig_status import calibration_item, collect_state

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
            first = (
                self.rig_state.todo[0] if self.rig_state.todo else "see the red line at the bottom"
            )
            return "Cannot capture: " + first[0].lower() + first[1:]
        if self.calibration is None:
            return "Cannot capture without a calibration: Tools > Calibrate the cameras."
        return ""

    def _update_capture_enabled(self) -> None:
        if "capture" in self.jobs:
            return
        self._update_exposure_enabled()
        why = self.capture_blocker()
        if not why and ("exposure" in self.jobs or "exposure-apply" in self.jobs):
            why = "The exposure check is taking its test pairs (Cancel stops it)."
        if not why and "settings" in self.jobs:
            why = "Setting the cameras from the rig profile…"
        if not why and not self.logged_in:
            why = "Log in to capture (the button at the top right)."
        if not why and not self.session.can_capture:
            why = "Choose the patient and visit first."
        self.capture_page.set_blocked(why)

    # ------------------------------------------------------------------ closing
    def closeEvent(self, event) -> None:
        self._closing = True
        self.idle.stop()
        from PySide6.QtWidgets import QApplication

        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self.idle)
            app.removeEventFilter(self)
        self.status_timer.stop()
        self.preview_timer.stop()
        from .procworker import stop_shared

        for job in list(self.jobs.values()):
            job.cancel()
        stop_shared()  # ends the worker process: a call waiting on it returns at once
        cancel_all(wait_ms=60000)
        self.projector.window.close()
        self.result_view.mesh_view.close_view()
        self._close_study()
        super().closeEvent(event)
