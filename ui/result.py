"""The result screen: the torso mesh in an embedded 3D view (:mod:`ui.mesh_view`), colour maps,
the contour-error plot (:mod:`ui.contour_plot`), Accept / Retake, Export, Report, landmarks.

pyvista/VTK (about 2 s to import) and matplotlib are imported only when the first result is
shown, never at start-up. The 3D view needs a real X server (Xvfb in tests); it cannot be
hosted by ``QT_QPA_PLATFORM=offscreen``.
"""

from __future__ import annotations

import time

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

from .contour_plot import ContourPlot, draw_contour
from .measures_panel import MeasuresPanel
from .mesh_view import MeshView, colour_range, colour_table
from .model import ResultData, depth_map

__all__ = [
    "INPUT_GUARD_S",
    "ContourPlot",
    "MeshView",
    "ResultView",
    "colour_range",
    "colour_table",
    "draw_contour",
]

#: A result must have been on screen this long before Accept or Retake take a click, s
#: (a click meant for the processing screen's Cancel never lands on them).
INPUT_GUARD_S = 1.0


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
    back_requested = Signal()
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
        self.reset_button.clicked.connect(self._reset_view)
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
        self.measures = MeasuresPanel()
        side = QWidget()
        side_col = QVBoxLayout(side)
        side_col.setContentsMargins(0, 0, 0, 0)
        side_col.addWidget(self.contour, 1)
        side_col.addWidget(self.measures)
        split.addWidget(self.mesh_view)
        split.addWidget(side)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)
        split.setSizes([700, 420])
        split.setChildrenCollapsible(False)
        self.splitter = split
        outer.addWidget(split, 1)
        from .landmark_picker import LandmarkPanel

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
        # a stored result (opened from the visit history): no Accept, no Retake, only Back
        self.back_button = QPushButton("◀  Back to the visits")
        self.back_button.setObjectName("backToVisits")
        self.back_button.setMinimumHeight(56)
        self.back_button.clicked.connect(self.back_requested)
        self.back_button.hide()
        self.stored = False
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
            b.addWidget(self.back_button, 1)
            outer.addLayout(b)
            self.accept_button.setEnabled(False)
            self.retake_button.setEnabled(False)
        self.with_buttons = with_buttons
        self.saving = False

    def _reset_view(self) -> None:
        self.mesh_view.reset_camera()
        if self.mesh_view.plotter is not None:
            self.mesh_view.plotter.render()

    # -- the input guard ----------------------------------------------------------------
    def ready(self) -> bool:
        """True once the result has been on screen for :data:`INPUT_GUARD_S`."""
        return self._shown_at is not None and time.monotonic() - self._shown_at >= INPUT_GUARD_S

    def _arm(self) -> None:
        if self.data is None or not self.with_buttons:
            return
        if not self.ready():  # a timer may fire a little early: try again
            since = time.monotonic() - (self._shown_at or time.monotonic())
            self._guard.start(max(1, int((INPUT_GUARD_S - since) * 1000) + 1))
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
        if self.ready() and not self.saving and not self.stored:
            self.accept_requested.emit()

    def _retake_clicked(self) -> None:
        if self.ready() and not self.saving and not self.stored:
            self.retake_requested.emit()

    def keyPressEvent(self, event) -> None:
        """Enter accepts (after the guard), or retakes when the focus is on Retake."""
        key = event.key()
        if key in (Qt.Key.Key_Return, Qt.Key.Key_Enter) and self.with_buttons and not self.stored:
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
        self.set_stored(False)
        self.measures.show_measures(None)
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

    # -- a stored result ----------------------------------------------------------------
    def set_stored(self, stored: bool, words: str = "") -> None:
        """Show a result already in the study (read only: no Accept, no Retake; Back to the
        visits instead), ``words`` saying whose and from when; ``False``: a live result."""
        self.stored = stored
        if self.with_buttons:
            self.accept_button.setVisible(not stored)
            self.retake_button.setVisible(not stored)
            self.back_button.setVisible(stored)
        if stored:
            self.set_verdict(None)
            self.summary.setText(words + (" " + self.data.summary if self.data else ""))

    # -- export, report, landmarks -----------------------------------------------------
    def set_context(
        self,
        *,
        study=None,
        study_id: str | None = None,
        visit_id: str | None = None,
        reconstruction_id: str | None = None,
        landmarks=None,
        landmarks_by: str | None = None,
    ) -> None:
        """Where the shown result is stored (see the class docstring); ``landmarks`` those
        stored with the visit (``Landmarks``, saved by ``landmarks_by``), else they are
        proposed when first shown."""
        self.study, self.study_id, self.visit_id = study, study_id, visit_id
        self.reconstruction_id, self._stored_landmarks = reconstruction_id, landmarks
        self._landmarks_by = landmarks_by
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
                self.data.vertices,
                self.data.faces,
                self._stored_landmarks,
                saved_by=getattr(self, "_landmarks_by", None),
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
