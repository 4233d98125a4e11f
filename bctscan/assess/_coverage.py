"""Surface coverage from the side-view contour error, and snapping picked points to vertices.

How much of the torso height and of the breast region a surface covers (its contour error's
valid rows), and where a landmark placed by hand goes (the picked point's closest vertex).
The app's result screen shows these numbers and places landmarks this way; they live here so
that the app only shows them (and any other caller gets the same rule).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import check_points
from bctscan.assess._contour import ContourError


def height_coverage(err: ContourError) -> float:
    """Share of the compared torso height whose contour is valid (covered and measurable).

    Parameters
    ----------
    err : ContourError
        From :func:`~bctscan.assess.contour_error`.

    Returns
    -------
    float
        ``valid`` rows / all rows, 0..1 (0.0 when no row was compared).
    """
    valid = np.asarray(err.valid, dtype=bool)
    return float(valid.mean()) if valid.size else 0.0


def breast_coverage(err: ContourError | None) -> float | None:
    """Share of the breast region's rows whose contour is valid (covered by the scan).

    Parameters
    ----------
    err : ContourError or None
        From :func:`~bctscan.assess.contour_error`; its ``in_roi`` rows are the breast region.

    Returns
    -------
    float or None
        ``valid`` rows in the region / rows in the region, 0..1; None without a contour error,
        without a breast region, or when the two masks do not match.
    """
    if err is None:
        return None
    valid = np.asarray(err.valid, dtype=bool)
    roi = np.asarray(err.in_roi, dtype=bool)
    if valid.size == 0 or roi.size != valid.size or not roi.any():
        return None
    return float(valid[roi].mean())


class VertexSnap:
    """Snap points onto a surface's closest vertex (a KD-tree built once, queried per click).

    Parameters
    ----------
    vertices : (V, 3) float array, mm
        The surface's vertices.

    Raises
    ------
    InputError
        When the vertices are not a finite (V, 3) array.
    """

    def __init__(self, vertices: ArrayLike) -> None:
        from scipy.spatial import cKDTree

        v = check_points(vertices, "surface vertices")
        self.vertices = v
        self._tree = cKDTree(v)

    def snap(self, point: ArrayLike) -> np.ndarray:
        """The vertex closest to ``point``.

        Parameters
        ----------
        point : (3,) float array, mm
            A picked point (near the surface).

        Returns
        -------
        (3,) float64 ndarray, mm
            A copy of the closest vertex.
        """
        p = np.asarray(point, dtype=np.float64).reshape(3)
        _, i = self._tree.query(p)
        return np.array(self.vertices[int(i)], dtype=np.float64)
