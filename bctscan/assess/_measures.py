"""Cosmetic measures of a torso from its landmarks (mm, ml, %).

Breast volumes (:mod:`bctscan.assess._breast_volume`), left/right asymmetry, landmark
distances and the breast retraction assessment.

Sides are the patient's: for a camera facing her, her left breast is on the image's right
(+x in the camera frame). Formulas and the chest-wall closure are in ``docs/measures.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._asymmetry import asymmetry
from bctscan.assess._breast_volume import SIDES, BreastRegion, breast_height_field, breast_region
from bctscan.assess._closest import check_mesh
from bctscan.assess._landmark_set import Landmarks
from bctscan.errors import InputError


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
            :attr:`Landmarks.unsure`. ``"pbra"`` (BRA and pBRA) when a nipple or the notch
            is unsure.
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
        if {"sternal_notch", "nipple_left", "nipple_right"} & set(unsure):
            out.append("pbra")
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
            f"BRA {self.bra_mm:.1f} mm, pBRA {self.pbra:.1f} % ({self.pbra_reference})"
            + ("*" if "pbra" in est else ""),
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
    tape's; only the cut that runs on from ``a`` counts (skin elsewhere in the plane, the
    far side of a closed mesh or the upper chest behind a steep line, is left out); the
    length is that of the polyline ``a``, those points, ``b``. Where the surface has a hole
    under the tape (a dark areola a scan misses, a fold hidden under the breast), the tape
    spans it straight.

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
    p, along, front = _cut_from(v, tri, h, a, u, ant, length)
    if not len(p):
        return length
    bins = np.floor(along / step_mm).astype(int)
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


def _cut_from(
    v: np.ndarray,
    tri: np.ndarray,
    h: np.ndarray,
    a: np.ndarray,
    u: np.ndarray,
    ant: np.ndarray,
    length: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part of a plane's cut through the triangles ``tri`` that runs from ``a`` towards b.

    The cut is a set of polylines (one segment per crossed triangle, between the points where
    two of its edges cross the plane; ``h`` is each vertex's signed height over the plane).
    The tape's part is what is reached from the cut's point nearest ``a`` on the way to b
    (``a`` may be a hole's centre, off the cut) without going more than 5 mm back behind
    ``a`` along ``u``, up to ``length``: skin elsewhere in the plane (the far side of a closed
    mesh, the upper chest behind a steep line) is not reached. Returns the points (N, 3),
    their position along ``u`` and in front (along ``ant``), mm.
    """
    nv = len(v)
    keys, pts, owner = [], [], []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        hi, hj = h[tri[:, i]], h[tri[:, j]]
        m = (hi < 0) != (hj < 0)
        t = hi[m] / (hi[m] - hj[m])
        pts.append(v[tri[m, i]] + t[:, None] * (v[tri[m, j]] - v[tri[m, i]]))
        lo, hi_ = np.minimum(tri[m, i], tri[m, j]), np.maximum(tri[m, i], tri[m, j])
        keys.append(lo.astype(np.int64) * nv + hi_)
        owner.append(np.flatnonzero(m))
    key, own = np.concatenate(keys), np.concatenate(owner)
    # one node per crossed edge (shared by the two triangles on it), one link per triangle
    uk, first, node = np.unique(key, return_index=True, return_inverse=True)
    node = node.ravel()
    p = np.vstack(pts)[first]
    order = np.argsort(own, kind="stable")
    links = node[order].reshape(-1, 2)  # every crossed triangle has two crossing edges
    along = (p - a) @ u
    ok = along > -5.0
    links = links[ok[links].all(axis=1)]
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(links)), (links[:, 0], links[:, 1])), shape=(len(uk), len(uk)))
    _, comp = connected_components(g, directed=False)
    d = np.linalg.norm(p - a, axis=1)
    d[along < 0] = np.inf  # on from a towards b (a may be a hole's centre, off the cut)
    start = int(np.argmin(d))
    keep = (comp == comp[start]) & (along > 0) & (along < length)
    return p[keep], along[keep], (p[keep] - a) @ ant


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
