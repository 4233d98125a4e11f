"""Settings: rig profile, virtual scene, projector screen, calibration, folders."""

from __future__ import annotations

from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import (
    QComboBox, QDialog, QDialogButtonBox, QDoubleSpinBox, QFileDialog, QFormLayout, QHBoxLayout,
    QLabel, QLineEdit, QPushButton, QVBoxLayout, QWidget,
)

from bctscan_ui.settings import Settings


def _path_row(edit: QLineEdit, pick) -> QWidget:
    w = QWidget()
    lay = QHBoxLayout(w)
    lay.setContentsMargins(0, 0, 0, 0)
    lay.addWidget(edit, 1)
    b = QPushButton("Choose…")
    b.clicked.connect(pick)
    lay.addWidget(b)
    return w


def scene_names() -> list[str]:
    try:
        from bctscan.sim import SCENES  # type: ignore[attr-defined]

        return list(SCENES)
    except (ImportError, AttributeError):
        return ["default", "hard"]


class SettingsDialog(QDialog):
    def __init__(self, settings: Settings, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("settingsDialog")
        self.setWindowTitle("Settings")
        self.setMinimumWidth(720)
        self.settings = settings
        outer = QVBoxLayout(self)
        form = QFormLayout()
        outer.addLayout(form)

        self.profile = QLineEdit(settings.rig_profile)
        self.profile.setPlaceholderText("empty: use connected cameras, else the virtual rig")
        form.addRow("Rig profile", _path_row(self.profile, lambda: self._pick_file(
            self.profile, "Rig profile (*.json *.yaml *.yml)")))
        self.scene = QComboBox()
        self.scene.setEditable(True)
        self.scene.addItems(scene_names())
        self.scene.setCurrentText(settings.scene)
        form.addRow("Virtual rig scene", self.scene)
        self.scale = QDoubleSpinBox()
        self.scale.setRange(0.1, 1.0)
        self.scale.setSingleStep(0.25)
        self.scale.setValue(settings.scale)
        form.addRow("Virtual image scale", self.scale)
        self.screen = QComboBox()
        self.screen.addItem("Last screen (usually the projector)", -1)
        for i, s in enumerate(QGuiApplication.screens()):
            g = s.geometry()
            self.screen.addItem(f"Screen {i + 1}: {s.name()} ({g.width()}x{g.height()})", i)
        idx = self.screen.findData(settings.projector_screen)
        self.screen.setCurrentIndex(max(0, idx))
        form.addRow("Projector screen", self.screen)
        self.calib = QLineEdit(settings.calibration)
        form.addRow("Calibration", _path_row(self.calib, lambda: self._pick_file(
            self.calib, "Calibration (*.json)")))
        self.captures = QLineEdit(settings.captures_dir)
        form.addRow("Captures folder", _path_row(self.captures, lambda: self._pick_dir(self.captures)))
        self.study = QLineEdit(settings.study)
        self.study.setToolTip("A folder for a local study, or a database URL for a shared study server")
        form.addRow("Study (folder or URL)", _path_row(self.study, lambda: self._pick_dir(self.study)))
        self.operator = QLineEdit(settings.operator)
        self.operator.setPlaceholderText("your user name in the study")
        form.addRow("Operator", self.operator)
        self.idle_lock = QDoubleSpinBox()
        self.idle_lock.setObjectName("idleLock")
        self.idle_lock.setRange(0.0, 240.0)
        self.idle_lock.setDecimals(0)
        self.idle_lock.setSuffix(" min")
        self.idle_lock.setSpecialValueText("never")
        self.idle_lock.setValue(settings.idle_lock_minutes)
        form.addRow("Lock when unused for", self.idle_lock)
        where = QLabel(f"Saved in {settings.path()}")
        where.setWordWrap(True)
        where.setObjectName("settingsPath")
        outer.addWidget(where)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        outer.addWidget(buttons)

    def _pick_file(self, edit: QLineEdit, filt: str) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Choose a file", edit.text(), filt)
        if path:
            edit.setText(path)

    def _pick_dir(self, edit: QLineEdit) -> None:
        path = QFileDialog.getExistingDirectory(self, "Choose a folder", edit.text())
        if path:
            edit.setText(path)

    def accept(self) -> None:
        s = self.settings
        s.rig_profile = self.profile.text().strip()
        s.scene = self.scene.currentText().strip() or "default"
        s.scale = self.scale.value()
        s.projector_screen = int(self.screen.currentData())
        s.calibration = self.calib.text().strip()
        s.captures_dir = self.captures.text().strip()
        s.study = self.study.text().strip()
        s.operator = self.operator.text().strip()
        s.idle_lock_minutes = self.idle_lock.value()
        super().accept()
