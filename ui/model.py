"""What the result view shows, as plain data (Qt-free: built in the worker process)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Change maps use this fixed, symmetric scale (mm) so that visits compare at a glance.
CHANGE_RANGE_MM = 5.0
#: Differences smaller than this (mm) are within the scanner's measurement error: neutral.
WITHIN_ERROR_MM = 1.0


@dataclass
class ColourMap:
    """Per-vertex scalars to paint the mesh with."""

    name: str
    values: np.ndarray  # (V,) float, mm
    unit: str = "mm"
    cmap: str = "viridis"
    symmetric: bool = False
    #: Fixed colour range: -vmax..+vmax mm (symmetric) or 0..vmax; None = from the data.
    vmax: float | None = None
    #: |value| below this is shown neutral (within measurement error); None = no band.
    neutral: float | None = None


@dataclass
class ContourData:
    """Contour error along the torso height (from :func:`bctscan.assess.contour_error`)."""

    height_mm: np.ndarray
    error_mm: np.ndarray
    label: str = "contour error"
    summary: str = ""
    roi_range_mm: tuple[float, float] | None = None
    #: The library's :class:`bctscan.assess.ContourError` (drawn by
    #: :func:`bctscan.report.draw_contour_error`, uncovered rows marked and left out).
    error: object = None


@dataclass
class ResultData:
    vertices: np.ndarray
    faces: np.ndarray
    maps: list[ColourMap] = field(default_factory=list)
    contour: ContourData | None = None
    contour_note: str = ""
    summary: str = ""


def depth_map(vertices: np.ndarray) -> ColourMap:
    z = np.asarray(vertices)[:, 2]
    return ColourMap("Depth from the cameras", z - float(np.median(z)), "mm", "viridis")
