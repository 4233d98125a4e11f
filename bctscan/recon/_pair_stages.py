"""Stages 7-9, on the pair: correspondences, the light-plane check, Gottlieb–Shu, points, mesh.

Each stage reads the two images' records (:class:`bctscan.recon._image_stages.ImageRecords`)
and the pair's earlier records, and returns a frozen record; refusals are raised here, with
what to do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bctscan.errors import InputError, ReconstructionError
from bctscan.recon._centres import stripe_centres
from bctscan.recon._context import RunContext
from bctscan.recon._gottlieb_shu import filter_matches
from bctscan.recon._image_stages import ImageRecords
from bctscan.recon._landmark import landmark_spacing_periods
from bctscan.recon._mesh import add_landmark_midpoints, edge_column, grid_mesh
from bctscan.recon._pencil import LightPencil, fit_pencil
from bctscan.recon._swap import looks_swapped
from bctscan.recon._triangulate import Matches, consistent_ends, match_edges


@dataclass(frozen=True)
class Matched:
    """Stage ``match``: edge correspondences with a plausible depth.

    Attributes
    ----------
    matches : Matches
    swap_misalignment_rows : float
        Median row difference of the stripes' ends in both images (0 when too few).
    ends_dropped : int
        Outer edges at outlines whose half-stripe is foreshortened unlike its neighbours'
        (on another surface in one picture).
    """

    matches: Matches
    swap_misalignment_rows: float
    ends_dropped: int = 0


@dataclass(frozen=True)
class PlaneChecked:
    """Stage ``pencil``: the matches on their projector edge's light plane.

    Attributes
    ----------
    matches : Matches
        Those within ``tolerance`` of their plane.
    pencil : LightPencil or None
        None when the check is off.
    tolerance : float
        Stripe periods (inf when the check is off).
    dropped : int
        Matches left out as off their plane.
    checked : int
        Matches the check saw.
    """

    matches: Matches
    pencil: LightPencil | None
    tolerance: float
    dropped: int
    checked: int


@dataclass(frozen=True)
class Smoothed:
    """Stage ``gottlieb_shu``: filtered sub-pixel columns and disparities along each run.

    ``run_id`` (K,) contiguous run of each match; ``x_left``, ``disparity`` (K,) px.
    """

    matches: Matches
    run_id: np.ndarray
    x_left: np.ndarray
    disparity: np.ndarray
    outliers: int


@dataclass(frozen=True)
class Points:
    """Stage ``triangulate``: 3D points (mm, original left camera frame) and the mesh's input.

    Attributes
    ----------
    matches : Matches
        The matches behind ``points`` (filtered ones back on their light plane).
    x_left, disparity : (K,) float ndarray
    points : (K, 3) float ndarray, mm
    residual : (K,) float ndarray or None
        Distance to the light plane, stripe periods (None when the check is off).
    dropped : int
        Points the filter carried off their plane (left out).
    grid : tuple
        ``(points (N, 3), column (N,), row (N,), run (N,))``: the vertices on the mesh rows.
    centres : tuple or None
        ``(points, column, row)`` of the stripe-centre vertices.
    n_centres : int
    """

    matches: Matches
    x_left: np.ndarray
    disparity: np.ndarray
    points: np.ndarray
    residual: np.ndarray | None
    dropped: int
    grid: tuple[Any, ...]
    centres: tuple[Any, ...] | None
    n_centres: int


@dataclass(frozen=True)
class Surface:
    """Stage ``mesh``: vertices (V, 3) mm, faces (F, 3) int, confidence (V,) in [0, 1]."""

    vertices: np.ndarray
    faces: np.ndarray
    confidence: np.ndarray


class PairRecords:
    """The pair's records so far (attributes named after the stages that made them)."""

    def __init__(self) -> None:
        self.match: Matched | None = None
        self.pencil: PlaneChecked | None = None
        self.gottlieb_shu: Smoothed | None = None
        self.triangulate: Points | None = None
        self.mesh: Surface | None = None


# --------------------------------------------------------------------------- the stages --
def match(ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords) -> Matched:
    """Stage ``match``: pair the left and right edges by projector edge and row.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    L, R : ImageRecords
        The left and right image's records.
    pair : PairRecords
        The pair's records so far.

    Returns
    -------
    Matched
        The matches with a plausible depth (outer edges whose half-stripe is foreshortened
        dropped) and the swap test's row misalignment.
    """
    p, rect = ctx.p, ctx.rect
    m = match_edges(L.edges.edges, R.edges.edges)
    if len(m) == 0:
        raise ReconstructionError(
            "no stripe edges could be matched between the left and right images"
        )
    Q = rect.Q
    depth = Q[2, 3] / (Q[3, 2] * m.disparity + Q[3, 3])
    if float(np.mean(depth > 0)) < 0.5:
        raise InputError(
            "left and right look swapped (the matched stripes give negative disparities); "
            "exchange the two images or the cameras' cables"
        )
    swapped, misalign = looks_swapped(
        (L.edges.edges, R.edges.edges),
        (L.rectify.inside, R.rectify.inside),
        (L.labels.area, R.labels.area),
        (L.rectify.strict_camera, R.rectify.strict_camera),
        rect,
        p,
    )
    if swapped:
        raise InputError(
            f"left and right look swapped (the stripes' ends disagree by {misalign:.0f} rows "
            "after rectification, and less when the pictures are exchanged); exchange the two "
            "images or the cameras' cables"
        )
    ok = (depth >= p.min_depth_mm) & (depth <= p.max_depth_mm)
    m = m.subset(ok)
    keep = consistent_ends(m, p.end_width_tolerance, _striped_beyond(m, L, R))
    return Matched(m.subset(keep), misalign, int((~keep).sum()))


def _striped_beyond(m: Matches, L: ImageRecords, R: ImageRecords) -> tuple[np.ndarray, np.ndarray]:
    """Whether the strict stripe area goes on a period left / right of each match.

    In either rectified picture: striped surface beyond the edge that could have lent it
    light (the grown area reaches past every outline by the Gabor window's half-width).
    """
    out = []
    for sign in (-1.0, 1.0):
        hit = np.zeros(len(m), bool)
        for im, x in ((L, m.x_left), (R, m.x_right)):
            area = im.rectify.strict
            h, w = area.shape
            c = np.rint(x + sign * im.spectrum.overall.period_px).astype(np.int64)
            inside = (c >= 0) & (c < w)
            hit[inside] |= area[m.row[inside], c[inside]]
        out.append(hit)
    return out[0], out[1]


def plane_check(
    ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords
) -> PlaneChecked:
    """Stage ``pencil``: drop the points that are off their projector edge's light plane.

    Every correctly labelled point lies on its projector edge's light plane, and all light
    planes share the projector axis: a check that does not use the labelling. A miscounted
    region (a wall counted on across the silhouette, a patch under the breast) is a period or
    more off its plane and is dropped.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters and rectification.
    L, R : ImageRecords
        The two images' records.
    pair : PairRecords
        The pair's records (``match`` is read).

    Returns
    -------
    PlaneChecked
        The matches kept, the light-plane model and how many were dropped.
    """
    p, m = ctx.p, pair.match.matches
    if p.pencil_tolerance_periods <= 0 or len(m) == 0:
        return PlaneChecked(m, None, float("inf"), 0, len(m))
    pts = ctx.rect.triangulate(m.x_left, m.row, m.disparity)
    pencil = fit_pencil(
        m.edge_id,
        pts,
        tolerance_periods=p.pencil_max_tolerance_periods,
        max_skip=p.pencil_max_skip,
        min_points=p.pencil_min_points,
    )
    if pencil is None:
        raise ReconstructionError(
            "too little of the surface was matched to check the stripe labels against the "
            "projector's geometry; make sure the torso fills the middle of both pictures and the "
            "stripes are sharp"
        )
    res = pencil.residual_periods(m.edge_id, pts)
    # The bound follows the data's own scatter (robust sigmas: real lenses and calibrations
    # scatter more than the virtual rig), between the two parameters.
    fin = res[np.isfinite(res)]
    sigma = 1.4826 * float(np.median(fin)) if fin.size else 0.0
    tol = float(
        np.clip(p.pencil_sigmas * sigma, p.pencil_tolerance_periods, p.pencil_max_tolerance_periods)
    )
    off = ~(res <= tol)
    kept = m.subset(~off)
    if len(kept) == 0:
        raise ReconstructionError(
            "no matched stripe point agrees with the projector's geometry; check that the "
            "calibration belongs to this rig"
        )
    return PlaneChecked(kept, pencil, tol, int(off.sum()), len(m))


def gottlieb_shu(ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords) -> Smoothed:
    """Stage ``gottlieb_shu``: smooth the matches along each stripe (Gottlieb–Shu).

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    L, R : ImageRecords
        The left and right image's records.
    pair : PairRecords
        The pair's records so far.

    Returns
    -------
    Smoothed
        The filtered rectified columns and disparities, and the matches kept.
    """
    m, run_id, x_left, disparity, n_out = filter_matches(pair.pencil.matches, ctx.p)
    return Smoothed(m, run_id, x_left, disparity, int(n_out))


def triangulate(ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords) -> Points:
    """Stage ``triangulate``: the 3D points of the smoothed matches (and stripe centres).

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    L, R : ImageRecords
        The left and right image's records.
    pair : PairRecords
        The pair's records so far.

    Returns
    -------
    Points
        Points in the original left camera frame, mm, with their light-plane residuals.
    """
    p, rect, s, chk = ctx.p, ctx.rect, pair.gottlieb_shu, pair.pencil
    m, rid, xl, d = s.matches, s.run_id, s.x_left, s.disparity
    pts = rect.triangulate(xl, m.row, d)
    residual, dropped = None, 0
    if chk.pencil is not None:
        # the filter must not carry a point off its light plane (it smooths along runs)
        residual = chk.pencil.residual_periods(m.edge_id, pts)
        keep = residual <= chk.tolerance
        dropped = int((~keep).sum())
        m, rid, xl, d, pts, residual = (
            m.subset(keep),
            rid[keep],
            xl[keep],
            d[keep],
            pts[keep],
            residual[keep],
        )
    sel = (m.row % p.mesh_row_step) == 0
    grid = (pts[sel], edge_column(m.edge_id[sel]), m.row[sel] // p.mesh_row_step, rid[sel])
    if (
        landmark_spacing_periods(L.labels.landmark, L.labels.runs_strict)
        <= p.landmark_midpoint_max_periods
    ):
        # a vertex half-way across the landmark: on a chord of 1.5 periods the surface's
        # curvature moves it by a few hundredths of a mm; across a wider landmark, by more
        grid = add_landmark_midpoints(*grid)
    centres, n_centres = None, 0
    if p.stripe_centres:
        # a correspondence half-way between neighbouring edges of a row
        c = stripe_centres(
            m.row[sel],
            m.edge_id[sel],
            xl[sel],
            d[sel],
            rid[sel],
            max_second_diff_px=p.centre_max_second_diff_px,
            max_x_second_diff=p.centre_max_x_second_diff,
        )
        centres = (
            rect.triangulate(c.x_left, c.row, c.disparity),
            c.column,
            c.row // p.mesh_row_step,
        )
        n_centres = len(c)
    return Points(m, xl, d, pts, residual, dropped, tuple(grid), centres, n_centres)


def mesh(ctx: RunContext, L: ImageRecords, R: ImageRecords, pair: PairRecords) -> Surface:
    """Stage ``mesh``: the triangle mesh over the points, grid by stripe and row.

    Parameters
    ----------
    ctx : RunContext
        The run's parameters, rectification and warnings.
    L, R : ImageRecords
        The left and right image's records.
    pair : PairRecords
        The pair's records so far.

    Returns
    -------
    Surface
        Vertices, faces and each vertex's confidence.
    """
    p, t = ctx.p, pair.triangulate
    verts, faces = grid_mesh(
        *t.grid,
        jump_factor=p.mesh_jump_factor,
        max_edge_mm=p.mesh_max_edge_mm,
        min_component=p.mesh_min_component,
        centres=t.centres,
    )
    if verts.shape[0] == 0:
        raise ReconstructionError(
            "stripes were matched but no consistent surface could be built from them"
        )
    confidence = np.zeros(0, np.float32)
    if t.residual is not None and len(t.points):
        from scipy.spatial import cKDTree

        # a vertex is as sure as the nearest measured point's distance to its light plane
        _, nearest = cKDTree(t.points).query(verts, k=1, workers=p.workers)
        confidence = np.clip(1.0 - t.residual[nearest] / pair.pencil.tolerance, 0.0, 1.0).astype(
            np.float32
        )
    return Surface(verts, faces, confidence)
