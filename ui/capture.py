"""The capture screen: positioning guide with preview, one big Capture button (and Space)."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QRectF, Qt, Signal
from PySide6.QtGui import QColor, QImage, QKeySequence, QPainter, QPen, QPixmap, QShortcut
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QSizePolicy, QVBoxLayout, QWidget


def array_to_qimage(img: np.ndarray) -> QImage:
    """(H, W) grey or (H, W, 3) RGB uint8 -> QImage (copied; safe in any thread)."""
    a = np.ascontiguousarray(img)
    if a.dtype == np.uint16:
        a = (a >> 8).astype(np.uint8)
    fmt = QImage.Format.Format_Grayscale8 if a.ndim == 2 else QImage.Format.Format_RGB888
    return QImage(a.data, a.shape[1], a.shape[0], a.strides[0], fmt).copy()


def thumbnail(img: np.ndarray, width: int = 560) -> QImage:
    """A smooth-scaled preview QImage (QImage, unlike QPixmap, may be made off the GUI thread)."""
    return array_to_qimage(img).scaledToWidth(width, Qt.TransformationMode.SmoothTransformation)


def array_to_pixmap(img) -> QPixmap:
    """(H, W) grey or (H, W, 3) RGB uint8 array, or a QImage -> QPixmap."""
    return QPixmap.fromImage(img if isinstance(img, QImage) else array_to_qimage(img))


HINT = (
    "Arms slightly away from the body, standing straight, breathing normally. "
    "Press Capture (or the Space bar) when ready."
)


class PreviewView(QWidget):
    """A camera preview with the positioning guide drawn on top (torso outline, centre line)."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("preview")
        self.pixmap: QPixmap | None = None
        self.message = "Preview starting…"
        self.setMinimumSize(320, 220)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    def set_image(self, img: np.ndarray | None, message: str = "") -> None:
        self.pixmap = array_to_pixmap(img) if img is not None else None
        self.message = message
        self.update()

    def paintEvent(self, event) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor("#20242a"))
        r = QRectF(self.rect())
        if self.pixmap is not None and not self.pixmap.isNull():
            pw, ph = self.pixmap.width(), self.pixmap.height()
            s = min(r.width() / pw, r.height() / ph)
            target = QRectF(
                r.center().x() - pw * s / 2, r.center().y() - ph * s / 2, pw * s, ph * s
            )
            p.drawPixmap(target, self.pixmap, QRectF(0, 0, pw, ph))
        else:
            target = r.adjusted(20, 20, -20, -20)
        # positioning guide: centre line and the torso box (shoulders to hips, centred)
        pen = QPen(QColor(80, 220, 120, 220), 2, Qt.PenStyle.DashLine)
        p.setPen(pen)
        cx = target.center().x()
        p.drawLine(int(cx), int(target.top()), int(cx), int(target.bottom()))
        box = QRectF(
            cx - target.width() * 0.28,
            target.top() + target.height() * 0.06,
            target.width() * 0.56,
            target.height() * 0.88,
        )
        p.drawRoundedRect(box, 18, 18)
        p.setPen(QColor("#e8eef5"))
        p.drawText(
            r.adjusted(10, 6, -10, -6),
            Qt.AlignmentFlag.AlignBottom | Qt.AlignmentFlag.AlignLeft,
            self.message or "Patient's torso inside the green box, centre line on the sternum.",
        )
        p.end()


class CapturePage(QWidget):
    """Preview + the Capture button. Emits :attr:`capture_requested`."""

    capture_requested = Signal()
    back_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("capturePage")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(16, 8, 16, 8)
        top = QHBoxLayout()
        self.back_button = QPushButton("◀ Patient")
        self.back_button.setObjectName("backToPatient")
        self.back_button.clicked.connect(self.back_requested)
        self.title = QLabel("Position the patient")
        self.title.setObjectName("pageTitle")
        top.addWidget(self.back_button)
        top.addWidget(self.title, 1)
        outer.addLayout(top)
        self.preview = PreviewView()
        outer.addWidget(self.preview, 1)
        from .exposure_check import ExposurePanel

        self.exposure = ExposurePanel()
        outer.addWidget(self.exposure)
        self.settings_note = QLabel("")
        self.settings_note.setObjectName("settingsNote")
        self.settings_note.setWordWrap(True)
        self.settings_note.hide()
        outer.addWidget(self.settings_note)
        self.hint = QLabel(HINT)
        self.hint.setWordWrap(True)
        self.hint.setObjectName("hint")
        outer.addWidget(self.hint)
        self.blocked = QLabel("")
        self.blocked.setWordWrap(True)
        self.blocked.setObjectName("captureBlocked")
        self.blocked.setProperty("level", "bad")
        self.blocked.hide()
        outer.addWidget(self.blocked)
        self.capture_button = QPushButton("Capture")
        self.capture_button.setObjectName("captureButton")
        self.capture_button.setProperty("primary", True)
        self.capture_button.setMinimumHeight(84)
        self.capture_button.clicked.connect(self.capture_requested)
        outer.addWidget(self.capture_button)
        self.shortcut = QShortcut(QKeySequence(Qt.Key.Key_Space), self)
        self.shortcut.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
        self.shortcut.activated.connect(self._space)

    def set_blocked(self, why: str) -> None:
        """Why Capture cannot be pressed now ('' = it can), shown in a wrapped line above it."""
        self.blocked.setText(why)
        self.blocked.setVisible(bool(why))
        self.capture_button.setEnabled(not why)
        self.capture_button.setText("Capture" if not why else "Capture (not ready)")

    def set_settings_note(self, text: str, level: str = "") -> None:
        """What the cameras' settings came to ('' hides the line); ``level`` ok, warn or bad."""
        self.settings_note.setText(text)
        self.settings_note.setProperty("level", level)
        self.settings_note.style().unpolish(self.settings_note)
        self.settings_note.style().polish(self.settings_note)
        self.settings_note.setVisible(bool(text))

    def _space(self) -> None:
        if self.capture_button.isEnabled() and self.isVisible():
            self.capture_button.click()

    def set_busy(self, busy: bool, text: str = "") -> None:
        self.capture_button.setEnabled(not busy)
        self.capture_button.setText(text or ("Capturing… hold still" if busy else "Capture"))
