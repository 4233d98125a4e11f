"""The result: torso mesh in an embedded 3D view, colour maps, and the contour-error plot.

pyvista/VTK (about 2 s to import) and matplotlib are imported only when the first result is
shown, never at start-up. The 3D view needs a real X server (Xvfb in tests); it cannot be
hosted by ``QT_QPA_PLATFORM=offscreen``.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox, QHBoxLayout, QLabel, QPushButton, QSplitter, QVBoxLayout, QWidget,
)

from ui.model import ColourMap, ContourData, ResultData, depth_map  # noqa: F401 (re-exported)


class MeshView(QWidget):
    """A pyvistaqt QtInteractor (rotate: left drag, pan: middle/shift drag, zoom: wheel)."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("meshView")
        self._layout = QVBoxLayout(self)
        self._layout.setContentsMargins(0, 0, 0, 0)
        self.plotter = None
        self.mesh = None
        self.placeholder = QLabel("The 3D surface appears here.")
        self.placeholder.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self._layout.addWidget(self.placeholder)

    def _ensure_plotter(self):
        if self.plotter is None:
            from pyvistaqt import QtInteractor

            self.plotter = QtInteractor(self, auto_update=False)
            self.plotter.set_background("#1d2126")
            self.placeholder.hide()
            self._layout.addWidget(self.plotter.interactor)
        return self.plotter

    def show_mesh(self, vertices: np.ndarray, faces: np.ndarray, cmap: ColourMap | None) -> None:
        import pyvista as pv

        pl = self._ensure_plotter()
        key = (id(vertices), len(vertices), id(faces))
        if self.mesh is not None and getattr(self, "_key", None) == key:
            mesh = self.mesh  # same surface, other colours: keep the geometry (and the view)
        else:
            v = np.asarray(vertices, dtype=np.float64)
            f = np.asarray(faces, dtype=np.int64)
            cells = np.hstack([np.full((len(f), 1), 3, np.int64), f]).ravel()
            mesh = pv.PolyData(v, cells)
            self._key, self._new_geometry = key, True
        pl.clear_actors()
        pl.scalar_bars.clear()
        kw = dict(smooth_shading=True, show_scalar_bar=True, render=False)
        if cmap is not None:
            mesh.point_data[cmap.name] = np.asarray(cmap.values, dtype=np.float64)
            vals = mesh.point_data[cmap.name]
            finite = vals[np.isfinite(vals)]
            if finite.size:
                lo, hi = np.percentile(finite, [2, 98])
                if cmap.symmetric:
                    m = max(abs(lo), abs(hi), 1e-3)
                    lo, hi = -m, m
                kw["clim"] = (float(lo), float(hi) if hi > lo else float(lo) + 1.0)
            pl.add_mesh(mesh, scalars=cmap.name, cmap=cmap.cmap, nan_color="#808080",
                        scalar_bar_args={"title": cmap.unit, "color": "white",
                                         "vertical": True, "position_x": 0.85, "position_y": 0.1},
                        **kw)
        else:
            pl.add_mesh(mesh, color="#d9b8a0", **kw)
        self.mesh = mesh
        if getattr(self, "_new_geometry", False):
            self.reset_camera()
            self._new_geometry = False
        pl.render()  # one frame per change

    def reset_camera(self) -> None:
        """Look at the torso as the left camera does (OpenCV: y down, z forward)."""
        if self.plotter is None or self.mesh is None:
            return
        c = np.asarray(self.mesh.center)
        size = float(np.linalg.norm(np.ptp(np.asarray(self.mesh.points), axis=0)))
        self.plotter.camera_position = [tuple(c - np.array([0, 0, 1.6 * size])), tuple(c), (0, -1, 0)]
        self.plotter.reset_camera(render=False)

    def close_view(self) -> None:
        """Remove the VTK widget from the window.

        pyvistaqt's interactor is a QOpenGLWidget: while one is in a window, Qt composes every
        repaint of that whole window through OpenGL, which is slow without a GPU (software GL).
        So it is only in the window while a result is on screen.
        """
        if self.plotter is not None:
            self._layout.removeWidget(self.plotter.interactor)
            self.plotter.close()
            self.plotter.interactor.setParent(None)
            self.plotter.interactor.deleteLater()
            self.plotter = None
            self.mesh = None
            self._key = None
            self.placeholder.show()


class ContourPlot(QWidget):
    """Matplotlib plot of the contour error (mm) along the torso height."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("contourPlot")
        self._layout = QVBoxLayout(self)
        self._layout.setContentsMargins(0, 0, 0, 0)
        self.canvas = None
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
            self.note.setText(note or "No side view or reference for this scan, so no contour error.")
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
        if data.roi_range_mm is not None:
            ax.axhspan(*data.roi_range_mm, color="#f2c14e", alpha=0.25, lw=0, label="breast region")
        ax.plot(data.error_mm, data.height_mm, lw=1.2, color="#2f7ed8", label="error")
        ax.axvline(0, color="0.4", lw=0.8)
        ax.set_xlabel("contour error (mm)\n> 0: scan in front of the reference")
        ax.set_ylabel("height (mm, up)")
        ax.set_title(data.label, fontsize=10, wrap=True)
        ax.grid(alpha=0.3)
        if data.roi_range_mm is not None:
            ax.legend(loc="lower right", fontsize=8)
        self.canvas.show()
        self.canvas.draw_idle()
        self.note.setText(data.summary)
        self.note.setVisible(bool(data.summary))


class ResultView(QWidget):
    """3D view + colour-map chooser + contour plot + Accept / Retake."""

    accept_requested = Signal()
    retake_requested = Signal()

    def __init__(self, parent: QWidget | None = None, *, with_buttons: bool = True) -> None:
        super().__init__(parent)
        self.setObjectName("resultView")
        self.data: ResultData | None = None
        outer = QVBoxLayout(self)
        outer.setContentsMargins(8, 4, 8, 4)
        top = QHBoxLayout()
        self.title = QLabel("Result")
        self.title.setObjectName("pageTitle")
        top.addWidget(self.title, 1)
        top.addWidget(QLabel("Colour:"))
        self.map_combo = QComboBox()
        self.map_combo.setObjectName("colourMap")
        self.map_combo.setMinimumWidth(240)
        self.map_combo.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToContents)
        self.map_combo.currentIndexChanged.connect(self._redraw)
        top.addWidget(self.map_combo)
        self.reset_button = QPushButton("Reset view")
        self.reset_button.clicked.connect(lambda: self.mesh_view.reset_camera() or
                                          (self.mesh_view.plotter and self.mesh_view.plotter.render()))
        top.addWidget(self.reset_button)
        outer.addLayout(top)
        split = QSplitter(Qt.Orientation.Horizontal)
        self.mesh_view = MeshView()
        self.contour = ContourPlot()
        split.addWidget(self.mesh_view)
        split.addWidget(self.contour)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)
        split.setSizes([700, 420])
        split.setChildrenCollapsible(False)
        self.splitter = split
        outer.addWidget(split, 1)
        self.summary = QLabel("")
        self.summary.setObjectName("resultSummary")
        self.summary.setWordWrap(True)
        outer.addWidget(self.summary)
        self.accept_button = QPushButton("Accept and save")
        self.accept_button.setObjectName("acceptButton")
        self.accept_button.setProperty("primary", True)
        self.accept_button.setMinimumHeight(56)
        self.accept_button.clicked.connect(self.accept_requested)
        self.retake_button = QPushButton("Retake")
        self.retake_button.setObjectName("resultRetake")
        self.retake_button.setMinimumHeight(56)
        self.retake_button.clicked.connect(self.retake_requested)
        if with_buttons:
            b = QHBoxLayout()
            b.addWidget(self.retake_button, 1)
            b.addWidget(self.accept_button, 2)
            outer.addLayout(b)

    def prepare(self) -> None:
        """Build the plot widget ahead of the first result (call when idle). The 3D widget is
        made when a result is shown (see :meth:`MeshView.close_view`)."""
        self.contour.prepare()

    def clear(self) -> None:
        """Leave the result: drop the 3D widget until the next one."""
        self.mesh_view.close_view()
        self.data = None

    def set_result(self, data: ResultData, title: str = "Result") -> None:
        self.data = data
        self.title.setText(title)
        self.map_combo.blockSignals(True)
        self.map_combo.clear()
        maps = data.maps or [depth_map(data.vertices)]
        data.maps = maps
        for m in maps:
            self.map_combo.addItem(m.name)
        self.map_combo.setCurrentIndex(0)
        self.map_combo.blockSignals(False)
        self.summary.setText(data.summary)
        self.contour.show_data(data.contour, data.contour_note)
        self._redraw()

    def add_comparison(self, maps, contour, note: str, summary: str) -> None:
        """Add the comparison's colour maps (shown first) and contour plot to the result."""
        if self.data is None:
            return
        self.data.maps = list(maps) + self.data.maps
        self.data.contour, self.data.contour_note = contour, note
        self.data.summary += summary
        self.map_combo.blockSignals(True)
        for i, m in enumerate(maps):
            self.map_combo.insertItem(i, m.name)
        self.map_combo.setCurrentIndex(0)
        self.map_combo.blockSignals(False)
        self.summary.setText(self.data.summary)
        self.contour.show_data(contour, note)
        if maps:
            self._redraw()

    def _redraw(self) -> None:
        if self.data is None:
            return
        i = self.map_combo.currentIndex()
        cmap = self.data.maps[i] if 0 <= i < len(self.data.maps) else None
        self.mesh_view.show_mesh(self.data.vertices, self.data.faces, cmap)
