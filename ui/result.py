"""The result: torso mesh in an embedded 3D view, colour maps, and the contour-error plot.

pyvista/VTK (about 2 s to import) and matplotlib are imported only when the first result is
shown, never at start-up. The 3D view needs a real X server (Xvfb in tests); it cannot be
hosted by ``QT_QPA_PLATFORM=offscreen``.
"""

from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import Qt, QThread, QTimer, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from bctscan_ui.model import ColourMap, ContourData, ResultData, depth_map

#: A result must have been on screen this long before Accept or Retake take a click, s
#: (a click meant for the processing screen's Cancel never lands on them).
INPUT_GUARD_S = 1.0


def colour_range(cmap: ColourMap) -> tuple[float, float]:
    """The colour scale of a map: fixed where the map says so, else from its 2-98 %."""
    if cmap.vmax is not None:
        return (-float(cmap.vmax), float(cmap.vmax)) if cmap.symmetric else (0.0, float(cmap.vmax))
    vals = np.asarray(cmap.values, dtype=np.float64)
    finite = vals[np.isfinite(vals)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = (float(x) for x in np.percentile(finite, [2, 98]))
    if cmap.symmetric:
        m = max(abs(lo), abs(hi), 1e-3)
        lo, hi = -m, m
    return lo, (hi if hi > lo else lo + 1.0)


def colour_table(cmap: ColourMap, n: int = 256):
    """The matplotlib colour map of ``cmap``; values within ``cmap.neutral`` of zero are a
    neutral light grey ("within measurement error")."""
    import matplotlib
    from matplotlib.colors import ListedColormap

    base = matplotlib.colormaps[cmap.cmap]
    if cmap.neutral is None:
        return base
    lo, hi = colour_range(cmap)
    table = base(np.linspace(0.0, 1.0, n))
    centres = lo + (np.arange(n) + 0.5) / n * (hi - lo)
    table[np.abs(centres) < cmap.neutral] = (0.85, 0.85, 0.85, 1.0)
    return ListedColormap(table, name=f"{cmap.cmap}-neutral")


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
            lo, hi = colour_range(cmap)
            kw["clim"] = (lo, hi)
            pl.add_mesh(
                mesh,
                scalars=cmap.name,
                cmap=colour_table(cmap),
                nan_color="#808080",
                scalar_bar_args={
                    "title": cmap.unit,
                    "color": "white",
                    "n_labels": 5,
                    "fmt": "%.1f" if hi - lo >= 2 else "%.2f",
                    "vertical": True,
                    "position_x": 0.85,
                    "position_y": 0.1,
                },
                **kw,
            )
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
        self.plotter.camera_position = [
            tuple(c - np.array([0, 0, 1.6 * size])),
            tuple(c),
            (0, -1, 0),
        ]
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


class _ReportThread(QThread):
    """Writes the visit report off the GUI thread (reconstruction, landmarks, follow-up)."""

    done = Signal(str)
    failed = Signal(str)

    def __init__(self, study, visit_id: str, path: str, parent=None) -> None:
        super().__init__(parent)
        self.study, self.visit_id, self.path = study, visit_id, path

    def run(self) -> None:
        from bctscan.clinic import visit_report

        try:
            visit_report(self.study, self.visit_id, self.path)
        except Exception as exc:  # noqa: BLE001 (shown to the user, never a traceback)
            self.failed.emit(str(exc))
        else:
            self.done.emit(self.path)


class ResultView(QWidget):
    """3D view + colour-map chooser + contour plot + Accept / Retake, Export, Report and
    landmark correction.

    The window connects (besides ``accept_requested`` / ``retake_requested``):

    * :meth:`set_context` with the study, visit and reconstruction of a stored result (the
      study ID names the patient in a DICOM export; with a study, Report writes the visit
      report itself and Save landmarks stores them with the visit);
    * without a study: ``report_requested(path)`` (write the visit report there) and
      ``landmark_panel.save_requested(dict)`` (store the landmarks with the visit).
    """

    accept_requested = Signal()
    retake_requested = Signal()
    exported = Signal(str)
    report_requested = Signal(str)
    report_written = Signal(str)
    report_failed = Signal(str)

    def __init__(self, parent: QWidget | None = None, *, with_buttons: bool = True) -> None:
        super().__init__(parent)
        self.setObjectName("resultView")
        self.data: ResultData | None = None
        self._verdict = None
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
        self.reset_button.clicked.connect(
            lambda: (
                self.mesh_view.reset_camera()
                or (self.mesh_view.plotter and self.mesh_view.plotter.render())
            )
        )
        top.addWidget(self.reset_button)
        self.landmarks_button = QPushButton("Landmarks")
        self.landmarks_button.setObjectName("landmarksButton")
        self.landmarks_button.setCheckable(True)
        self.landmarks_button.toggled.connect(self._show_landmarks)
        top.addWidget(self.landmarks_button)
        self.export_button = QPushButton("Export…")
        self.export_button.setObjectName("exportButton")
        self.export_button.clicked.connect(self._export_clicked)
        top.addWidget(self.export_button)
        self.report_button = QPushButton("Report…")
        self.report_button.setObjectName("reportButton")
        self.report_button.clicked.connect(self._report_clicked)
        top.addWidget(self.report_button)
        outer.addLayout(top)
        self.verdict = QLabel("")
        self.verdict.setObjectName("verdictBanner")
        self.verdict.setWordWrap(True)
        self.verdict.hide()
        outer.addWidget(self.verdict)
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
        from bctscan_ui.landmark_picker import LandmarkPanel

        self.landmark_panel = LandmarkPanel(self.mesh_view)
        self.landmark_panel.hide()
        outer.addWidget(self.landmark_panel)
        self.study = None
        self.study_id: str | None = None
        self.visit_id: str | None = None
        self.reconstruction_id: str | None = None
        self._stored_landmarks = None
        self._report_thread = None
        self.summary = QLabel("")
        self.summary.setObjectName("resultSummary")
        self.summary.setWordWrap(True)
        outer.addWidget(self.summary)
        self.legend = QLabel("")
        self.legend.setObjectName("colourLegend")
        self.legend.setWordWrap(True)
        self.legend.hide()
        outer.addWidget(self.legend)
        self.accept_button = QPushButton("Accept and save")
        self.accept_button.setObjectName("acceptButton")
        self.accept_button.setProperty("primary", True)
        self.accept_button.setMinimumHeight(56)
        self.accept_button.clicked.connect(self._accept_clicked)
        self.retake_button = QPushButton("Retake")
        self.retake_button.setObjectName("resultRetake")
        self.retake_button.setMinimumHeight(56)
        self.retake_button.clicked.connect(self._retake_clicked)
        self._shown_at: float | None = None
        self._guard = QTimer(self)
        self._guard.setSingleShot(True)
        self._guard.timeout.connect(self._arm)
        if with_buttons:
            # Accept on the left, where no button of the processing screen ever was (Cancel is
            # on the right there); both wait INPUT_GUARD_S before they take a click
            b = QHBoxLayout()
            b.addWidget(self.accept_button, 2)
            b.addWidget(self.retake_button, 1)
            outer.addLayout(b)
            self.accept_button.setEnabled(False)
            self.retake_button.setEnabled(False)
        self.with_buttons = with_buttons
        self.saving = False

    # -- the input guard ----------------------------------------------------------------
    def ready(self) -> bool:
        """True once the result has been on screen for :data:`INPUT_GUARD_S`."""
        return self._shown_at is not None and time.monotonic() - self._shown_at >= INPUT_GUARD_S

    def _arm(self) -> None:
        if self.data is None or not self.with_buttons:
            return
        if not self.ready():  # a timer may fire a little early: try again
            self._guard.start(
                max(1, int((INPUT_GUARD_S - (time.monotonic() - self._shown_at)) * 1000) + 1)
            )
            return
        self.set_saving(self.saving)
        if self.isVisible():
            self.accept_button.setFocus()

    def set_saving(self, saving: bool) -> None:
        """While a save runs neither button takes a click."""
        self.saving = saving
        armed = self.ready() and not saving
        self.accept_button.setEnabled(armed)
        self.retake_button.setEnabled(armed)
        self.accept_button.setText(
            "Saving…" if saving else ("Accept and save" if self.good else "Save anyway…")
        )
        # a surface to retake: Retake is the button that stands out
        for button, primary in (
            (self.accept_button, self.good),
            (self.retake_button, not self.good),
        ):
            if button.property("primary") != primary:
                button.setProperty("primary", primary)
                button.style().unpolish(button)
                button.style().polish(button)

    def _accept_clicked(self) -> None:
        if self.ready() and not self.saving:
            self.accept_requested.emit()

    def _retake_clicked(self) -> None:
        if self.ready() and not self.saving:
            self.retake_requested.emit()

    def keyPressEvent(self, event) -> None:
        """Enter accepts (after the guard), or retakes when the focus is on Retake."""
        key = event.key()
        if key in (Qt.Key.Key_Return, Qt.Key.Key_Enter) and self.with_buttons:
            if self.focusWidget() is self.retake_button:
                self._retake_clicked()
            else:
                self._accept_clicked()
            event.accept()
            return
        super().keyPressEvent(event)

    # -- the verdict --------------------------------------------------------------------
    @property
    def good(self) -> bool:
        return self._verdict is None or self._verdict.good

    def set_verdict(self, verdict) -> None:
        """Show a :class:`ui.verdict.Verdict` above the 3D view (None: hide it)."""
        self._verdict = verdict
        if verdict is None:
            self.verdict.hide()
            return
        self.verdict.setText(verdict.text())
        self.verdict.setProperty("level", "ok" if verdict.good else "bad")
        self.verdict.style().unpolish(self.verdict)
        self.verdict.style().polish(self.verdict)
        self.verdict.show()
        if self.with_buttons:
            self.set_saving(self.saving)

    def prepare(self) -> None:
        """Build the plot widget ahead of the first result (call when idle). The 3D widget is
        made when a result is shown (see :meth:`MeshView.close_view`)."""
        self.contour.prepare()

    def clear(self) -> None:
        """Leave the result: drop the 3D widget until the next one (and forget where the
        result was stored: the next one's :meth:`set_context` says)."""
        self.landmark_panel.place_button.setChecked(False)
        self.mesh_view.close_view()
        self.set_context()
        self.data = None
        self._shown_at = None
        self._guard.stop()
        self.saving = False
        if self.with_buttons:
            self.accept_button.setEnabled(False)
            self.retake_button.setEnabled(False)

    def set_result(self, data: ResultData, title: str = "Result", verdict=None) -> None:
        self.data = data
        self.landmark_panel.place_button.setChecked(False)
        self.landmark_panel.editor = None
        self.landmarks_button.blockSignals(True)
        self.landmarks_button.setChecked(False)
        self.landmarks_button.blockSignals(False)
        self.landmark_panel.hide()
        self._verdict = verdict
        self.saving = False
        self._shown_at = None  # the guard's clock starts once the result is on screen
        self._guard.stop()
        if self.with_buttons:
            self.accept_button.setEnabled(False)
            self.retake_button.setEnabled(False)
        self.set_verdict(verdict)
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
        QTimer.singleShot(0, self._start_guard)  # after the 3D view's first frame is drawn

    def restart_guard(self) -> None:
        """The result is on screen again (after the lock): wait the guard time once more."""
        if self.data is None or not self.with_buttons:
            return
        self._shown_at = None
        self._guard.stop()
        self.accept_button.setEnabled(False)
        self.retake_button.setEnabled(False)
        QTimer.singleShot(0, self._start_guard)

    def _start_guard(self) -> None:
        if self.data is None or self._shown_at is not None:
            return
        self._shown_at = time.monotonic()
        if self.with_buttons:
            self._guard.start(int(INPUT_GUARD_S * 1000))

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

    # -- export, report, landmarks -----------------------------------------------------
    def set_context(
        self,
        *,
        study=None,
        study_id: str | None = None,
        visit_id: str | None = None,
        reconstruction_id: str | None = None,
        landmarks=None,
    ) -> None:
        """Where the shown result is stored (see the class docstring); ``landmarks`` those
        stored with the visit (``Landmarks``), else they are proposed when first shown."""
        self.study, self.study_id, self.visit_id = study, study_id, visit_id
        self.reconstruction_id, self._stored_landmarks = reconstruction_id, landmarks
        if study is not None and visit_id is not None:
            self.landmark_panel.set_store(study, visit_id, reconstruction_id)
        else:
            self.landmark_panel.set_store(None, None)

    def export_to(self, path: str, *, y_up: bool = False) -> str:
        """Write the shown surface (mm) to ``path`` (.ply, .stl, .obj or .dcm: DICOM
        Encapsulated STL with the study ID as patient ID)."""
        from bctscan.report import export_mesh

        if self.data is None:
            raise ValueError("no result to export")
        out = export_mesh(
            path, self.data.vertices, self.data.faces, y_up=y_up, patient_id=self.study_id
        )
        self.exported.emit(str(out))
        return str(out)

    def _export_clicked(self) -> None:
        if self.data is None:
            return
        filters = "PLY mesh (*.ply);;STL mesh (*.stl);;OBJ mesh (*.obj)" + (
            ";;DICOM encapsulated STL (*.dcm)" if self.study_id else ""
        )
        path, _ = QFileDialog.getSaveFileName(self, "Export the surface", "", filters)
        if path:
            try:
                self.export_to(path)
            except Exception as exc:  # noqa: BLE001 (a refusal, said in words)
                self.summary.setText(f"Not exported: {exc}")

    def write_report(self, path: str) -> None:
        """The visit report to ``path`` (PDF): written here (off the GUI thread) when the
        result's study and visit are known, else asked of the window (``report_requested``)."""
        if self.study is None or self.visit_id is None:
            self.report_requested.emit(path)
            return
        self.report_button.setEnabled(False)
        self.report_button.setText("Writing report…")
        th = _ReportThread(self.study, self.visit_id, path, self)
        th.done.connect(self._report_done)
        th.failed.connect(self._report_error)
        self._report_thread = th
        th.start()

    def _report_done(self, path: str) -> None:
        self.report_button.setEnabled(True)
        self.report_button.setText("Report…")
        self.report_written.emit(path)

    def _report_error(self, message: str) -> None:
        self.report_button.setEnabled(True)
        self.report_button.setText("Report…")
        self.summary.setText(f"No report: {message}")
        self.report_failed.emit(message)

    def _report_clicked(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Visit report", "", "PDF (*.pdf)")
        if path:
            if not path.lower().endswith(".pdf"):
                path += ".pdf"
            self.write_report(path)

    def _show_landmarks(self, on: bool) -> None:
        if self.data is None:
            return
        if on and self.landmark_panel.editor is None:
            self.landmark_panel.set_surface(
                self.data.vertices, self.data.faces, self._stored_landmarks
            )
        self.landmark_panel.setVisible(on)
        if not on:
            self.landmark_panel.place_button.setChecked(False)
        self._redraw()

    def _redraw(self) -> None:
        if self.data is None:
            return
        i = self.map_combo.currentIndex()
        cmap = self.data.maps[i] if 0 <= i < len(self.data.maps) else None
        self.mesh_view.show_mesh(self.data.vertices, self.data.faces, cmap)
        if self.landmarks_button.isChecked():
            self.landmark_panel.draw()
        if cmap is not None and cmap.neutral is not None:
            lo, hi = colour_range(cmap)
            self.legend.setText(
                f"Colour scale fixed at {lo:+.0f} to {hi:+.0f} mm (red: further out, blue: "
                f"further in). Grey: less than {cmap.neutral:.0f} mm, within measurement "
                "error."
            )
            self.legend.show()
        else:
            self.legend.hide()
