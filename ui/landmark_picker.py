"""Landmark correction on the result's 3D view: choose a landmark, click on the surface.

:class:`LandmarkEditor` holds the positions (no Qt, no VTK: a click's 3D point snaps to the
mesh's closest vertex, :class:`bctscan.assess.VertexSnap`, and the landmark becomes
``manual``). :class:`LandmarkPanel` is the strip under the 3D view: which landmark the next
click places, Propose (the library's proposal again), Save (with the visit, by who is logged
in); it draws the landmarks as labelled points in the pyvista view and turns point picking on
while "Place by clicking" is down.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6.QtCore import Signal
from PySide6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QPushButton, QWidget

#: What the panel calls each landmark (the patient's sides).
LABELS = {
    "sternal_notch": "Sternal notch",
    "nipple_left": "Nipple, her left",
    "nipple_right": "Nipple, her right",
    "imf_left": "Fold (lowest point), her left",
    "imf_right": "Fold (lowest point), her right",
}
_SHORT = {
    "sternal_notch": "SN",
    "nipple_left": "N L",
    "nipple_right": "N R",
    "imf_left": "F L",
    "imf_right": "F R",
}


class LandmarkEditor:
    """The landmarks of one surface while they are being corrected.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    landmarks : bctscan.assess.Landmarks, optional
        The starting positions (default: proposed from the surface, which takes seconds).
    """

    def __init__(self, vertices, faces, landmarks=None) -> None:
        from bctscan.assess import VertexSnap

        self._snap = VertexSnap(vertices)
        self.vertices = self._snap.vertices
        self.faces = np.asarray(faces)
        if landmarks is None:
            landmarks = self.propose()
        self.landmarks = landmarks

    def propose(self):
        """The library's proposal for this surface (all ``auto``)."""
        from bctscan.assess import detect_landmarks

        self.landmarks = detect_landmarks(self.vertices, self.faces)
        return self.landmarks

    def place(self, name: str, point) -> np.ndarray:
        """Put ``name`` at the mesh vertex closest to ``point`` (mm); it becomes ``manual``.

        Returns
        -------
        (3,) float
            The position used (mm).
        """
        if name not in LABELS:
            raise ValueError(f"unknown landmark {name!r}")
        pos = self._snap.snap(point)
        self.landmarks = self.landmarks.with_overrides({name: pos})
        return pos

    @property
    def manual(self) -> list[str]:
        return [k for k in LABELS if self.landmarks.source.get(k) == "manual"]

    def as_dict(self) -> dict:
        return self.landmarks.as_dict()


class LandmarkPanel(QWidget):
    """Which landmark a click places, Propose, Save; drives picking on a :class:`MeshView`.

    Signals
    -------
    landmarks_changed(dict)
        After each click (``Landmarks.as_dict()``).
    save_requested(dict)
        Save pressed: the window stores it with the visit
        (:meth:`bctscan.store.Study.save_visit_landmarks`), unless :meth:`set_store` was given
        a study, in which case the panel stores it and emits ``saved(dict)`` (the record).
    """

    landmarks_changed = Signal(dict)
    save_requested = Signal(dict)
    saved = Signal(dict)

    def __init__(self, mesh_view, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("landmarkPanel")
        self.mesh_view = mesh_view
        self.editor: LandmarkEditor | None = None
        self._store: tuple[Any, str | None, str | None] | None = None
        row = QHBoxLayout(self)
        row.setContentsMargins(0, 0, 0, 0)
        self.place_button = QPushButton("Place by clicking")
        self.place_button.setObjectName("placeLandmark")
        self.place_button.setCheckable(True)
        self.place_button.toggled.connect(self._picking)
        self.which = QComboBox()
        self.which.setObjectName("landmarkChoice")
        for k, label in LABELS.items():
            self.which.addItem(label, k)
        self.propose_button = QPushButton("Propose again")
        self.propose_button.clicked.connect(self._propose)
        self.save_button = QPushButton("Save landmarks")
        self.save_button.setObjectName("saveLandmarks")
        self.save_button.clicked.connect(self._save)
        self.status = QLabel("")
        self.status.setObjectName("landmarkStatus")
        for w in (self.place_button, self.which, self.propose_button, self.save_button):
            row.addWidget(w)
        row.addWidget(self.status, 1)

    # -- data ---------------------------------------------------------------------------
    def set_surface(self, vertices, faces, landmarks=None, saved_by: str | None = None) -> None:
        """A new surface; ``landmarks`` (e.g. those stored with the visit, ``saved_by`` whom)
        or a proposal."""
        self.editor = LandmarkEditor(vertices, faces, landmarks)
        self.status.setText((f"saved by {saved_by}; " if saved_by else "") + self._words())
        self.draw()

    def set_store(self, study, visit_id: str | None, reconstruction_id: str | None = None) -> None:
        """Save into this study's visit directly (the study logged in as the operator); a
        ``None`` study: Save asks the window (``save_requested``)."""
        self._store = None if study is None else (study, visit_id, reconstruction_id)

    def _words(self) -> str:
        if self.editor is None:
            return ""
        m = self.editor.manual
        return (
            "placed by hand: " + ", ".join(_SHORT[k] for k in m)
            if m
            else "proposed from the surface"
        )

    # -- picking ------------------------------------------------------------------------
    def _picking(self, on: bool) -> None:
        pl = self.mesh_view.plotter
        if pl is None:
            return
        if on:
            pl.enable_point_picking(
                callback=self.picked,
                left_clicking=True,
                show_message=False,
                show_point=False,
                use_picker=True,
                pickable_window=False,
            )
        else:
            pl.disable_picking()

    def picked(self, point, *args) -> None:
        """A click on the surface (the picker's 3D point, mm): place the chosen landmark."""
        if self.editor is None or point is None:
            return
        name = self.which.currentData()
        self.editor.place(name, point)
        self.status.setText(self._words())
        self.draw()
        self.landmarks_changed.emit(self.editor.as_dict())
        # the next click most likely places the next landmark
        self.which.setCurrentIndex((self.which.currentIndex() + 1) % self.which.count())

    def _propose(self) -> None:
        if self.editor is None:
            return
        self.editor.propose()
        self.status.setText(self._words())
        self.draw()
        self.landmarks_changed.emit(self.editor.as_dict())

    def _save(self) -> None:
        if self.editor is None:
            return
        doc = self.editor.as_dict()
        if self._store is None:
            self.save_requested.emit(doc)
            return
        study, visit_id, rid = self._store
        try:  # the study decides who may (the logged-in operator's role)
            rec = study.save_visit_landmarks(visit_id, doc, reconstruction=rid)
        except Exception as exc:  # noqa: BLE001  the store's refusals and errors, all shown
            from .errors import report

            self.status.setText("not saved; " + self._words())
            report(exc, title="The landmarks could not be saved", parent=self)
            return
        self.status.setText(f"saved by {rec['placed_by']}; " + self._words())
        self.saved.emit(rec)

    def draw(self) -> None:
        """(Re)draw the landmarks in the 3D view (after every redraw of the surface)."""
        pl = self.mesh_view.plotter
        if pl is None or self.editor is None:
            return
        lm = self.editor.landmarks
        names = list(LABELS)
        pts = np.stack([lm[k] for k in names])
        colours = ["#e66100" if lm.source.get(k) == "manual" else "#5ec8ff" for k in names]
        for k, p, c in zip(names, pts, colours):
            pl.add_points(
                p[None],
                color=c,
                point_size=14,
                render_points_as_spheres=True,
                name=f"lm-{k}",
                pickable=False,
                render=False,
                reset_camera=False,
            )
        pl.add_point_labels(
            pts,
            [_SHORT[k] for k in names],
            font_size=12,
            text_color="white",
            shape_opacity=0.0,
            name="lm-labels",
            pickable=False,
            render=False,
            reset_camera=False,
            always_visible=True,
            show_points=False,
        )
        pl.render()
