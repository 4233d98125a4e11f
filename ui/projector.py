"""The projector slide, full-screen on the chosen screen, driven safely from any thread.

:class:`QtProjector` satisfies :class:`bctscan.rig.Projector`. The rig calls
``show(slide)`` from its capture thread; the call is forwarded to the GUI thread by a queued
signal and returns once the slide is on screen (or after a timeout), so the shutters never open
before the stripes are up. With only one screen the slide is shown in a normal window and
:attr:`QtProjector.note` says so.

The projector's screen is remembered by name (``HDMI-1``), not by position: screens come and
go. When it is unplugged (``QGuiApplication.screenRemoved``) the slide falls back to a window
on the main screen, :attr:`QtProjector.note` says so and :attr:`QtProjector.screen_lost`
fires; when a screen of that name comes back the slide returns to it. Between shots a
dedicated projector screen shows black (:meth:`QtProjector.hide`), never the desktop.
"""

from __future__ import annotations

import logging
import threading
from typing import cast

import numpy as np
from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot
from PySide6.QtGui import QGuiApplication, QImage, QPainter, QScreen
from PySide6.QtWidgets import QApplication, QWidget

log = logging.getLogger(__name__)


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
        super().__init__(
            None, Qt.WindowType.FramelessWindowHint | Qt.WindowType.WindowStaysOnTopHint
        )
        self.setObjectName("projectorWindow")
        self.setWindowTitle("bctscan projector")
        self.setCursor(Qt.CursorShape.BlankCursor)
        self.image: QImage | None = None

    def set_slide(self, img: QImage | None) -> None:
        self.image = img
        self.update()

    def paintEvent(self, event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), Qt.GlobalColor.black)
        if self.image is not None:
            # the slide is shown pixel for pixel where it fits, scaled only if it must
            p.drawImage(self.rect(), self.image)
        p.end()


def _screens() -> list:
    """The screens Qt knows now (one place, so that tests can stand in for unplugging)."""
    return list(QGuiApplication.screens())


class QtProjector(QObject):
    """Show slides on a chosen screen.

    Parameters
    ----------
    screen_index : int
        Index into ``QGuiApplication.screens()``; ``-1`` means the last one (usually the
        projector, the laptop panel being first). Used when no screen name is known.
    screen_name : str, optional
        The projector's screen by name; wins over the index. None: the name the app settings
        remember (``projector/screen_name``, read again whenever ``screen_index`` is set).
        While no screen of that name is connected the slide is shown in a window on the
        first screen (:attr:`lost`).

    Signals
    -------
    screen_lost(str)
        The named projector screen was unplugged; the argument is the note to show.
    screen_back(str)
        It is back.
    """

    _request = Signal(object)
    screen_lost = Signal(str)
    screen_back = Signal(str)

    def __init__(
        self,
        screen_index: int = -1,
        parent: QObject | None = None,
        *,
        screen_name: str | None = None,
    ) -> None:
        super().__init__(parent)
        self._index = -1
        self._fixed_name = screen_name
        self.screen_name = ""
        self.screen_index = screen_index
        self.window = ProjectorWindow()
        self._shown = threading.Event()
        self._request.connect(self._apply, Qt.ConnectionType.QueuedConnection)
        self.last: np.ndarray | None = None
        self._showing = None  # what is on the slide window now (for a screen change)
        app = cast(QGuiApplication | None, QGuiApplication.instance())
        if app is not None:
            app.screenRemoved.connect(self._on_screen_removed)
            app.screenAdded.connect(self._on_screen_added)

    # -- which screen --------------------------------------------------------------------
    @property
    def screen_index(self) -> int:
        return self._index

    @screen_index.setter
    def screen_index(self, i: int) -> None:
        """Choose a screen by position (the app sets it when its settings change); the name
        is then read again from the app settings (``projector/screen_name``), unless one was
        given to the constructor."""
        self._index = int(i)
        if self._fixed_name is not None:
            self.screen_name = self._fixed_name
        else:
            from .settings import Settings

            self.screen_name = Settings().projector_screen_name

    @property
    def lost(self) -> bool:
        """The named projector screen is not connected now."""
        return bool(self.screen_name) and not any(s.name() == self.screen_name for s in _screens())

    def screen(self):
        """The screen the slide goes on: the named one, else by index, else the main screen."""
        screens = _screens()
        if self.screen_name:
            for s in screens:
                if s.name() == self.screen_name:
                    return s
            return screens[0] if screens else QGuiApplication.primaryScreen()
        i = self.screen_index if -len(screens) <= self.screen_index < len(screens) else -1
        return screens[i]

    @property
    def single_screen(self) -> bool:
        """No separate projector screen to fill: one screen only, or the named one unplugged."""
        return len(_screens()) < 2 or self.lost

    @property
    def note(self) -> str:
        s = self.screen()
        if self.lost:
            return (
                f"the projector screen {self.screen_name} is not connected: the slide is shown in "
                f"a window on {s.name()}; plug the projector back in (or choose its screen in "
                "Settings)"
            )
        if self.single_screen:
            return (
                f"only one screen ({s.name()}): the slide is shown in a window; connect the "
                "projector and choose its screen in Settings"
            )
        return f"screen {_screens().index(s) + 1} ({s.name()})"

    @Slot(object)
    def _on_screen_removed(self, screen) -> None:
        if self.screen_name and screen.name() == self.screen_name:
            if self._showing is not None:
                self._apply(self._showing)  # move the slide off the screen that went
            log.warning("projector: %s", self.note)
            self.screen_lost.emit(self.note)

    @Slot(object)
    def _on_screen_added(self, screen) -> None:
        if self.screen_name and screen.name() == self.screen_name:
            if self._showing is not None:
                self._apply(self._showing)
            self.screen_back.emit(self.note)

    # -- Projector protocol (any thread) ---------------------------------------------------
    def show(self, slide: np.ndarray) -> None:
        self._send(np.asarray(slide))

    def black(self) -> None:
        self._send("black")

    def white(self) -> None:
        self._send("white")

    def hide(self) -> None:
        """Between shots: black on a projector screen (never the desktop on the patient);
        a slide window on the operator's only screen is closed."""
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
                if self.single_screen or not self.window.isVisible():
                    self.window.hide()
                    self._showing = None
                    return
                what = "black"
            s = self.screen()
            if isinstance(what, str):
                img = QImage(16, 16, QImage.Format.Format_Grayscale8)
                img.fill(Qt.GlobalColor.black if what == "black" else Qt.GlobalColor.white)
            else:
                self.last = what
                img = slide_to_qimage(what)
            self._showing = what
            self.window.set_slide(img)
            if self.single_screen:
                self._flags(Qt.WindowType.Window)
                self.window.setWindowTitle(
                    "Projector slide (no projector screen: shown in a window)"
                    if self.lost
                    else "Projector slide (only one screen: shown in a window)"
                )
                if self.window.isFullScreen():  # from the projector screen back to a window
                    self.window.showNormal()
                self.window.resize(
                    min(960, s.availableGeometry().width() // 2),
                    min(540, s.availableGeometry().height() // 2),
                )
                self.window.show()
            else:
                self._flags(Qt.WindowType.FramelessWindowHint | Qt.WindowType.WindowStaysOnTopHint)
                if isinstance(s, QScreen):
                    self.window.setScreen(s)
                self.window.setGeometry(s.geometry())
                self.window.showFullScreen()
            self.window.repaint()
        finally:
            self._shown.set()

    def _flags(self, flags) -> None:
        # setWindowFlags hides the window: only when they change (no flicker between slides)
        if self.window.windowFlags() != flags:
            self.window.setWindowFlags(flags)

    def close(self) -> None:
        """Close the slide window for good."""
        self._showing = None
        self.window.close()
