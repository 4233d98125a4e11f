"""Settings: rig profile, virtual scene, projector screen, calibration, folders."""

from __future__ import annotations

from typing import Any, cast

from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from .settings import Settings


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
        from bctscan.sim import SCENES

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
        form.addRow(
            "Rig profile",
            _path_row(
                self.profile,
                lambda: self._pick_file(self.profile, "Rig profile (*.json *.yaml *.yml)"),
            ),
        )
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
        # (named like QWidget.screen(), which this dialog never calls: the tests read it)
        self.screen: QComboBox = QComboBox()  # type: ignore[assignment]
        self.screen.setObjectName("projectorScreen")
        self._fill_screens()
        self.show_slide = QPushButton("Show slide")
        self.show_slide.setObjectName("showSlide")
        self.show_slide.setCheckable(True)
        self.show_slide.setToolTip(
            "Show the stripe slide on the chosen screen, to check the projector "
            "and its focus; click again to hide it"
        )
        self.show_slide.toggled.connect(self._toggle_slide)
        self.screen.currentIndexChanged.connect(self._screen_changed)
        self.slide_note = QLabel("")
        self.slide_note.setObjectName("slideNote")
        self.slide_note.setWordWrap(True)
        self._projector: Any = None  # ui.projector.QtProjector while the slide is shown
        row = QWidget()
        lay = QHBoxLayout(row)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.screen, 1)
        lay.addWidget(self.show_slide)
        form.addRow("Projector screen", row)
        form.addRow("", self.slide_note)
        app = cast(QGuiApplication, QGuiApplication.instance())
        app.screenAdded.connect(self._screens_changed)
        app.screenRemoved.connect(self._screens_changed)
        self.calib = QLineEdit(settings.calibration)
        form.addRow(
            "Calibration",
            _path_row(self.calib, lambda: self._pick_file(self.calib, "Calibration (*.json)")),
        )
        self.captures = QLineEdit(settings.captures_dir)
        form.addRow(
            "Captures folder", _path_row(self.captures, lambda: self._pick_dir(self.captures))
        )
        self.study = QLineEdit(settings.study)
        self.study.setToolTip(
            "A folder for a local study, or a database URL for a shared study server"
        )
        form.addRow(
            "Study (folder or URL)", _path_row(self.study, lambda: self._pick_dir(self.study))
        )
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
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        outer.addWidget(buttons)

    # -- projector screen -------------------------------------------------------------------
    def _fill_screens(self) -> None:
        """Items: "last screen", each connected screen by name, and the remembered projector
        screen when it is not connected (so that saving does not forget it)."""
        name = self.settings.projector_screen_name
        self.screen.blockSignals(True)
        self.screen.clear()
        self.screen.addItem("Last screen (usually the projector)", (-1, ""))
        current = 0
        for i, sc in enumerate(QGuiApplication.screens()):
            g = sc.geometry()
            self.screen.addItem(
                f"Screen {i + 1}: {sc.name()} ({g.width()}x{g.height()})", (i, sc.name())
            )
            if name and sc.name() == name or not name and i == self.settings.projector_screen:
                current = self.screen.count() - 1
        if name and not any(sc.name() == name for sc in QGuiApplication.screens()):
            self.screen.addItem(f"{name} (not connected)", (-1, name))
            current = self.screen.count() - 1
        self.screen.setCurrentIndex(current)
        self.screen.blockSignals(False)

    def chosen_screen(self) -> tuple[int, str]:
        """(index, name) of the chosen projector screen; (-1, "") for the last screen."""
        data = self.screen.currentData()
        return (int(data[0]), str(data[1])) if data else (-1, "")

    def _screens_changed(self, _screen=None) -> None:
        keep = self.chosen_screen()[1]
        self._fill_screens()
        if keep:
            for k in range(self.screen.count()):
                if self.screen.itemData(k)[1] == keep:
                    self.screen.setCurrentIndex(k)
                    break
        if self._projector is not None:
            self.slide_note.setText(self._projector.note)

    def _screen_changed(self, _i: int) -> None:
        if self.show_slide.isChecked():  # show it where it was moved to
            self._toggle_slide(False)
            self._toggle_slide(True)

    def _slide(self):
        from bctscan.errors import InputError
        from bctscan.rig import RigProfile, render_slide

        pattern = RigProfile().pattern
        path = self.profile.text().strip()
        if path:
            try:
                pattern = RigProfile.load(path).pattern
            except InputError as exc:  # a broken profile: the default slide, and say so
                self.slide_note.setText(
                    f"the rig profile cannot be read ({exc}); showing the default slide"
                )
        return render_slide(pattern)

    def _toggle_slide(self, on: bool) -> None:
        from .projector import QtProjector

        if self._projector is not None:
            self._projector.close()
            self._projector.deleteLater()
            self._projector = None
        if on:
            index, name = self.chosen_screen()
            self._projector = QtProjector(index, self, screen_name=name)
            self._projector.screen_lost.connect(self.slide_note.setText)
            self._projector.screen_back.connect(self.slide_note.setText)
            self.slide_note.setText("")
            self._projector.show(self._slide())
            note = self._projector.note
            self.slide_note.setText(
                note if not self.slide_note.text() else self.slide_note.text() + "; " + note
            )
            self.show_slide.setText("Hide slide")
        else:
            self.slide_note.setText("")
            self.show_slide.setText("Show slide")

    def done(self, result: int) -> None:
        if self.show_slide.isChecked():
            self.show_slide.setChecked(False)
        super().done(result)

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
        s.projector_screen, s.projector_screen_name = self.chosen_screen()
        s.calibration = self.calib.text().strip()
        s.captures_dir = self.captures.text().strip()
        s.study = self.study.text().strip()
        s.operator = self.operator.text().strip()
        s.idle_lock_minutes = self.idle_lock.value()
        super().accept()
