"""The main window's menus (File, Tools, Help) and the dialogs they open.

Part of :class:`ui.main_window.MainWindow` (a mixin over its widgets and settings).
"""

from __future__ import annotations

import logging

from PySide6.QtCore import QUrl
from PySide6.QtGui import QAction, QDesktopServices, QKeySequence

from .window_common import WindowPart

log = logging.getLogger("bctscan_ui.main")


class MenusMixin(WindowPart):
    """The menu bar of the main window and its Tools dialogs."""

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
        from .logsetup import log_path

        QDesktopServices.openUrl(QUrl.fromLocalFile(str(log_path().parent)))

    def open_settings(self) -> None:
        from .settings_dialog import SettingsDialog

        dlg = SettingsDialog(self.settings, self)
        before = self._settings_snapshot()
        dlg.accepted.connect(lambda: self.on_settings_changed(before))
        dlg.open()
        self._dialog = dlg

    def _settings_snapshot(self) -> dict:
        s = self.settings
        return {
            "study": s.study,
            "rig": (s.rig_profile, s.scene, s.scale),
            "calibration": s.calibration,
        }

    def on_settings_changed(self, before: dict | None = None) -> None:
        """Apply saved settings. Only a different study logs out, and it says so."""
        before = before or {}
        now = self._settings_snapshot()
        self.projector.screen_index = self.settings.projector_screen
        self.idle.set_minutes(self.settings.idle_lock_minutes)
        if not self.logged_in:
            self.idle.stop()
        if now["study"] != before.get("study", now["study"]):
            from .studyloc import display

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
        from .calib_wizard import CalibrationWizard

        dlg = CalibrationWizard(
            self.settings, rig=self.handle.rig if self.handle else None, parent=self
        )
        dlg.saved.connect(lambda _path: self.refresh_status())
        dlg.show()
        self._dialog = dlg

    def open_reprocess(self) -> None:
        from .reprocess import ReprocessDialog

        dlg = ReprocessDialog(self.settings, self)
        dlg.show()
        self._dialog = dlg

    def open_validation(self) -> None:
        from .validation import ValidationWindow

        dlg = ValidationWindow(self.settings, self)
        dlg.show()
        self._dialog = dlg
