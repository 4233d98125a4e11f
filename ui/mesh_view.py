"""The result's 3D view: the torso mesh in an embedded pyvista view, painted with a colour map.

pyvista/VTK (about 2 s to import) and matplotlib are imported only when the first result is
shown, never at start-up. The 3D view needs a real X server (Xvfb in tests); it cannot be
hosted by ``QT_QPA_PLATFORM=offscreen``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from .model import ColourMap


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


class MeshView(QWidget):
    """A pyvistaqt QtInteractor (rotate: left drag, pan: middle/shift drag, zoom: wheel)."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("meshView")
        self._layout = QVBoxLayout(self)
        self._layout.setContentsMargins(0, 0, 0, 0)
        self.plotter: Any = None  # pyvistaqt.QtInteractor, made with the first result
        self.mesh: Any = None  # pyvista.PolyData on screen
        self._key: tuple[int, int, int] | None = None  # which arrays it was made from
        self._new_geometry = False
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
        kw: dict[str, Any] = dict(smooth_shading=True, show_scalar_bar=True, render=False)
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
