"""Accuracy of a reconstruction against the virtual rig's ground truth.

Definitions
-----------
error
    Distance from each reconstructed vertex to the true surface, point-to-triangle (see
    :mod:`bctscan.assess._closest`; ``exact=True`` for verified exact distances), in mm.
coverage
    Share of the true surface that both cameras see and the projector lights -- the truth's
    ``visible`` left pixels, taking every ``coverage_stride``-th row and column -- whose true
    3D point has a reconstructed vertex within :data:`bctscan.constants.COVERAGE_RADIUS_MM`.
breast ROI
    The truth faces flagged ``face_roi``. A reconstructed vertex is in the ROI when its closest
    true face is; a coverage sample is in the ROI when the true face it lies on is (its closest
    true face, at distance ~0), so both use the same, exact ROI surface.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from bctscan import constants
from bctscan.assess._closest import MeshQuery, check_points
from bctscan.errors import InputError


@dataclass(frozen=True)
class AccuracyTargets:
    """Pass limits for :meth:`AccuracyReport.meets`; ``None`` means "not checked".

    Distances in mm, coverages as fractions in [0, 1].
    """

    name: str
    mean_max: float | None = None
    p95_max: float | None = None
    max_roi_max: float | None = None
    n_gross_max: int | None = 0
    coverage_min: float | None = None
    coverage_roi_min: float | None = None


#: The accuracy targets, light-skin scene.
LIGHT_SKIN_TARGETS = AccuracyTargets(
    name="light-skin",
    mean_max=0.25,
    p95_max=0.8,
    max_roi_max=2.0,
    n_gross_max=0,
    coverage_min=0.90,
    coverage_roi_min=0.95,
)

#: The accuracy targets, hard scene (dark skin, marks, scar, defect, strong hot spot).
HARD_SCENE_TARGETS = AccuracyTargets(
    name="hard-scene",
    mean_max=0.4,
    max_roi_max=3.0,
    n_gross_max=0,
    coverage_min=0.85,
)


@dataclass(frozen=True)
class AccuracyReport:
    """Accuracy numbers of one reconstruction (mm; coverages as fractions).

    ``n_vertices`` is the number of vertices given; ``n_evaluated`` how many were measured
    (smaller only when ``max_vertices`` asked for a deterministic subsample: every
    ``subsample_step``-th vertex). Statistics over an empty set are NaN.
    """

    n_vertices: int
    n_evaluated: int
    subsample_step: int
    exact: bool
    mean: float
    median: float
    rms: float
    p95: float
    max: float
    n_roi: int
    mean_roi: float
    max_roi: float
    n_gross: int
    gross_threshold_mm: float
    coverage: float
    coverage_roi: float
    n_coverage_samples: int
    n_coverage_samples_roi: int
    coverage_radius_mm: float
    seconds: float
    errors: np.ndarray | None = field(repr=False, compare=False, default=None)
    in_roi: np.ndarray | None = field(repr=False, compare=False, default=None)

    def as_dict(self) -> dict[str, Any]:
        """The numbers as a JSON-ready dict (no per-vertex arrays).

        Returns
        -------
        dict
            Field name to value; non-finite floats become None.
        """
        d = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("errors", "in_roi")
        }
        return {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in d.items()
        }

    def to_json(self) -> str:
        """The numbers as JSON text.

        Returns
        -------
        str
            :meth:`as_dict` serialised.
        """
        return json.dumps(self.as_dict())

    def format(self) -> str:
        """A short human-readable table.

        Returns
        -------
        str
            One line per group of numbers (mm and percent).
        """

        def mm(x: float) -> str:
            return "   n/a" if not np.isfinite(x) else f"{x:6.3f}"

        def pct(x: float) -> str:
            return "   n/a" if not np.isfinite(x) else f"{100 * x:5.1f}%"

        sub = "" if self.subsample_step == 1 else f" (every {self.subsample_step}th measured)"
        lines = [
            f"vertices        {self.n_vertices}{sub}",
            f"error mm        mean {mm(self.mean)}  median {mm(self.median)}  rms {mm(self.rms)}",
            f"                p95  {mm(self.p95)}  max    {mm(self.max)}",
            f"breast ROI mm   mean {mm(self.mean_roi)}  max    {mm(self.max_roi)}"
            f"  ({self.n_roi} vertices)",
            f"gross > {self.gross_threshold_mm:g} mm  {self.n_gross}",
            f"coverage        {pct(self.coverage)}  ROI {pct(self.coverage_roi)}"
            f"  (within {self.coverage_radius_mm:g} mm)",
        ]
        return "\n".join(lines)

    def failures(self, targets: AccuracyTargets) -> list[str]:
        """What misses ``targets``, one phrase each (empty when all are met).

        Parameters
        ----------
        targets : AccuracyTargets
            The limits to check against.

        Returns
        -------
        list of str
            One phrase per missed limit, with the value and the target.
        """
        checks = [
            ("mean error", self.mean, targets.mean_max, "<=", "mm"),
            ("95th percentile", self.p95, targets.p95_max, "<=", "mm"),
            ("max error in ROI", self.max_roi, targets.max_roi_max, "<=", "mm"),
            (
                f"vertices off by more than {self.gross_threshold_mm:g} mm",
                self.n_gross,
                targets.n_gross_max,
                "<=",
                "",
            ),
            ("coverage", self.coverage, targets.coverage_min, ">=", ""),
            ("ROI coverage", self.coverage_roi, targets.coverage_roi_min, ">=", ""),
        ]
        out = []
        for name, value, limit, op, unit in checks:
            if limit is None:
                continue
            ok = np.isfinite(value) and (value <= limit if op == "<=" else value >= limit)
            if not ok:
                pc = name.endswith("coverage")
                out.append(
                    f"{name} {_fmt_limit(value, unit, pc)}"
                    f" (target {op} {_fmt_limit(limit, unit, pc)})"
                )
        return out

    def meets(self, targets: AccuracyTargets) -> bool:
        """True when every limit in ``targets`` is met.

        Parameters
        ----------
        targets : AccuracyTargets
            The limits to check against.

        Returns
        -------
        bool
            Whether :meth:`failures` is empty.
        """
        return not self.failures(targets)


def _fmt_limit(x: Any, unit: str, percent: bool) -> str:
    """A value or its limit as :meth:`AccuracyReport.failures` words it."""
    if percent:
        return f"{100 * x:.1f}%"
    return f"{x:.3f} {unit}".strip() if isinstance(x, float) else f"{x}"


def _stat(fn: Callable[[np.ndarray], Any], x: np.ndarray) -> float:
    return float(fn(x)) if len(x) else float("nan")


def _truth_arrays(truth: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    missing = [
        a for a in ("vertices", "faces", "face_roi", "visible", "points") if not hasattr(truth, a)
    ]
    if missing:
        raise InputError(
            f"ground truth object lacks {', '.join(missing)}; load it with bctscan.sim.load_truth"
        )
    face_roi = np.asarray(truth.face_roi, dtype=bool)
    if face_roi.shape != (len(np.asarray(truth.faces)),):
        raise InputError(f"truth face_roi has shape {face_roi.shape}, expected one flag per face")
    visible = np.asarray(truth.visible, dtype=bool)
    points = np.asarray(truth.points)
    if visible.ndim != 2 or points.shape != visible.shape + (3,):
        raise InputError(
            f"truth visible {visible.shape} and points {points.shape} do not match as (H, W)"
            " and (H, W, 3)"
        )
    return face_roi, visible, points


def coverage_samples(truth: Any, stride: int = 4) -> np.ndarray:
    """True 3D points of every ``stride``-th visible left pixel (rows and columns).

    Parameters
    ----------
    truth : GroundTruth-like
        An object with ``visible (H, W)`` and ``points (H, W, 3)`` (and the other arrays
        :func:`surface_accuracy` needs).
    stride : int
        Take every n-th visible pixel row and column.

    Returns
    -------
    (S, 3) float64 ndarray, mm
        The finite sample points.
    """
    _, visible, points = _truth_arrays(truth)
    vis = visible[::stride, ::stride]
    pts = np.asarray(points[::stride, ::stride][vis], dtype=np.float64)
    return pts[np.isfinite(pts).all(axis=1)]


def surface_accuracy(
    vertices: ArrayLike | Any,
    truth: Any,
    *,
    roi: bool = True,
    max_vertices: int | None = None,
    coverage_stride: int = 4,
    query: MeshQuery | None = None,
    exact: bool = False,
) -> AccuracyReport:
    """Accuracy of reconstructed vertices against the ground truth.

    Parameters
    ----------
    vertices : (V, 3) float, mm, left-camera frame
        Reconstructed vertices (NaN rows are rejected, not ignored), or any object with a
        ``vertices`` attribute (a ``Reconstruction``, a trimesh).
    truth : GroundTruth-like
        Any object with ``vertices (V,3)``, ``faces (F,3)``, ``face_roi (F,)``,
        ``visible (H,W)`` and ``points (H,W,3)`` (as :func:`bctscan.sim.load_truth` returns).
    roi : bool
        Compute the breast-ROI numbers (``face_roi``); NaN when False.
    max_vertices : int, optional
        Measure at most this many vertices, every ``ceil(V / max_vertices)``-th one
        (deterministic). Default: all. Coverage always uses all vertices.
    coverage_stride : int
        Take every n-th visible pixel row and column as coverage samples.
    query : MeshQuery, optional
        A prepared truth-mesh query to reuse across calls.
    exact : bool
        Verified exact closest points (slower); the default candidate search can over-estimate
        a handful of errors by ~1e-3 mm (see :mod:`bctscan.assess._closest`).

    Returns
    -------
    AccuracyReport
        The error, ROI and coverage numbers.
    """
    t0 = time.perf_counter()
    v = check_points(getattr(vertices, "vertices", vertices), "reconstructed vertices")
    if len(v) == 0:
        raise InputError("the reconstruction has no vertices; nothing to assess")
    face_roi, _, _ = _truth_arrays(truth)
    q = query or MeshQuery(truth.vertices, truth.faces, what="truth mesh")

    step = 1
    if max_vertices is not None and len(v) > max_vertices:
        step = int(np.ceil(len(v) / max_vertices))
    sel = v[::step]
    cp = q.closest(sel, exact=exact)
    err = cp.distance
    in_roi = face_roi[cp.face] if roi else np.zeros(len(err), dtype=bool)
    err_roi = err[in_roi]

    samples = coverage_samples(truth, coverage_stride)
    radius = constants.COVERAGE_RADIUS_MM
    if len(samples):
        d, _ = cKDTree(v).query(samples, k=1, distance_upper_bound=radius, workers=-1)
        covered = np.isfinite(d)
        coverage = float(covered.mean())
        if roi:
            s_roi = face_roi[q.closest(samples).face]
            coverage_roi = float(covered[s_roi].mean()) if s_roi.any() else float("nan")
            n_roi_samples = int(s_roi.sum())
        else:
            coverage_roi, n_roi_samples = float("nan"), 0
    else:
        coverage = coverage_roi = float("nan")
        n_roi_samples = 0

    return AccuracyReport(
        n_vertices=len(v),
        n_evaluated=len(sel),
        subsample_step=step,
        exact=exact,
        mean=_stat(np.mean, err),
        median=_stat(np.median, err),
        rms=_stat(lambda e: np.sqrt(np.mean(e * e)), err),
        p95=_stat(lambda e: np.percentile(e, 95), err),
        max=_stat(np.max, err),
        n_roi=int(in_roi.sum()),
        mean_roi=_stat(np.mean, err_roi) if roi else float("nan"),
        max_roi=_stat(np.max, err_roi) if roi else float("nan"),
        n_gross=int((err > constants.GROSS_ERROR_MM).sum()),
        gross_threshold_mm=constants.GROSS_ERROR_MM,
        coverage=coverage,
        coverage_roi=coverage_roi,
        n_coverage_samples=len(samples),
        n_coverage_samples_roi=n_roi_samples,
        coverage_radius_mm=radius,
        seconds=time.perf_counter() - t0,
        errors=err,
        in_roi=in_roi,
    )
