"""One breast's region, its chest-wall closure and its volume (mm, ml).

The breast's outline from the landmarks, the chest-wall plane through its rim, the front
height field over that plane with its gaps filled, and the volume change between two visits'
fields. Formulas and the closure are in ``docs/measures.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import check_mesh
from bctscan.assess._compare import Plane, boundary_vertices, fit_plane, volume
from bctscan.assess._holes import boundary_loops
from bctscan.assess._landmark_set import Landmarks
from bctscan.errors import InputError

SIDES = ("left", "right")


FOLD_MARGIN_MM = 5.0
"""How far below the fold a breast's outline reaches, mm."""
HIDDEN_FOLD_MARGIN_MM = 12.0
"""The same below a hidden fold's estimate (an ``imf_*`` landmark off the scanned surface), mm."""


@dataclass(frozen=True)
class BreastRegion:
    """One breast's part of the surface and its chest-wall closing plane.

    ``face_mask`` (F,) bool; ``vertex_mask`` (V,) bool; ``plane`` the chest wall (normal
    anterior). The outline is an ellipse in the coronal plane (body coordinates, mm): centre
    at the nipple's left/right position and height, half-width ``0.9 * nipple-to-midline``
    on both sides, down to 5 mm below the fold (12 mm below a hidden fold's estimate), up to
    ``0.55 *`` the nipple-to-notch height.
    """

    side: str
    face_mask: np.ndarray = field(repr=False)
    vertex_mask: np.ndarray = field(repr=False)
    plane: Plane
    ellipse: tuple[float, float, float, float, float] = (0.0, 0.0, 1.0, 1.0, 1.0)

    def radius(self, body: np.ndarray) -> np.ndarray:
        """The outline's elliptic radius of body-coordinate points (<= 1 inside).

        Parameters
        ----------
        body : (N, 3) float ndarray, mm
            Points in body coordinates (:meth:`Landmarks.body`).

        Returns
        -------
        (N,) float ndarray
            The radius; +inf for points on the other side of the midline.
        """
        x0, y0, half_w, up, down = self.ellipse
        b = np.asarray(body, dtype=np.float64)
        dx = (b[:, 0] - x0) / half_w
        dy = (b[:, 1] - y0) / np.where(b[:, 1] > y0, up, down)
        r = np.sqrt(dx * dx + dy * dy)
        sgn = 1.0 if self.side == "left" else -1.0
        return np.where(sgn * b[:, 0] > 0.0, r, np.inf)


def breast_region(
    vertices: ArrayLike, faces: ArrayLike, lm: Landmarks, side: str, *, plane: Plane | None = None
) -> BreastRegion:
    """The breast region of one side and its chest-wall plane.

    The chest wall is the least-squares plane through the region's rim vertices that lie on
    its outer outline (ellipse radius >= 0.85; holes inside the region are ignored), normal
    turned anterior.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The torso mesh's vertices.
    faces : (F, 3) int
        Its triangles.
    lm : Landmarks
        The torso's landmarks.
    side : {"left", "right"}
        The patient's side.
    plane : Plane, optional
        Use this chest wall instead of fitting one (follow-up: the same plane both visits).

    Returns
    -------
    BreastRegion
        The region's masks, its outline and its chest-wall plane.
    """
    if side not in SIDES:
        raise InputError(f"side must be 'left' or 'right', got {side!r}")
    v, f = check_mesh(vertices, faces, "torso mesh")
    b = lm.body(v)
    nip = lm.body(lm[f"nipple_{side}"][None])[0]
    fold = lm.body(lm[f"imf_{side}"][None])[0]
    notch = lm.body(lm["sternal_notch"][None])[0]
    sgn = 1.0 if side == "left" else -1.0
    half_w = 0.9 * max(abs(nip[0]), 30.0)
    # a fold the scan does not show is estimated in the air between the breast and the chest
    # wall, up to half the unseen band (6-8 mm) above the chest wall the scan does show:
    # reach past it, so that the outline's rim lies on scanned chest wall there too
    hidden = float(np.min(np.linalg.norm(v - lm[f"imf_{side}"], axis=1))) > 1.5
    margin = HIDDEN_FOLD_MARGIN_MM if hidden else FOLD_MARGIN_MM
    down = max(nip[1] - fold[1], 10.0) + margin
    up = max(0.55 * (notch[1] - nip[1]), 40.0)
    dx = (b[:, 0] - nip[0]) / half_w
    dy = (b[:, 1] - nip[1]) / np.where(b[:, 1] > nip[1], up, down)
    r = np.sqrt(dx * dx + dy * dy)
    vin = (r <= 1.0) & (sgn * b[:, 0] > 0.0) & (b[:, 2] > fold[2] - 60.0)
    fm = vin[f].all(axis=1)
    if fm.sum() < 20:
        raise InputError(
            f"the {side} breast region holds {int(fm.sum())} triangles; is that breast in the mesh?"
        )
    if plane is None:
        rim = boundary_vertices(f[fm])
        rim = rim[r[rim] >= 0.85]
        if len(rim) < 10:
            raise InputError(
                f"the {side} breast region has no rim on the chest wall; is the mesh cut inside"
                " the breast?"
            )
        plane = fit_plane(v[rim])
        if plane.normal @ lm.anterior_axis < 0:
            plane = Plane(plane.point, -plane.normal)
    return BreastRegion(
        side, fm, vin, plane, (float(nip[0]), float(nip[1]), float(half_w), float(up), float(down))
    )


def fill_holes(
    vertices: np.ndarray, faces: np.ndarray, plane: Plane
) -> tuple[np.ndarray, np.ndarray]:
    """Close the holes inside a surface region with one fan per hole, keeping the winding.

    Each fan starts from the hole's mean point; the outer outline (the loop enclosing the
    largest area seen along the plane's normal) stays open. A scan from the front leaves holes
    where the skin is too dark (areola) or hidden (under a hanging breast); without filling,
    each would drop ``area x height`` from the volume.

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        The region's mesh vertices.
    faces : (F, 3) int ndarray
        The region's triangles.
    plane : Plane
        The chest wall: the outline is the largest loop seen along its normal.

    Returns
    -------
    vertices : (V + H, 3) float ndarray, mm
        With one new vertex per hole.
    faces : (F + new, 3) int ndarray
        With the fans.
    """
    loops = boundary_loops(faces)
    if len(loops) < 2:
        return vertices, faces
    n = plane.normal
    ax = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    ax /= np.linalg.norm(ax)
    ay = np.cross(n, ax)
    areas = []
    for loop in loops:
        q = vertices[loop]
        x, y = q @ ax, q @ ay
        areas.append(abs(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
    outer = int(np.argmax(areas))
    new_v: list[np.ndarray] = []
    new_f: list[np.ndarray] = []
    nv = len(vertices)
    for i, loop in enumerate(loops):
        if i == outer:
            continue
        c = nv + len(new_v)
        new_v.append(vertices[loop].mean(axis=0))
        lp = np.asarray(loop)
        # the loop follows the faces' boundary edges a -> b; the fill runs b -> a
        new_f.append(np.stack([np.roll(lp, -1), lp, np.full(len(lp), c)], axis=1))
    if not new_v:
        return vertices, faces
    return np.vstack([vertices, new_v]), np.vstack([faces] + new_f)


def _surface_samples(vertices: np.ndarray, faces: np.ndarray, spacing: float) -> np.ndarray:
    """(N, 3) points covering the triangles at most ``spacing`` mm apart.

    The vertices and a barycentric grid on each triangle.
    """
    tri = vertices[faces]
    edge = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    levels = np.clip(np.ceil(edge / spacing).astype(int), 1, 40)
    out = [vertices[np.unique(faces)]]
    for n in np.unique(levels):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        k = (i + j) <= n
        w = np.stack([i[k], j[k], n - i[k] - j[k]], axis=1) / n
        out.append(np.einsum("sk,fkd->fsd", w, tri[levels == n]).reshape(-1, 3))
    return np.vstack(out)


@dataclass(frozen=True)
class HeightField:
    """A breast region seen along its chest-wall plane's normal (:func:`breast_height_field`).

    ``height`` (A, B) mm above the plane per ``cell_mm`` square cell (the filled field);
    ``inside`` (A, B) bool, the cell is in the region's outline; ``covered`` (A, B) bool, the
    surface was measured there (else filled); ``measured`` (A, B) the measured heights (NaN
    where none); ``grid`` = (first cell along the plane's left axis, first cell along its up
    axis, cells, cells); ``volume_ml`` over the outline, ``measured_ml`` over measured cells,
    ``coverage`` their fraction.
    """

    height: np.ndarray = field(repr=False)
    inside: np.ndarray = field(repr=False)
    covered: np.ndarray = field(repr=False)
    cell_mm: float
    volume_ml: float
    measured_ml: float
    coverage: float
    grid: tuple[int, int, int, int] = (0, 0, 0, 0)
    measured: np.ndarray | None = field(repr=False, default=None)


def breast_height_field(
    vertices: ArrayLike,
    faces: ArrayLike,
    region: BreastRegion,
    lm: Landmarks,
    *,
    cell_mm: float = 2.0,
    face_mask: ArrayLike | None = None,
    grid: tuple[int, int, int, int] | None = None,
) -> HeightField:
    """The front height field of one breast over its chest-wall plane, gaps filled.

    The surface is sampled (points at most ``cell_mm / 2`` apart) and each cell of the plane
    takes the highest sample above it: the skin seen from the front (under a hanging breast
    the lower pole, not the fold it hides). Cells of the outline the surface does not reach
    (the breast's side and the fold, which a front view sees at a grazing angle or not at
    all; a dark areola) are filled by linear interpolation between the measured cells and a
    ring just outside the outline that holds the measured height or, where not measured, 0
    (the chest wall).

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The torso mesh's vertices.
    faces : (F, 3) int
        Its triangles.
    region : BreastRegion
        Its outline (:meth:`BreastRegion.radius`) and chest-wall plane.
    lm : Landmarks
        The torso's landmarks (its body axes).
    cell_mm : float
        Grid step on the plane (mm).
    face_mask : (F,) bool, optional
        The faces to use (default the region's).
    grid : tuple of int, optional
        Another field's ``grid`` to use instead of fitting one (follow-up: cell by cell).

    Returns
    -------
    HeightField
        The filled heights (mm), the outline, the measured cells and the volumes (ml).
    """
    from scipy.interpolate import griddata
    from scipy.ndimage import binary_dilation

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    fm = region.face_mask if face_mask is None else np.asarray(face_mask, dtype=bool)
    n = region.plane.normal
    ax = np.cross(lm.up_axis, n)
    ax /= np.linalg.norm(ax)
    if ax @ lm.left_axis < 0:
        ax = -ax
    ay = np.cross(n, ax)
    ay = ay if ay @ lm.up_axis >= 0 else -ay
    p = _surface_samples(v, f[fm], 0.5 * cell_mm) - region.plane.point
    a, b, h = p @ ax, p @ ay, p @ n
    ia, ib = np.floor(a / cell_mm).astype(int), np.floor(b / cell_mm).astype(int)
    a0, b0 = int(ia.min()) - 4, int(ib.min()) - 4
    # the outline may reach past the samples: grid over the ellipse's extent too
    x0, y0, half_w, up, down = region.ellipse
    reach = int(np.ceil(2.0 * max(half_w, up, down) / cell_mm))
    ca, cb = int(np.median(ia)), int(np.median(ib))
    a0, b0 = min(a0, ca - reach), min(b0, cb - reach)
    na, nb = max(int(ia.max()), ca + reach) - a0 + 5, max(int(ib.max()), cb + reach) - b0 + 5
    if grid is not None:  # another field's grid (follow-up: cell by cell)
        a0, b0, na, nb = grid
        ok = (ia >= a0) & (ia < a0 + na) & (ib >= b0) & (ib < b0 + nb)
        ia, ib, h = ia[ok], ib[ok], h[ok]
    top = np.full((na, nb), -np.inf)
    np.maximum.at(top, (ia - a0, ib - b0), h)
    A, B = np.meshgrid(
        (np.arange(na) + a0 + 0.5) * cell_mm, (np.arange(nb) + b0 + 0.5) * cell_mm, indexing="ij"
    )
    centres = region.plane.point + A[..., None] * ax + B[..., None] * ay
    inside = (region.radius(lm.body(centres.reshape(-1, 3))) <= 1.0).reshape(A.shape)
    covered = np.isfinite(top)
    ring = binary_dilation(inside, iterations=2) & ~inside
    known = (inside & covered) | ring
    if not (inside & covered).any():
        raise InputError(f"the {region.side} breast region holds no surface")
    value = np.where(covered, top, 0.0)
    filled = np.where(inside & covered, top, 0.0)
    gap = inside & ~covered
    if gap.any():
        filled[gap] = griddata(
            np.stack([A[known], B[known]], axis=1),
            value[known],
            (A[gap], B[gap]),
            method="linear",
            fill_value=0.0,
        )
    cell = cell_mm * cell_mm / 1000.0
    vol = float(np.maximum(filled[inside], 0.0).sum() * cell)
    measured = float(np.maximum(filled[inside & covered], 0.0).sum() * cell)
    return HeightField(
        filled,
        inside,
        covered & inside,
        cell_mm,
        vol,
        measured,
        float((inside & covered).sum() / max(inside.sum(), 1)),
        (a0, b0, na, nb),
        np.where(covered, top, np.nan),
    )


def change_volume_parts(previous: HeightField, current: HeightField) -> tuple[float, float]:
    """Volume change (ml) between two height fields: in all, and over the skin both measure.

    Cell by cell over the cells both measure, ``current - previous``; the cells of the
    outline one of them misses take the change interpolated (linearly) between those cells
    and 0 on a ring just outside the outline. Filling the *change* rather than each visit's
    heights keeps a dent next to the unmeasured band from being counted again in the band.
    The filled part is an estimate: where a change runs into skin neither scan sees (the
    breast's side, which a front stereo pair sees at too steep an angle), the interpolation
    cannot know how it ends.

    Parameters
    ----------
    previous : HeightField
        The earlier visit's field.
    current : HeightField
        The later visit's field, on ``previous``'s grid.

    Returns
    -------
    total_ml : float
        The volume change over the outline, ml (> 0: the breast grew).
    seen_ml : float
        Its part over the cells both visits measured, ml.
    """
    from scipy.interpolate import griddata
    from scipy.ndimage import binary_dilation

    if previous.grid != current.grid:
        raise InputError("the two height fields are on different grids")
    inside = previous.inside
    # breast_height_field always fills ``measured``
    pm, cm = cast(np.ndarray, previous.measured), cast(np.ndarray, current.measured)
    both = inside & np.isfinite(pm) & np.isfinite(cm)
    if not both.any():
        raise InputError("the two visits share no measured skin in this breast")
    d = np.zeros(inside.shape)
    d[both] = cm[both] - pm[both]
    ring = binary_dilation(inside, iterations=2) & ~inside
    known = both | ring
    gap = inside & ~both
    if gap.any():
        ii, jj = np.nonzero(known)
        gi, gj = np.nonzero(gap)
        d[gap] = griddata(
            np.stack([ii, jj], axis=1), d[known], (gi, gj), method="linear", fill_value=0.0
        )
    cell = previous.cell_mm**2 / 1000.0
    return float(d[inside].sum() * cell), float(d[both].sum() * cell)


def region_volume(
    vertices: ArrayLike, faces: ArrayLike, face_mask: ArrayLike, plane: Plane
) -> float:
    """Volume (ml) between a breast region and the chest-wall plane.

    The region's holes are filled first (:func:`fill_holes`); the volume is
    :func:`bctscan.assess.volume`'s.

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The torso mesh's vertices.
    faces : (F, 3) int
        Its triangles.
    face_mask : (F,) bool
        The region's faces.
    plane : Plane
        The chest wall.

    Returns
    -------
    float
        The volume, ml.
    """
    f = np.asarray(faces)[np.asarray(face_mask, dtype=bool)]
    v2, f2 = fill_holes(np.asarray(vertices, dtype=np.float64), f, plane)
    return volume(v2, f2, plane=plane).ml
