"""Reprocess: any image pair from disk, with a calibration, into the same result view."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtWidgets import QFileDialog, QPushButton, QWidget

from bctscan.errors import BctscanError

from . import errors
from .offline import OfflineWindow, PathField
from .settings import Settings

IMAGES = "Images (*.jpg *.jpeg *.png *.tif *.tiff)"


class ReprocessDialog(OfflineWindow):
    def __init__(self, settings: Settings, parent: QWidget | None = None) -> None:
        super().__init__("Reprocess an image pair", parent)
        self.setObjectName("reprocessDialog")
        self.settings = settings
        self.capture = PathField(
            folder=True,
            placeholder="a capture folder (fills in left and right)",
            name="reprocessCapture",
        )
        self.capture.edit.editingFinished.connect(self.fill_from_capture)
        self.left = PathField(filt=IMAGES, name="reprocessLeft")
        self.right = PathField(filt=IMAGES, name="reprocessRight")
        self.calib = PathField(
            settings.calibration, filt="Calibration (*.json)", name="reprocessCalib"
        )
        self.params = PathField(
            filt="Parameters (*.json *.yaml *.yml)",
            placeholder="default parameters",
            name="reprocessParams",
        )
        self.form.addRow("Capture folder", self.capture)
        self.form.addRow("Left image", self.left)
        self.form.addRow("Right image", self.right)
        self.form.addRow("Calibration", self.calib)
        self.form.addRow("Parameters", self.params)
        self.save_button = QPushButton("Save mesh as PLY…")
        self.save_button.setObjectName("saveMesh")
        self.save_button.setEnabled(False)
        self.save_button.clicked.connect(self.save_mesh)
        self.form.addRow("", self.save_button)
        self.finished_run.connect(lambda how: self.save_button.setEnabled(how == "done"))

    def fill_from_capture(self) -> None:
        from bctscan.rig import CaptureFolder

        if not self.capture.text():
            return
        try:
            cf = CaptureFolder(Path(self.capture.text()))
        except (BctscanError, OSError, ValueError) as exc:
            errors.report(exc, title="Capture folder", parent=self)
            return
        self.left.setText(str(cf.left_path))
        self.right.setText(str(cf.right_path))

    def work(self):
        if self.capture.text() and not self.left.text():
            self.fill_from_capture()
        left, right, calib = self.left.text(), self.right.text(), self.calib.text()
        if not (left and right and calib):
            self.message.setText("Choose the left and right images and a calibration.")
            return None
        params_path = self.params.text() or None

        def fn(progress, cancel):
            from .procworker import shared

            return shared().call(
                "bctscan_ui.processing:reprocess_files",
                left,
                right,
                calib,
                params_path,
                progress=progress,
                cancel=cancel,
            )

        return fn

    def save_mesh(self) -> None:
        if self.output is None:
            return
        path, _ = QFileDialog.getSaveFileName(self, "Save the mesh", "mesh.ply", "PLY (*.ply)")
        if path:
            try:
                self.output.recon.save_ply(path)
                self.message.setText(f"Saved {path}")
            except (BctscanError, OSError) as exc:
                errors.report(exc, title="Saving the mesh", parent=self)
