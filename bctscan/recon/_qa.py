"""``ReconstructionQA``: the pipeline's own account of a reconstruction, as a typed record.

``Reconstruction.report`` is this record; ``Reconstruction.qa`` is its JSON-ready dict
(:meth:`ReconstructionQA.as_dict`), which the store and the reports save.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal


@dataclass(frozen=True)
class ReconstructionQA:
    """Quality figures of one reconstruction (``_left``/``_right``: per image).

    Attributes
    ----------
    stripes_left, stripes_right : int
        Stripes labelled.
    landmark_confidence_left, landmark_confidence_right : float, [0, 1]
    landmark_rows_left, landmark_rows_right : int
        Rectified rows where the landmark was seen.
    period_px_left, period_px_right : float
        Overall stripe period, px.
    stripe_angle_deg_left, stripe_angle_deg_right : float
        Overall stripe tilt from vertical, degrees.
    edges_left, edges_right : int
        Labelled sub-pixel stripe edges.
    matches : int
        Edge correspondences kept.
    outliers_dropped : int
        Dropped by the Gottlieb–Shu outlier test.
    off_plane_dropped : int
        Dropped by the light-plane check (not on their stripe's light plane).
    off_plane_fraction : float
        Their share of the matched points.
    outline_edges_dropped : int
        Outer edges at outlines left out: in one picture they lie on another surface.
    plane_tolerance_periods : float or None
        The light-plane tolerance used, stripe periods.
    confidence_median : float or None
        Median per-vertex confidence.
    verdict : {"good", "check"}
        ``check``: look at the surface before accepting it (``verdict_reasons`` say why).
    verdict_reasons : list of str
    stripe_centres : int
        Correspondences added half-way between edges.
    rows_matched_fraction : float
        Share of the striped rows with matches.
    points, triangles : int
        Mesh size.
    saturated_left, saturated_right : float
        Share of each image's pixels at full scale.
    calibration_id : str
    warnings : list of str
        Plain-language notes for the operator.
    """

    stripes_left: int
    stripes_right: int
    landmark_confidence_left: float
    landmark_confidence_right: float
    landmark_rows_left: int
    landmark_rows_right: int
    period_px_left: float
    period_px_right: float
    stripe_angle_deg_left: float
    stripe_angle_deg_right: float
    edges_left: int
    edges_right: int
    matches: int
    outliers_dropped: int
    off_plane_dropped: int
    off_plane_fraction: float
    plane_tolerance_periods: float | None
    confidence_median: float | None
    verdict: Literal["good", "check"]
    verdict_reasons: list[str] = field(default_factory=list)
    stripe_centres: int = 0
    outline_edges_dropped: int = 0
    rows_matched_fraction: float = 0.0
    points: int = 0
    triangles: int = 0
    saturated_left: float = 0.0
    saturated_right: float = 0.0
    calibration_id: str = ""
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict (what ``Reconstruction.qa`` holds).

        Returns
        -------
        dict
            Every field by name, lists and plain numbers only.
        """
        return asdict(self)
