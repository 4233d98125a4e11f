"""Mesh-to-mesh comparison: normals, distances, planes and closed volumes.

Rigid registration is :mod:`bctscan.assess._register`, left/right asymmetry
:mod:`bctscan.assess._asymmetry`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import MeshQuery, check_mesh, check_points
from bctscan.errors import InputError

# -- helpers --------------------------------------------------------------------------------


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (right-hand rule on the winding) and face areas.

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        Mesh vertices.
    faces : (F, 3) int ndarray
        Mesh triangles.

    Returns
    -------
    normals : (F, 3) float ndarray
        Unit normal of each face (zero for a zero-area face).
    areas : (F,) float ndarray, mm^2
        Area of each face.
    """
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    a = np.linalg.norm(n, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(a[:, None] > 0, n / a[:, None], 0.0)
    return u, 0.5 * a


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        Mesh vertices.
    faces : (F, 3) int ndarray
        Mesh triangles.

    Returns
    -------
    (V, 3) float ndarray
        Unit normal of each vertex (zero where no face with area uses it).
    """
    fn, fa = face_normals(vertices, faces)
    vn = np.zeros_like(vertices)
    w = fn * fa[:, None]
    for k in range(3):
        np.add.at(vn, faces[:, k], w)
    nrm = np.linalg.norm(vn, axis=1)
    return np.where(nrm[:, None] > 0, vn / np.maximum(nrm, 1e-300)[:, None], 0.0)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """One third of the area of the faces around each vertex (mm^2).

    Parameters
    ----------
    vertices : (V, 3) float ndarray, mm
        Mesh vertices.
    faces : (F, 3) int ndarray
        Mesh triangles.

    Returns
    -------
    (V,) float ndarray, mm^2
        The area that belongs to each vertex.
    """
    _, fa = face_normals(vertices, faces)
    va = np.zeros(len(vertices))
    for k in range(3):
        np.add.at(va, faces[:, k], fa / 3.0)
    return va


# -- distances ------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeshDistance:
    """Distances from each vertex of mesh A to surface B (mm).

    ``signed`` > 0 where the vertex lies on the side B's normals point to (B's winding,
    right-hand rule; for a scan seen from the cameras, in front of B). ``unsigned`` is the
    absolute value of ``signed``.
    ``closest`` (N, 3) the closest points on B; ``face`` their faces. Summaries of
    ``unsigned``: ``mean`` (area-weighted over A's faces when A's faces were given),
    ``rms``, ``p95``, ``max``; ``mean_signed`` (same weighting).
    """

    signed: np.ndarray = field(repr=False)
    unsigned: np.ndarray = field(repr=False)
    closest: np.ndarray = field(repr=False)
    face: np.ndarray = field(repr=False)
    mean: float
    mean_signed: float
    rms: float
    p95: float
    max: float

    def as_dict(self) -> dict[str, Any]:
        """The summaries as a JSON-ready dict (no per-vertex arrays).

        Returns
        -------
        dict
            ``mean``, ``mean_signed``, ``rms``, ``p95``, ``max`` (mm) and ``n`` (vertices).
        """
        return {
            "mean": self.mean,
            "mean_signed": self.mean_signed,
            "rms": self.rms,
            "p95": self.p95,
            "max": self.max,
            "n": int(len(self.unsigned)),
        }


def mesh_distance(
    a_vertices: ArrayLike,
    a_faces: ArrayLike | None,
    b_vertices: ArrayLike,
    b_faces: ArrayLike,
    *,
    query: MeshQuery | None = None,
) -> MeshDistance:
    """Signed and unsigned point-to-triangle distances from A's vertices to surface B.

    The sign comes from B's area-weighted vertex normals interpolated at the closest point
    (robust where the closest point is on an edge or a corner).

    Parameters
    ----------
    a_vertices : (N, 3) float, mm
        The vertices measured.
    a_faces : (Fa, 3) int or None
        Only used to weight the mean by vertex area (pass None for a point cloud).
    b_vertices : (M, 3) float, mm
        Surface B's vertices.
    b_faces : (Fb, 3) int
        Surface B's triangles.
    query : MeshQuery, optional
        B prepared for queries, to reuse across calls.

    Returns
    -------
    MeshDistance
        Per-vertex distances, closest points and their summaries.
    """
    a = check_points(a_vertices, "mesh A vertices")
    if len(a) == 0:
        raise InputError("mesh A has no vertices")
    q = query or MeshQuery(b_vertices, b_faces, what="mesh B")
    cp = q.closest(a)
    vn = vertex_normals(q.vertices, q.faces)
    n = np.einsum("nk,nkd->nd", cp.bary, vn[q.faces[cp.face]])
    side = np.einsum("nd,nd->n", a - cp.points, n)
    signed = np.where(side < 0, -cp.distance, cp.distance)
    w = None
    if a_faces is not None:
        _, af = check_mesh(a, a_faces, "mesh A")
        w = vertex_areas(a, af)
        if w.sum() <= 0:
            w = None
    return MeshDistance(
        signed=signed,
        unsigned=cp.distance,
        closest=cp.points,
        face=cp.face,
        mean=float(np.average(cp.distance, weights=w)),
        mean_signed=float(np.average(signed, weights=w)),
        rms=float(np.sqrt(np.mean(cp.distance**2))),
        p95=float(np.percentile(cp.distance, 95)),
        max=float(cp.distance.max()),
    )


# -- ICP ------------------------------------------------------------------------------------


# -- volume ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plane:
    """A plane through ``point`` with unit ``normal`` (mm)."""

    point: np.ndarray
    normal: np.ndarray

    @classmethod
    def make(cls, point: ArrayLike, normal: ArrayLike) -> Plane:
        """A plane from any point and any non-zero normal (normalised here).

        Parameters
        ----------
        point : (3,) array_like, mm
            A point on the plane.
        normal : (3,) array_like
            Its normal, any length but zero.

        Returns
        -------
        Plane
            The plane with a unit normal.
        """
        n = np.asarray(normal, dtype=np.float64).reshape(3)
        nn = np.linalg.norm(n)
        if not nn > 0:
            raise InputError("plane normal must be a non-zero 3-vector")
        return cls(np.asarray(point, dtype=np.float64).reshape(3), n / nn)

    def height(self, pts: np.ndarray) -> np.ndarray:
        """Signed heights of points above the plane (along ``normal``).

        Parameters
        ----------
        pts : (N, 3) float ndarray, mm
            The points.

        Returns
        -------
        (N,) float ndarray, mm
            Their heights.
        """
        return cast(np.ndarray, (pts - self.point) @ self.normal)


def boundary_vertices(faces: np.ndarray) -> np.ndarray:
    """Indices of vertices on the boundary of a triangle set (edges used by one face).

    Parameters
    ----------
    faces : (F, 3) int ndarray
        The triangles.

    Returns
    -------
    (B,) int ndarray
        Sorted indices of the boundary vertices.
    """
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    u, c = np.unique(e, axis=0, return_counts=True)
    return np.unique(u[c == 1])


def fit_plane(points: np.ndarray) -> Plane:
    """Least-squares plane through (N, 3) points (normal = smallest principal axis).

    Parameters
    ----------
    points : (N, 3) float ndarray, mm
        At least 3 points, not collinear.

    Returns
    -------
    Plane
        Through the points' centroid.
    """
    p = check_points(points, "plane points")
    if len(p) < 3:
        raise InputError("need at least 3 points to fit a plane")
    c = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - c, full_matrices=False)
    if s[1] < 1e-9 * max(s[0], 1e-300):
        raise InputError("plane points are collinear")
    return Plane.make(c, vt[2])


def _positive_integral(h: np.ndarray) -> np.ndarray:
    """Mean over a triangle of max(h, 0) for h linear, from its corner values h (F, 3).

    Exact: with one corner positive the positive part is a corner triangle; with two, the
    whole minus the (negated) one-corner case.
    """

    def one_pos(hp: np.ndarray, hn1: np.ndarray, hn2: np.ndarray) -> np.ndarray:
        # corner triangle fraction t1*t2 of the area, mean height hp/3
        t1 = hp / (hp - hn1)
        t2 = hp / (hp - hn2)
        return cast(np.ndarray, t1 * t2 * hp / 3.0)

    out = np.zeros(len(h))
    pos = h > 0
    npos = pos.sum(axis=1)
    all3 = npos == 3
    out[all3] = h[all3].mean(axis=1)
    for count in (1, 2):
        sel = np.flatnonzero(npos == count)
        if not len(sel):
            continue
        hs = h[sel]
        # order so the odd-one-out corner comes first
        odd = np.argmax(pos[sel] if count == 1 else ~pos[sel], axis=1)
        r = np.arange(len(sel))
        h0 = hs[r, odd]
        h1 = hs[r, (odd + 1) % 3]
        h2 = hs[r, (odd + 2) % 3]
        if count == 1:
            out[sel] = one_pos(h0, h1, h2)
        else:
            out[sel] = hs.mean(axis=1) + one_pos(-h0, -h1, -h2)
    return out


@dataclass(frozen=True)
class VolumeResult:
    """Volume between a surface region and a closing plane (mm^3; ``ml`` = cm^3)."""

    mm3: float
    plane: Plane
    n_faces: int

    @property
    def ml(self) -> float:
        """The volume in millilitres (cm^3).

        Returns
        -------
        float
            ``mm3 / 1000``.
        """
        return self.mm3 / 1000.0

    def as_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict.

        Returns
        -------
        dict
            ``mm3``, ``ml``, the plane's point and normal, ``n_faces``.
        """
        return {
            "mm3": self.mm3,
            "ml": self.ml,
            "plane_point": self.plane.point.tolist(),
            "plane_normal": self.plane.normal.tolist(),
            "n_faces": self.n_faces,
        }


def volume(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    face_mask: ArrayLike | None = None,
    plane: Plane | None = None,
) -> VolumeResult:
    """Volume of a breast region closed by a chest-wall plane.

    The volume is the region between the surface and the plane, on the side of the plane the
    surface bulges to: ``|sum_f A_f * mean_f max(h, 0)|``, where ``h`` is the height above the
    plane (linear over each face, clipped exactly at the plane) and ``A_f`` the face's area
    projected on the plane, signed by its winding. This is the divergence theorem for a
    surface closed by the plane: exact for a closed mesh cut by the plane (the cap) and for an
    open region that is a height field over the plane. The winding must be consistent.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    face_mask : (F,) bool, optional
        The breast region (e.g. one breast of the ROI); default all faces.
    plane : Plane, optional
        The chest wall. Default: the least-squares plane through the region's boundary
        vertices (its rim on the chest), oriented towards the region.

    Returns
    -------
    VolumeResult
        The volume and the closing plane.
    """
    v, f = check_mesh(vertices, faces, "mesh")
    if face_mask is not None:
        m = np.asarray(face_mask, dtype=bool)
        if m.shape != (len(f),):
            raise InputError(f"face_mask has shape {m.shape}, expected ({len(f)},)")
        f = f[m]
        if len(f) == 0:
            raise InputError("face_mask selects no faces")
    if plane is None:
        rim = boundary_vertices(f)
        if len(rim) < 3:
            raise InputError("the region is closed (no rim); give the chest-wall plane explicitly")
        plane = fit_plane(v[rim])
        region = v[np.unique(f)]
        if np.mean(plane.height(region)) < 0:
            plane = Plane(plane.point, -plane.normal)
    h = plane.height(v)[f]
    tri = v[f]
    area_s = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) @ plane.normal
    vol = float(abs(np.sum(area_s * _positive_integral(h))))
    return VolumeResult(mm3=vol, plane=plane, n_faces=len(f))
