"""Errors as dialogs that say what happened and what to do; details go to the log file.

Every failure the app meets goes through :func:`report`. A :class:`~bctscan.errors.BctscanError`
already carries a message that names the thing and what to do; anything else is a bug, so the
nurse is told plainly that something went wrong and where the details are, and the traceback
goes to the log file (see :mod:`ui.logsetup`) — never on screen.

Tests replace the dialog with an observable sink: ``ErrorSink.instance().show_dialogs = False``
and read ``ErrorSink.instance().shown``.
"""

from __future__ import annotations

import logging
import sys
import traceback
from dataclasses import dataclass

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import QMessageBox, QWidget

log = logging.getLogger("bctscan_ui")


@dataclass(frozen=True)
class ShownError:
    """One error as the user saw it."""

    title: str
    what: str
    todo: str
    exc_type: str


class ErrorSink(QObject):
    """The app's single place where errors become dialogs (observable in tests)."""

    error = Signal(object)  # ShownError

    _instance: ErrorSink | None = None

    def __init__(self) -> None:
        super().__init__()
        self.show_dialogs = True
        self.shown: list[ShownError] = []
        self.dialogs: list[QMessageBox] = []  # kept alive while open

    @classmethod
    def instance(cls) -> ErrorSink:
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance


def explain(exc: BaseException) -> tuple[str, str]:
    """Plain words for an exception: (what happened, what to do)."""
    from bctscan.errors import (
        BctscanError,
        CalibrationError,
        DeviceError,
        InputError,
        ReconstructionError,
        StoreError,
    )

    from .logsetup import log_path

    if isinstance(exc, BctscanError):
        todo = {
            DeviceError: "Check that both cameras are switched on and connected, then try again.",
            CalibrationError: "Run the calibration wizard again (Tools > Calibrate).",
            ReconstructionError: "Retake the picture. If it keeps failing, check the projector "
            "and the patient's position.",
            StoreError: "Ask the study administrator; nothing was deleted.",
            InputError: "Choose another file or folder.",
        }
        advice = next((v for k, v in todo.items() if isinstance(exc, k)), "")
        return str(exc), advice
    if isinstance(exc, MemoryError):
        return "The computer ran out of memory.", "Close other programs and try again."
    if isinstance(exc, OSError):
        return (
            f"A file could not be read or written: {exc.strerror or exc}"
            + (f" ({exc.filename})" if exc.filename else ""),
            "Check the disk has free space and the folder is writable (File > Settings).",
        )
    return (
        "Something unexpected went wrong inside bctscan.",
        f"Try again. If it happens again, send the log file to the engineer:\n{log_path()}",
    )


def report(
    exc: BaseException, *, title: str = "Problem", parent: QWidget | None = None, context: str = ""
) -> ShownError:
    """Log ``exc`` with its traceback and show it as a dialog in plain words."""
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    log.error("%s%s\n%s", title, f" ({context})" if context else "", tb)
    what, todo = explain(exc)
    shown = ShownError(title=title, what=what, todo=todo, exc_type=type(exc).__name__)
    sink = ErrorSink.instance()
    sink.shown.append(shown)
    sink.error.emit(shown)
    if sink.show_dialogs:
        box = QMessageBox(
            QMessageBox.Icon.Warning, title, what, QMessageBox.StandardButton.Ok, parent
        )
        box.setInformativeText(todo)
        box.setObjectName("errorDialog")
        sink.dialogs.append(box)
        box.finished.connect(
            lambda _r, b=box: sink.dialogs.remove(b) if b in sink.dialogs else None
        )
        box.open()  # window-modal, non-blocking
    return shown


def install_excepthook() -> None:
    """Route uncaught exceptions (e.g. in slots) to :func:`report` instead of stderr."""

    def hook(exc_type, exc, tb):
        if issubclass(exc_type, KeyboardInterrupt):
            sys.__excepthook__(exc_type, exc, tb)
            return
        try:
            report(exc.with_traceback(tb), title="Unexpected problem")
        except Exception:  # noqa: BLE001  never let the hook itself crash the app
            sys.__excepthook__(exc_type, exc, tb)

    sys.excepthook = hook
