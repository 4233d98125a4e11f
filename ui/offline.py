"""Shared parts of the offline screens (reprocess, mannequin validation): inputs, a worker
with per-stage progress and Cancel, and the same result view as the clinic flow."""

from __future__ import annotations

import time

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (
    QDialog,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from bctscan.errors import BctscanError

from . import errors
from .result import ResultView
from .review import StageProgress
from .workers import Job


class PathField(QWidget):
    """A line edit with a Choose… button (file or folder)."""

    def __init__(
        self,
        text: str = "",
        *,
        folder: bool = False,
        filt: str = "",
        placeholder: str = "",
        name: str = "",
    ) -> None:
        super().__init__()
        self.folder, self.filt = folder, filt
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.edit = QLineEdit(text)
        self.edit.setPlaceholderText(placeholder)
        if name:
            self.edit.setObjectName(name)
        lay.addWidget(self.edit, 1)
        b = QPushButton("Choose…")
        b.clicked.connect(self.choose)
        lay.addWidget(b)

    def choose(self) -> None:
        if self.folder:
            p = QFileDialog.getExistingDirectory(self, "Choose a folder", self.edit.text())
        else:
            p, _ = QFileDialog.getOpenFileName(self, "Choose a file", self.edit.text(), self.filt)
        if p:
            self.edit.setText(p)

    def text(self) -> str:
        return self.edit.text().strip()

    def setText(self, t: str) -> None:
        self.edit.setText(t)


class OfflineWindow(QDialog):
    """Inputs (a form, filled by subclasses) + Run/Cancel + progress + result view."""

    finished_run = Signal(str)  # "done" | "failed" | "cancelled"

    def __init__(self, title: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.resize(1200, 820)
        self.job: Job | None = None
        self.output = None
        outer = QVBoxLayout(self)
        self.form = QFormLayout()
        outer.addLayout(self.form)
        row = QHBoxLayout()
        self.run_button = QPushButton("Process")
        self.run_button.setObjectName("runButton")
        self.run_button.setProperty("primary", True)
        self.run_button.clicked.connect(self.run)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setObjectName("offlineCancel")
        self.cancel_button.setEnabled(False)
        self.cancel_button.clicked.connect(self.cancel)
        self.message = QLabel("")
        self.message.setObjectName("offlineMessage")
        self.message.setWordWrap(True)
        row.addWidget(self.run_button)
        row.addWidget(self.cancel_button)
        row.addWidget(self.message, 1)
        outer.addLayout(row)
        self.stages = StageProgress(compact=True)
        outer.addWidget(self.stages)
        # (named like QDialog.result(), which this window never uses: the tests read it)
        self.result: ResultView = ResultView(with_buttons=False)  # type: ignore[assignment]
        outer.addWidget(self.result, 1)
        self.numbers = QLabel("")
        self.numbers.setObjectName("numbers")
        self.numbers.setWordWrap(True)
        self.numbers.setTextInteractionFlags(
            self.numbers.textInteractionFlags().TextSelectableByMouse
        )
        outer.addWidget(self.numbers)

    def work(self):
        """Subclasses: return ``fn(progress, cancel) -> ProcessOutput`` or None (message shown)."""
        raise NotImplementedError

    def run(self) -> None:
        if self.job is not None and self.job.is_running():
            return
        try:
            fn = self.work()
        except (BctscanError, OSError, ValueError) as exc:
            errors.report(exc, title=self.windowTitle(), parent=self)
            return
        if fn is None:
            return
        self.stages.reset()
        self.message.setText("Processing…")
        self.run_button.setEnabled(False)
        self.cancel_button.setEnabled(True)
        self.run_started()
        self.job = Job(fn, "offline", self)
        self.job.progress.connect(self.stages.update_stage)
        self.job.done.connect(self._done)
        self.job.failed.connect(self._failed)
        self.job.cancelled.connect(self._cancelled)
        self.job.finished.connect(self._finished)
        self.job.start()

    def _finished(self) -> None:
        self.run_button.setEnabled(True)
        self.cancel_button.setEnabled(False)

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()
            self.message.setText("Cancelling…")

    def run_started(self) -> None:
        self._t0 = time.perf_counter()

    def _done(self, out) -> None:
        self.output = out
        self.stages.finish()
        took = time.perf_counter() - getattr(self, "_t0", time.perf_counter())
        self.message.setText(f"Done in {took:.0f} s.")
        out.view.summary = f"Ready in {took:.1f} s. " + out.view.summary
        self.result.set_result(out.view, self.windowTitle())
        self.show_numbers(out)
        self.finished_run.emit("done")

    def show_numbers(self, out) -> None:
        self.numbers.setText("")

    def _failed(self, exc) -> None:
        self.message.setText("Failed: see the message.")
        errors.report(exc, title=self.windowTitle(), parent=self)
        self.finished_run.emit("failed")

    def _cancelled(self) -> None:
        self.message.setText("Cancelled.")
        self.finished_run.emit("cancelled")

    def closeEvent(self, event) -> None:
        if self.job is not None and self.job.is_running():
            self.job.cancel()
            self.job.wait(10000)
        self.result.mesh_view.close_view()
        super().closeEvent(event)
