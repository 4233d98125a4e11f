"""The projector slide, full-screen on the chosen screen, driven safely from any thread.

:class:`QtProjector` satisfies :class:`bctscan.rig.devices.Projector`. The rig calls
``show(slide)`` from its capture thread; the call is forwarded to the GUI thread by a queued
signal and returns once the slide is on screen (or after a timeout), so the shutters never open
before the stripes are up. With only one screen the slide is shown in a normal window and
:attr:`QtProjector.note` says so.
"""

from __future__ import annotations

import threading

import numpy as np
from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot
from PySide6.QtGui import QGuiApplication, QImage, QPainter, QScreen
from PySide6.QtWidgets import QApplication, QWidget


def slide_to_qimage(slide: np.ndarray) -> QImage:
    """(H, W) or (H, W, 3) uint8 -> a QImage that owns a copy of the pixels."""
    a = np.ascontiguousarray(slide)
    if a.dtype != np.uint8:
        a = np.clip(a, 0, 255).astype(np.uint8)
    if a.ndim == 2:
        img = QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_Grayscale8)
    else:
        img = QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_RGB888)
    return img.copy()


class ProjectorWindow(QWidget):
    """A frameless window that paints one slide over the whole of its screen."""

    def __init__(self) -> None:
        super().__init__(None, Qt.WindowType.FramelessWindowHint | Qt.WindowType.WindowStaysOnTopHint)
        self.setObjectName("projectorWindow")
        self.setWindowTitle("bctscan projector")
        self.setCursor(Qt.CursorShape.BlankCursor)
        self.image: QImage | None = None

    def set_slide(self, img: QImage | None) -> None:
        self.image = img
        self.update()

    def paintEvent(self, event) -> None:  # noqa: N802 (Qt name)
        p = QPainter(self)
        p.fillRect(self.rect(), Qt.GlobalColor.black)
        if self.image is not None:
            # the slide is shown pixel for pixel where it fits, scaled only if it must
            p.drawImage(self.rect(), self.image)
        p.end()


class QtProjector(QObject):
    """Show slides on a chosen screen.

    Parameters
    ----------
    screen_index : int
        Index into ``QGuiApplication.screens()``; ``-1`` means the last one (usually the
        projector, the laptop panel being first).
    """

    _request = Signal(object)

    def __init__(self, screen_index: int = -1, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.screen_index = screen_index
        self.window = ProjectorWindow()
        self._shown = threading.Event()
        self._request.connect(self._apply, Qt.ConnectionType.QueuedConnection)
        self.last: np.ndarray | None = None

    # -- which screen --------------------------------------------------------------------
    def screen(self) -> QScreen:
        screens = QGuiApplication.screens()
        i = self.screen_index if -len(screens) <= self.screen_index < len(screens) else -1
        return screens[i]

    @property
    def single_screen(self) -> bool:
        return len(QGuiApplication.screens()) < 2

    @property
    def note(self) -> str:
        s = self.screen()
        if self.single_screen:
            return (f"only one screen ({s.name()}): the slide is shown in a window; connect the "
                    "projector and choose its screen in Settings")
        return f"screen {QGuiApplication.screens().index(s) + 1} ({s.name()})"

    # -- Projector protocol (any thread) ---------------------------------------------------
    def show(self, slide: np.ndarray) -> None:
        self._send(np.asarray(slide))

    def black(self) -> None:
        self._send("black")

    def white(self) -> None:
        self._send("white")

    def hide(self) -> None:
        self._send(None)

    def _send(self, what) -> None:
        app = QApplication.instance()
        if app is not None and QThread.currentThread() is app.thread():
            self._apply(what)
            return
        self._shown.clear()
        self._request.emit(what)
        self._shown.wait(5.0)

    @Slot(object)
    def _apply(self, what) -> None:
        try:
            if what is None:
                self.window.hide()
                return
            s = self.screen()
            if isinstance(what, str):
                img = QImage(16, 16, QImage.Format.Format_Grayscale8)
                img.fill(Qt.GlobalColor.black if what == "black" else Qt.GlobalColor.white)
            else:
                self.last = what
                img = slide_to_qimage(what)
            self.window.set_slide(img)
            if self.single_screen:
                self.window.setWindowFlags(Qt.WindowType.Window)
                self.window.setWindowTitle("Projector slide (only one screen: shown in a window)")
                self.window.resize(min(960, s.availableGeometry().width() // 2),
                                   min(540, s.availableGeometry().height() // 2))
                self.window.show()
            else:
                self.window.setScreen(s)
                self.window.setGeometry(s.geometry())
                self.window.showFullScreen()
            self.window.repaint()
        finally:
            self._shown.set()
