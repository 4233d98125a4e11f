"""The main window's study access: opening the study, login and logout, the idle lock.

Part of :class:`ui.main_window.MainWindow` (a mixin over its widgets and settings).
"""

from __future__ import annotations

import logging

from .session import (
    CLEARED,
    SAVED,
    VISIT,
)
from .session import PATIENT as PATIENT_STATE
from .session import RESULT as RESULT_STATE
from .window_common import WindowPart

log = logging.getLogger("bctscan_ui.main")


class StudyAccessMixin(WindowPart):
    """Opening the study, logging in and out, and the idle lock."""

    # ------------------------------------------------------------------ study store
    def study(self):
        """The study store adapter, opened on first use (SQLAlchemy is not a start-up cost).

        Never creates a study: a location without one raises :class:`ui.studyloc.MissingStudy`
        (:meth:`study_for_ui` then asks whether to create one there).
        """
        if self._study is None:
            from . import studyloc
            from .study import StudyAdapter

            self._study = StudyAdapter(studyloc.open_existing(self.settings.study))
        return self._study

    @property
    def logged_in(self) -> bool:
        return self._study is not None and self._study.operator is not None

    def study_for_ui(self, then=None):
        """The study if someone is logged in; otherwise open the login dialog and return None."""
        from .studyloc import MissingStudy

        try:
            adapter = self.study()
        except MissingStudy as exc:
            self._ask_create_study(exc.where)
            return None
        except Exception as exc:  # noqa: BLE001  the database may raise its own errors; all are shown
            self.fail(exc, "The study could not be opened")
            return None
        if adapter.operator is not None:
            return adapter
        from .login import LoginDialog
        from .studyloc import display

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
        text = QLabel(
            f"<b>There is no study at {where}.</b><br>If the study is elsewhere (a shared "
            "drive that is not connected?), choose its folder in Settings. Only create a "
            "new study for a new project."
        )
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
        for button, then in ((settings, self.open_settings), (create, self._create_study)):
            button.clicked.connect(box.accept)  # first the box closes, then the answer
            button.clicked.connect(lambda _checked=False, then=then: then())
        box.open()
        self._create_box = box

    def _create_study(self) -> None:
        from . import studyloc
        from .study import StudyAdapter

        try:
            self._study = StudyAdapter(studyloc.create(self.settings.study))
        except Exception as exc:  # noqa: BLE001  the database may raise its own errors; all are shown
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
            self.patient_panel.message.setText(
                f"Logged in as {op.username}. Type the patient's study ID."
            )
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
        from .lock import LockDialog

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
        from .accounts import AccountsDialog

        dlg = AccountsDialog(self._study.study, self)
        dlg.open()
        self._dialog = dlg
