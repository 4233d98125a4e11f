"""The result's contour-error plot (matplotlib, the library's own drawing)."""

from __future__ import annotations

from typing import Any

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from .model import ContourData


def draw_contour(ax, data: ContourData) -> None:
    """The contour-error plot: the library's own drawing (:func:`bctscan.report.draw_contour_error`,
    the same as in the PNG/PDF reports: rows the scan does not cover are marked and left out)."""
    from bctscan.report import draw_contour_error

    if data.error is not None:
        draw_contour_error(ax, data.error, [data.label.replace("Side-view contour error ", "")])
        ax.set_ylabel("contour error (mm, + = outside)")  # the report's, short enough for the panel
        ax.set_title(data.label, fontsize=10, wrap=True)
        return
    # no library record (an older result): the valid heights only, same axes as the report
    ax.plot(data.height_mm, data.error_mm, lw=1.2)
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set_xlabel("torso height (mm, up)")
    ax.set_ylabel("contour error (mm, + = outside reference)")
    ax.set_title(data.label, fontsize=10, wrap=True)
    ax.grid(alpha=0.3)


class ContourPlot(QWidget):
    """Matplotlib plot of the contour error (mm) along the torso height."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("contourPlot")
        self._layout = QVBoxLayout(self)
        self._layout.setContentsMargins(0, 0, 0, 0)
        self.canvas: Any = None  # matplotlib's FigureCanvasQTAgg, made when first needed
        self.setMinimumWidth(340)
        self.note = QLabel("")
        self.note.setWordWrap(True)
        self.note.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.note.setObjectName("contourNote")
        self._layout.addWidget(self.note)

    def prepare(self) -> None:
        from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
        from matplotlib.figure import Figure

        if self.canvas is None:
            self.canvas = FigureCanvasQTAgg(Figure(figsize=(4, 5), layout="constrained"))
            self._layout.insertWidget(0, self.canvas, 1)
            self.canvas.hide()

    def show_data(self, data: ContourData | None, note: str = "") -> None:
        if data is None:
            if self.canvas is not None:
                self.canvas.hide()
            self.note.setText(
                note or "No side view or reference for this scan, so no contour error."
            )
            self.note.show()
            return
        from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
        from matplotlib.figure import Figure

        if self.canvas is None:
            self.canvas = FigureCanvasQTAgg(Figure(figsize=(4, 5), layout="constrained"))
            self._layout.insertWidget(0, self.canvas, 1)
        fig = self.canvas.figure
        fig.clear()
        ax = fig.add_subplot()
        draw_contour(ax, data)
        self.canvas.show()
        self.canvas.draw_idle()
        self.note.setText(data.summary)
        self.note.setVisible(bool(data.summary))
