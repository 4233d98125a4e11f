"""Cosmetic measures of a torso from its landmarks (mm, ml, %).

Breast volumes, left/right asymmetry, landmark distances and the breast retraction
assessment.

Sides are the patient's: for a camera facing her, her left breast is on the image's right
(+x in the camera frame). Formulas and the chest-wall closure are in ``docs/measures.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import check_mesh
from bctscan.assess._compare import Plane, asymmetry, boundary_vertices, fit_plane, volume
from bctscan.assess._landmarks import Landmarks, boundary_loops
from bctscan.errors import InputError

SIDES = ("left", "right")


@dataclass(frozen=True)
class BreastRegion:
    """One breast's part of the surface and its chest-wall closing plane.

    ``face_mask`` (F,) bool; ``vertex_mask`` (V,) bool; ``plane`` the chest wall (normal
    anterior). The outline is an ellipse in the coronal plane (body coordinates, mm): centre
    at the nipple's left/right position and height, half-width ``0.9 * nipple-to-midline``
    on both sides, down to 5 mm below the fold, up to ``0.55 *`` the nipple-to-notch height.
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
    down = max(nip[1] - fold[1], 10.0) + 5.0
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


def change_volume(previous: HeightField, current: HeightField) -> float:
    """Volume change (ml) from one height field to another on the same grid and outline.

    The total of :func:`change_volume_parts`.

    Parameters
    ----------
    previous : HeightField
        The earlier visit's field.
    current : HeightField
        The later visit's field, on ``previous``'s grid.

    Returns
    -------
    float
        The volume change, ml (> 0: the breast grew).
    """
    return change_volume_parts(previous, current)[0]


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


@dataclass(frozen=True)
class Measures:
    """Everything ``bctscan measure`` reports (mm, ml, %). See :func:`measure_torso`."""

    landmarks: Landmarks
    volume_ml: dict[str, float]
    volume_ratio: float
    volume_measured_ml: dict[str, float]
    coverage: dict[str, float]
    asymmetry_mean_mm: float
    asymmetry_p95_mm: float
    distances_mm: dict[str, dict[str, float]]
    bra_mm: float
    pbra: float
    pbra_reference: str
    regions: dict[str, BreastRegion] = field(repr=False, default_factory=dict)

    @property
    def estimated_distances(self) -> list[str]:
        """The distances (``name.side``) that end on an unsure landmark (an estimate).

        Returns
        -------
        list of str
            E.g. ``["nipple_to_fold.left", "nipple_to_fold_surface.left"]``; see
            :attr:`Landmarks.unsure`.
        """
        unsure = self.landmarks.unsure
        out = []
        for key, per_side in self.distances_mm.items():
            for s in per_side:
                ends = {"sternal_notch"} if key.startswith("sternal_notch") else set()
                ends.add(f"nipple_{s}")
                if "fold" in key:
                    ends.add(f"imf_{s}")
                if ends & set(unsure):
                    out.append(f"{key}.{s}")
        return out

    def as_dict(self) -> dict[str, Any]:
        """The measures as a JSON-ready dict (what ``bctscan measure --json`` writes).

        Returns
        -------
        dict
            The convention, units, landmarks, volumes, asymmetry, distances and pBRA.
        """
        lm = self.landmarks
        return {
            "convention": (
                "sides are the patient's; her left is on the image's right (+x, camera frame)"
            ),
            "units": {"length": "mm", "volume": "ml", "pbra": "%"},
            "landmarks": {k: np.asarray(v, float).round(3).tolist() for k, v in lm.points.items()},
            "landmark_confidence": {k: round(float(c), 3) for k, c in lm.confidence.items()},
            "landmark_source": dict(lm.source),
            "unsure_landmarks": lm.unsure,
            "estimated_distances": self.estimated_distances,
            "midline": {
                "point_mm": lm.midline.point.round(3).tolist(),
                "normal": lm.midline.normal.round(6).tolist(),
            },
            "volume_ml": {k: round(float(x), 2) for k, x in self.volume_ml.items()},
            "volume_ratio": round(float(self.volume_ratio), 4),
            "volume_measured_ml": {
                k: round(float(x), 2) for k, x in self.volume_measured_ml.items()
            },
            "volume_coverage": {k: round(float(x), 3) for k, x in self.coverage.items()},
            "asymmetry_mm": {
                "mean": round(self.asymmetry_mean_mm, 3),
                "p95": round(self.asymmetry_p95_mm, 3),
            },
            "distances_mm": {
                k: {s: round(float(x), 2) for s, x in d.items()}
                for k, d in self.distances_mm.items()
            },
            "bra_mm": round(self.bra_mm, 2),
            "pbra": round(self.pbra, 2),
            "pbra_reference": self.pbra_reference,
        }

    def format(self) -> str:
        """A short human-readable table, one row per measure and side.

        Returns
        -------
        str
            The table (mm, ml, %) and the landmarks.
        """
        d = self.distances_mm
        est = set(self.estimated_distances)
        lines = [
            "measure                          left      right",
            f"{'breast volume (ml)':<28}{self.volume_ml['left']:>10.1f}"
            f" {self.volume_ml['right']:>10.1f}",
        ]
        for key, label in (
            ("sternal_notch_to_nipple", "notch to nipple (mm)"),
            ("sternal_notch_to_nipple_surface", "  along the skin (mm)"),
            ("nipple_to_midline", "nipple to midline (mm)"),
            ("nipple_to_fold", "nipple to fold (mm)"),
            ("nipple_to_fold_surface", "  along the skin (mm)"),
        ):
            if key not in d:
                continue
            mark = {s: "*" if f"{key}.{s}" in est else " " for s in SIDES}
            lines.append(
                f"{label:<28}{d[key]['left']:>10.1f}{mark['left']}{d[key]['right']:>10.1f}"
                f"{mark['right']}"
            )
        lines += [
            f"volume ratio left/right: {self.volume_ratio:.3f}",
            f"asymmetry (mirror distance): mean {self.asymmetry_mean_mm:.2f} mm,"
            f" p95 {self.asymmetry_p95_mm:.2f} mm",
            f"BRA {self.bra_mm:.1f} mm, pBRA {self.pbra:.1f} % ({self.pbra_reference})",
            "landmarks (mm)            x        y        z   confidence",
        ]
        for k, p in self.landmarks.points.items():
            lines.append(
                f"  {k:<18}{p[0]:>9.1f}{p[1]:>9.1f}{p[2]:>9.1f}"
                f"   {self.landmarks.confidence.get(k, 1.0):.2f}"
                f"{'  (manual)' if self.landmarks.source.get(k) == 'manual' else ''}"
                f"{'  (unsure)' if k in self.landmarks.unsure else ''}"
            )
        for k, why in self.landmarks.unsure.items():
            lines.append(f"* {k} is unsure: {why}; place it by hand (--landmarks) to measure it")
        lines.append("sides are the patient's: her left is on the image's right")
        return "\n".join(lines)


def bra(lm: Landmarks, *, treated: str | None = None) -> tuple[float, float, str]:
    """Breast retraction assessment from 3D landmarks.

    With ``X`` the distance of a nipple from the midline plane and ``Y`` its height below the
    sternal notch along the body's up axis (both mm, i.e. the nipple in the coronal plane):

    ``BRA = sqrt((X_L - X_R)^2 + (Y_L - Y_R)^2)``  (mm)

    ``pBRA = 100 * BRA / sqrt(X_ref^2 + Y_ref^2)``  (%)

    where ``ref`` is the untreated side when ``treated`` is given, else the mean of the two
    sides' ``sqrt(X^2 + Y^2)``.

    Parameters
    ----------
    lm : Landmarks
        The torso's landmarks.
    treated : {"left", "right"}, optional
        The treated side; the other one is then the reference.

    Returns
    -------
    bra_mm : float
        BRA, mm.
    pbra_percent : float
        pBRA, %.
    reference : str
        What the pBRA is relative to, in words.
    """
    xy = {}
    notch = lm.body(lm["sternal_notch"][None])[0]
    for s in SIDES:
        n = lm.body(lm[f"nipple_{s}"][None])[0]
        xy[s] = (abs(n[0]), notch[1] - n[1])
    b = float(np.hypot(xy["left"][0] - xy["right"][0], xy["left"][1] - xy["right"][1]))
    if treated is not None:
        if treated not in SIDES:
            raise InputError(f"treated side must be 'left' or 'right', got {treated!r}")
        ref_side = "right" if treated == "left" else "left"
        ref = float(np.hypot(*xy[ref_side]))
        name = f"untreated {ref_side} side"
    else:
        ref = 0.5 * (float(np.hypot(*xy["left"])) + float(np.hypot(*xy["right"])))
        name = "mean of both sides"
    return b, 100.0 * b / ref, name


def surface_distance(
    vertices: ArrayLike,
    faces: ArrayLike,
    a: ArrayLike,
    b: ArrayLike,
    anterior: ArrayLike,
    *,
    step_mm: float = 1.0,
) -> float:
    """Distance (mm) from ``a`` to ``b`` along the skin, as a tape measure laid over it reads.

    The surface is cut by the plane through ``a`` and ``b`` that contains the ``anterior``
    direction (the tape's plane: it lies on the skin facing the observer); between the two
    points, at every ``step_mm`` along ``a -> b``, the most anterior point of the cut is the
    tape's (a point more than 20 mm behind the front within 4 mm along is the far side of a
    closed mesh, left out); the length is that of the polyline ``a``, those points, ``b``.
    Where the surface has a hole under the tape (a dark areola a scan misses), the tape spans
    it straight.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    a, b : (3,) float, mm
        End points (landmarks on or near the surface).
    anterior : (3,) float
        The direction the skin faces (unit or not).
    step_mm : float
        Spacing of the tape's points along ``a -> b`` (mm).

    Returns
    -------
    float
        The length in mm; the straight distance when the cut misses the surface.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return 0.0
    u = d / length
    ant = np.asarray(anterior, dtype=np.float64)
    ant = ant - (ant @ u) * u
    if np.linalg.norm(ant) < 1e-9:
        return length
    ant /= np.linalg.norm(ant)
    n = np.cross(u, ant)
    h = (v - a) @ n
    h = np.where(np.abs(h) < 1e-9, 1e-9, h)  # a vertex on the plane counts as just in front of it
    hf = h[f]
    cross = (hf.min(axis=1) < 0) & (hf.max(axis=1) > 0)
    tri = f[cross]
    if not len(tri):
        return length
    pts = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        hi, hj = h[tri[:, i]], h[tri[:, j]]
        m = (hi < 0) != (hj < 0)
        t = hi[m] / (hi[m] - hj[m])
        pts.append(v[tri[m, i]] + t[:, None] * (v[tri[m, j]] - v[tri[m, i]]))
    p = np.vstack(pts)
    along = (p - a) @ u
    keep = (along > 0) & (along < length)
    p, along = p[keep], along[keep]
    if not len(p):
        return length
    bins = np.floor(along / step_mm).astype(int)
    front = (p - a) @ ant
    order = np.lexsort((-front, bins))
    first = np.ones(len(order), dtype=bool)
    first[1:] = bins[order][1:] != bins[order][:-1]
    tape, tb, tf = p[order][first], bins[order][first], front[order][first]
    # a bin the front skin does not cross (its facets longer than the bin) holds only the far
    # side of a closed mesh: drop points far behind the front of the bins around them
    from scipy.ndimage import maximum_filter1d

    dense = np.full(int(tb.max()) + 1, -np.inf)
    dense[tb] = tf
    env = maximum_filter1d(dense, size=2 * int(np.ceil(4.0 / step_mm)) + 1, mode="nearest")
    tape = tape[tf > env[tb] - 20.0]
    poly = np.vstack([a, tape, b])
    return float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum())


def landmark_distances(
    lm: Landmarks, vertices: ArrayLike | None = None, faces: ArrayLike | None = None
) -> dict[str, dict[str, float]]:
    """Distances (mm) per side.

    Straight lines: ``sternal_notch_to_nipple``, ``nipple_to_midline`` (perpendicular to the
    midline plane), ``nipple_to_fold`` (nipple to the fold's lowest point). With the mesh,
    also along the skin (:func:`surface_distance`, as a tape measure reads them, the way the
    clinical definitions take them): ``sternal_notch_to_nipple_surface`` and
    ``nipple_to_fold_surface`` (over the lower pole).

    Parameters
    ----------
    lm : Landmarks
        The torso's landmarks.
    vertices : (V, 3) float, mm, optional
        The torso mesh's vertices, for the distances along the skin.
    faces : (F, 3) int, optional
        Its triangles (with ``vertices``).

    Returns
    -------
    dict
        Distance name to ``{"left": mm, "right": mm}``.
    """
    out: dict[str, dict[str, float]] = {
        "sternal_notch_to_nipple": {},
        "nipple_to_midline": {},
        "nipple_to_fold": {},
    }
    if vertices is not None:
        out.update({"sternal_notch_to_nipple_surface": {}, "nipple_to_fold_surface": {}})
    for s in SIDES:
        n = lm[f"nipple_{s}"]
        out["sternal_notch_to_nipple"][s] = float(np.linalg.norm(n - lm["sternal_notch"]))
        out["nipple_to_midline"][s] = float(abs(lm.midline.height(n[None])[0]))
        out["nipple_to_fold"][s] = float(np.linalg.norm(n - lm[f"imf_{s}"]))
        if vertices is not None:
            ant = lm.anterior_axis
            mesh_faces = cast(ArrayLike, faces)  # given with the vertices
            out["sternal_notch_to_nipple_surface"][s] = surface_distance(
                vertices, mesh_faces, lm["sternal_notch"], n, ant
            )
            out["nipple_to_fold_surface"][s] = surface_distance(
                vertices, mesh_faces, n, lm[f"imf_{s}"], ant
            )
    return out


def measure_torso(
    vertices: ArrayLike,
    faces: ArrayLike,
    lm: Landmarks,
    *,
    treated: str | None = None,
    asymmetry_max_mm: float = 20.0,
) -> Measures:
    """Volumes, asymmetry, distances and pBRA of a torso mesh with its landmarks.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int, consistent winding
    lm : Landmarks
        From :func:`~bctscan.assess.detect_landmarks` (or a file).
    treated : {"left", "right"}, optional
        The treated side: the pBRA is then relative to the other side.
    asymmetry_max_mm : float
        Mirror-image points further than this from the surface (no counterpart) are left out.

    Returns
    -------
    Measures
        ``volume_ml`` per side: the breast's front height field over its chest-wall plane,
        gaps filled (:func:`breast_region`, :func:`breast_height_field`);
        ``volume_measured_ml`` the part over measured cells, ``coverage`` their fraction;
        ``volume_ratio`` = left / right; ``asymmetry_*``: the surface mirrored in the midline
        plane, registered onto itself by rigid ICP, the distances of the mirrored breast-region
        vertices to the surface (mean and 95th percentile, mm); distances and pBRA as in
        :func:`landmark_distances` and :func:`bra`.
    """
    v, f = check_mesh(vertices, faces, "torso mesh")
    regions = {s: breast_region(v, f, lm, s) for s in SIDES}
    fields = {s: breast_height_field(v, f, regions[s], lm) for s in SIDES}
    vols = {s: fields[s].volume_ml for s in SIDES}
    mask = regions["left"].vertex_mask | regions["right"].vertex_mask
    asy = asymmetry(
        v, f, plane=lm.midline, vertex_mask=mask, refine=True, max_distance=asymmetry_max_mm
    )
    d = asy.distances[np.isfinite(asy.distances)]
    b, pb, ref = bra(lm, treated=treated)
    return Measures(
        landmarks=lm,
        volume_ml=vols,
        volume_measured_ml={s: fields[s].measured_ml for s in SIDES},
        coverage={s: fields[s].coverage for s in SIDES},
        volume_ratio=vols["left"] / vols["right"] if vols["right"] > 0 else float("nan"),
        asymmetry_mean_mm=float(asy.index_mm),
        asymmetry_p95_mm=float(np.percentile(d, 95)),
        distances_mm=landmark_distances(lm, v, f),
        bra_mm=b,
        pbra=pb,
        pbra_reference=ref,
        regions=regions,
    )
