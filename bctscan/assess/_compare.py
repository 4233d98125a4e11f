"""Mesh-to-mesh comparison: distances, rigid ICP, breast volume, left/right asymmetry."""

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


@dataclass(frozen=True)
class IcpResult:
    """Rigid transform taking the moving points onto the fixed surface: ``x' = R x + t``.

    ``rms`` (mm) over the pairs used in the last iteration; ``inlier_fraction`` their share.
    """

    R: np.ndarray
    t: np.ndarray
    rms: float
    n_iter: int
    converged: bool
    inlier_fraction: float

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous transform.

        Returns
        -------
        (4, 4) float ndarray
            ``R`` and ``t`` as one matrix.
        """
        m = np.eye(4)
        m[:3, :3] = self.R
        m[:3, 3] = self.t
        return m

    def apply(self, points: ArrayLike) -> np.ndarray:
        """Transform points: ``R x + t``.

        Parameters
        ----------
        points : (N, 3) array_like, mm
            The points to move.

        Returns
        -------
        (N, 3) float64 ndarray, mm
            The moved points.
        """
        return cast(np.ndarray, np.asarray(points, dtype=np.float64) @ self.R.T + self.t)


def _rodrigues(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-15:
        return np.eye(3)
    k = w / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return cast(np.ndarray, np.eye(3) + np.sin(th) * kx + (1 - np.cos(th)) * kx @ kx)


def _kabsch(p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cp, cq = p.mean(axis=0), q.mean(axis=0)
    h = (p - cp).T @ (q - cq)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cq - r @ cp


def align_icp(
    moving: ArrayLike,
    fixed_vertices: ArrayLike,
    fixed_faces: ArrayLike | None = None,
    *,
    init: np.ndarray | None = None,
    max_iter: int = 50,
    tol_mm: float = 1e-3,
    reject_mm: float | None = None,
    trim: float = 0.9,
    max_points: int = 20_000,
    query: MeshQuery | None = None,
) -> IcpResult:
    """Rigid ICP of ``moving`` points onto a fixed surface (a previous visit, a moved patient).

    Point-to-plane (linearised, re-linearised every iteration) against the exact closest point
    on the fixed triangles when ``fixed_faces`` is given; point-to-point against the nearest
    fixed vertex otherwise.

    Parameters
    ----------
    moving : (N, 3) float, mm
    fixed_vertices, fixed_faces : the fixed mesh (faces optional)
    init : (4, 4) initial transform, optional
    max_iter : int
    tol_mm : float
        Stop when the update moves no point by more than this (mm, bounded over the moving
        points' extent).
    reject_mm : float, optional
        Ignore pairs further apart than this (mm) -- e.g. parts seen in only one scan.
    trim : float
        Use only the closest ``trim`` share of pairs each iteration (robust to partial overlap).
    max_points : int
        Fit on at most this many moving points (every k-th, deterministic).
    query : MeshQuery, optional
        The fixed mesh prepared for queries, to reuse across calls.

    Returns
    -------
    IcpResult
        The transform, its fit and whether it converged.
    """
    mv = check_points(moving, "moving points")
    if len(mv) < 6:
        raise InputError(f"ICP needs at least 6 moving points, got {len(mv)}")
    step = max(1, int(np.ceil(len(mv) / max_points)))
    src = mv[::step]
    if fixed_faces is not None:
        q = query or MeshQuery(fixed_vertices, fixed_faces, what="fixed mesh")
        fn, _ = face_normals(q.vertices, q.faces)
        tree = None
    else:
        from scipy.spatial import cKDTree

        fv = check_points(fixed_vertices, "fixed points")
        tree = cKDTree(fv)
    R = np.eye(3)
    t = np.zeros(3)
    if init is not None:
        init = np.asarray(init, dtype=np.float64)
        R, t = init[:3, :3].copy(), init[:3, 3].copy()
    extent = float(np.linalg.norm(src.max(axis=0) - src.min(axis=0))) or 1.0
    converged = False
    rms = float("nan")
    it = 0
    while it < max_iter:
        it += 1
        p = src @ R.T + t
        if tree is None:
            cp = q.closest(p)
            d, target, nrm = cp.distance, cp.points, fn[cp.face]
        else:
            d, idx = tree.query(p, workers=-1)
            target, nrm = fv[idx], None
        keep = np.ones(len(d), dtype=bool)
        if reject_mm is not None:
            keep &= d <= reject_mm
        if trim < 1.0 and keep.sum() > 10:
            keep &= d <= np.quantile(d[keep], trim)
        if keep.sum() < 6:
            raise InputError(
                "ICP found too few overlapping points; are the two scans roughly aligned?"
            )
        rms = float(np.sqrt(np.mean(d[keep] ** 2)))
        pk, tk = p[keep], target[keep]
        if nrm is not None:
            # linearised about the points' centroid (well conditioned far from the origin)
            nk = nrm[keep]
            c = pk.mean(axis=0)
            a = np.hstack([np.cross(pk - c, nk), nk])
            b = np.einsum("nd,nd->n", tk - pk, nk)
            x, *_ = np.linalg.lstsq(a, b, rcond=None)
            dR = _rodrigues(x[:3])
            dt = c + x[3:] - dR @ c
        else:
            dR, dt = _kabsch(pk, tk)
        R = dR @ R
        t = dR @ t + dt
        move = np.linalg.norm(dR - np.eye(3), 2) * extent + np.linalg.norm(dt)
        if move < tol_mm:
            converged = True
            break
    # final rms with the final transform
    p = src @ R.T + t
    d = q.closest(p).distance if tree is None else tree.query(p, workers=-1)[0]
    keep = np.ones(len(d), dtype=bool)
    if reject_mm is not None:
        keep &= d <= reject_mm
    if trim < 1.0 and keep.sum() > 10:
        keep &= d <= np.quantile(d[keep], trim)
    rms = float(np.sqrt(np.mean(d[keep] ** 2))) if keep.any() else rms
    return IcpResult(
        R=R, t=t, rms=rms, n_iter=it, converged=converged, inlier_fraction=float(keep.mean())
    )


def surface_change(
    current_vertices: ArrayLike,
    current_faces: ArrayLike | None,
    previous_vertices: ArrayLike,
    previous_faces: ArrayLike,
    *,
    align: bool = True,
    reject_mm: float = 20.0,
) -> tuple[MeshDistance, IcpResult | None]:
    """Visit-to-visit change of the surface, signed (> 0: moved outwards, towards the cameras).

    Align the current scan onto the previous one (rigid ICP, the patient moves between
    visits), then take signed distances of the current vertices to the previous surface.

    Parameters
    ----------
    current_vertices : (N, 3) float, mm
        The current scan's vertices.
    current_faces : (Fc, 3) int or None
        The current scan's triangles (weights the mean by vertex area).
    previous_vertices : (M, 3) float, mm
        The previous scan's vertices.
    previous_faces : (Fp, 3) int
        The previous scan's triangles.
    align : bool
        Align by rigid ICP first.
    reject_mm : float
        ICP ignores pairs further apart than this (mm).

    Returns
    -------
    distance : MeshDistance
        Distances of the (aligned) current vertices to the previous surface.
    icp : IcpResult or None
        The alignment (None when ``align`` is False).
    """
    q = MeshQuery(previous_vertices, previous_faces, what="previous scan")
    cur = check_points(current_vertices, "current scan vertices")
    icp = None
    if align:
        icp = align_icp(cur, q.vertices, q.faces, reject_mm=reject_mm, query=q)
        cur = icp.apply(cur)
    return mesh_distance(cur, current_faces, q.vertices, q.faces, query=q), icp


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


# -- asymmetry ------------------------------------------------------------------------------


@dataclass(frozen=True)
class AsymmetryResult:
    """Left/right asymmetry: mean distance (mm) between the surface and its mirror image.

    ``distances`` (V,) per vertex of the mirrored surface to the original (NaN for vertices
    not used: outside ``vertex_mask`` or with no counterpart within ``max_distance``).
    """

    index_mm: float
    rms_mm: float
    plane: Plane
    n_used: int
    distances: np.ndarray = field(repr=False)
    icp: IcpResult | None = field(repr=False, default=None)

    def as_dict(self) -> dict[str, Any]:
        """The result as a JSON-ready dict (no per-vertex distances).

        Returns
        -------
        dict
            ``index_mm``, ``rms_mm``, ``n_used`` and the plane's point and normal.
        """
        return {
            "index_mm": self.index_mm,
            "rms_mm": self.rms_mm,
            "n_used": self.n_used,
            "plane_point": self.plane.point.tolist(),
            "plane_normal": self.plane.normal.tolist(),
        }


def mirror(points: np.ndarray, plane: Plane) -> np.ndarray:
    """Reflect (N, 3) points in a plane.

    Parameters
    ----------
    points : (N, 3) float ndarray, mm
        The points.
    plane : Plane
        The mirror.

    Returns
    -------
    (N, 3) float ndarray, mm
        The mirror images.
    """
    return cast(np.ndarray, points - 2.0 * plane.height(points)[:, None] * plane.normal)


def asymmetry(
    vertices: ArrayLike,
    faces: ArrayLike,
    *,
    plane: Plane | None = None,
    vertex_mask: ArrayLike | None = None,
    refine: bool = True,
    max_distance: float = 20.0,
) -> AsymmetryResult:
    """Simple left/right asymmetry index.

    Mirror the surface about the sagittal plane (default: through the median vertex, normal
    along the left camera's x axis -- left/right in the image), optionally refine the mirror
    by rigid ICP of the mirror image onto the surface (absorbs a patient not centred or turned),
    then take the mean point-to-triangle distance of the mirrored vertices to the surface.
    0 for a perfectly symmetric torso.

    Parameters
    ----------
    vertices, faces : the torso mesh (mm)
    plane : Plane, optional
        The sagittal plane.
    vertex_mask : (V,) bool, optional
        Vertices whose mirror images count (e.g. the breast ROI); default all.
    refine : bool
        Refine the mirror with ICP.
    max_distance : float
        Mirrored vertices further than this from the surface (no counterpart) are ignored, mm.

    Returns
    -------
    AsymmetryResult
        The index (mm), the plane and the per-vertex distances.
    """
    v, f = check_mesh(vertices, faces, "mesh")
    if plane is None:
        plane = Plane.make(np.median(v, axis=0), [1.0, 0.0, 0.0])
    mv = mirror(v, plane)
    q = MeshQuery(v, f, what="mesh")
    icp = None
    if refine:
        icp = align_icp(mv, v, f, reject_mm=max_distance, query=q)
        mv = icp.apply(mv)
    d = q.closest(mv).distance
    use = d <= max_distance
    if vertex_mask is not None:
        m = np.asarray(vertex_mask, dtype=bool)
        if m.shape != (len(v),):
            raise InputError(f"vertex_mask has shape {m.shape}, expected ({len(v)},)")
        use &= m
    if not use.any():
        raise InputError("no vertex has a mirror counterpart; is the sagittal plane right?")
    dist = np.where(use, d, np.nan)
    return AsymmetryResult(
        index_mm=float(d[use].mean()),
        rms_mm=float(np.sqrt(np.mean(d[use] ** 2))),
        plane=plane,
        n_used=int(use.sum()),
        distances=dist,
        icp=icp,
    )
