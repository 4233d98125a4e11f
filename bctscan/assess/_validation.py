"""Side-view contour errors of a reconstruction against a virtual capture (the paper's Fig. 10)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bctscan.errors import InputError

if TYPE_CHECKING:
    from bctscan.assess._contour import ContourError


def capture_contours(
    vertices: np.ndarray,
    faces: np.ndarray | None,
    truth: Any,
    capture_dir: str | Path | None = None,
) -> tuple[list[ContourError], dict[str, str]]:
    """Contour errors against the true mesh and, when the capture has one, the side photograph.

    Parameters
    ----------
    vertices : (V, 3) float64, mm, left-camera frame
    faces : (F, 3) int or None
        None (a point cloud) gives no contour: there is no silhouette.
    truth : GroundTruth
        With the side camera (``side_K``, ``side_R``, ``side_T``).
    capture_dir : path, optional
        The capture folder; its ``side.jpg`` is segmented when present.

    Returns
    -------
    contours : list of ContourError
    notes : dict of str -> str
        Why a contour could not be computed, by source.
    """
    from bctscan.assess._contour import contour_error

    contours: list[ContourError] = []
    notes: dict[str, str] = {}
    if faces is None or len(faces) == 0:
        return contours, {"all": "the mesh has no faces (point cloud): no silhouette to compare"}
    try:
        contours.append(contour_error(vertices, faces, truth, reference=truth))
    except InputError as exc:
        notes["reference mesh"] = str(exc)
    side = Path(capture_dir) / "side.jpg" if capture_dir is not None else None
    if side is not None and side.is_file():
        from bctscan.io import read_image

        try:
            contours.append(
                contour_error(
                    vertices,
                    faces,
                    truth,
                    side_image=read_image(side),
                    roi=truth,
                    coverage_reference=truth,
                )
            )
        except InputError as exc:
            notes["side image"] = str(exc)
    return contours, notes
