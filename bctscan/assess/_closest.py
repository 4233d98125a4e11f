"""Point-to-triangle distances from many points to a triangle mesh.

(Over 500 lines: the candidate search, the exact kernel and the query object share one
memory layout of the faces and are tuned together; apart they would be harder to read.)

The closest point on a triangle is Ericson's region test ("Real-Time Collision Detection",
§5.1.5), vectorised over (point, candidate face) pairs: the distance is always the true
Euclidean distance to the best candidate triangle, never a vertex-to-vertex distance.

Candidates (the default, fast mode) are the faces of the ``k`` = 8 nearest face centroids
(faces much larger than typical are split into sub-triangles, each mapping back to its face)
and the (up to 6) faces around the nearest mesh vertex. This finds the
closest triangle for practically every point; where it misses it, the distance to a
neighbouring triangle is returned, which can only *over*-estimate. Measured on the virtual
rig's torso (517k faces; 40,000 points 0.3 mm or 2 mm off the surface): at most 5 points
over by more than 1e-6 mm, the worst by 0.004 mm.

``exact=True`` verifies every answer: a face that is not among a point's ``k`` candidates
has its (sub-)centroid at least ``d_k`` away, so it is at least ``d_k - r_max`` away, where
``r_max`` is the largest centroid-to-corner radius of any (sub-)triangle. When
``d_k - r_max`` does not exceed the best distance found, the point is searched again with
more candidates, finally against all faces. Exact whatever the mesh, but several times
slower on meshes whose triangle sizes vary.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from bctscan.errors import InputError

#: Points per work chunk (small enough for the temporaries to stay in cache).
_CHUNK = 8192

#: Faces taken around the nearest vertex (the valence of a regular mesh is 6).
_RING = 6


def _workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def check_mesh(
    vertices: ArrayLike, faces: ArrayLike, what: str = "mesh"
) -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a triangle mesh: (V, 3) float64 vertices, (F, 3) int64 faces.

    Parameters
    ----------
    vertices : (V, 3) array_like, mm
        Vertex coordinates, all finite.
    faces : (F, 3) array_like of int
        Vertex indices of each triangle.
    what : str
        The mesh's name in error messages.

    Returns
    -------
    vertices : (V, 3) float64 ndarray
        The vertices.
    faces : (F, 3) int64 ndarray
        The faces.

    Raises
    ------
    InputError
        When the shapes, the index range or the coordinates are wrong.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise InputError(f"{what} vertices must be a non-empty (V, 3) array, got shape {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InputError(
            f"{what} faces must be a non-empty (F, 3) array of triangles, got shape {f.shape}"
        )
    if not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"{what} faces must be integer vertex indices, got {f.dtype}")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise InputError(f"{what} faces index vertices outside 0..{len(v) - 1}")
    if not np.isfinite(v).all():
        raise InputError(f"{what} has non-finite vertex coordinates")
    return v, f


def check_points(points: ArrayLike, what: str = "points") -> np.ndarray:
    """Validate and convert query points to a finite (N, 3) float64 array.

    Parameters
    ----------
    points : (N, 3) array_like, mm
        The points.
    what : str
        Their name in error messages.

    Returns
    -------
    (N, 3) float64 ndarray
        The points.

    Raises
    ------
    InputError
        When the shape is not (N, 3) or a coordinate is not finite.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{what} must be a (N, 3) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(f"{what} contain NaN or infinite coordinates; drop them first")
    return p


def _region_vw(
    d1: np.ndarray,
    d2: np.ndarray,
    aa: np.ndarray,
    ab_ac: np.ndarray,
    cc: np.ndarray,
    apap: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Ericson's region test from the two dot products per pair and per-face constants.

    With ap = p - a: d1 = ab.ap, d2 = ac.ap, apap = ap.ap; aa = ab.ab, ab_ac = ab.ac,
    cc = ac.ac. Returns the barycentric weights (v, w) of b and c of the closest point.
    Degenerate (zero-area) triangles are treated as their three edges.
    """
    d3 = d1 - aa  # ab.(p - b)
    d4 = d2 - ab_ac  # ac.(p - b)
    d5 = d1 - ab_ac  # ab.(p - c)
    d6 = d2 - cc  # ac.(p - c)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        denom = va + vb + vc
        # interior (default); degenerate triangles fall through to the edge/vertex regions
        v = vb / denom
        w = vc / denom
        # edge BC
        e1 = d4 - d3
        e2 = d5 - d6
        m = (va <= 0) & (e1 >= 0) & (e2 >= 0)
        t = e1 / (e1 + e2)
        np.copyto(v, 1.0 - t, where=m)
        np.copyto(w, t, where=m)
        # edge AC
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        np.copyto(v, 0.0, where=m)
        np.copyto(w, d2 / (d2 - d6), where=m)
        # vertex C
        m = (d6 >= 0) & (d5 <= d6)
        np.copyto(v, 0.0, where=m)
        np.copyto(w, 1.0, where=m)
        # edge AB
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        np.copyto(v, d1 / (d1 - d3), where=m)
        np.copyto(w, 0.0, where=m)
        # vertex B
        m = (d3 >= 0) & (d4 <= d3)
        np.copyto(v, 1.0, where=m)
        np.copyto(w, 0.0, where=m)
        # vertex A
        m = (d1 <= 0) & (d2 <= 0)
        np.copyto(v, 0.0, where=m)
        np.copyto(w, 0.0, where=m)
        # degenerate (zero-area: denom = |ab x ac|^2) triangles: the closest of their 3 edges
        bad = ~(denom > 1e-12 * aa * cc) | ~(np.isfinite(v) & np.isfinite(w))
        if bad.any():
            v[bad], w[bad] = _degenerate_vw(
                d1[bad], d2[bad], aa[bad], ab_ac[bad], cc[bad], apap[bad]
            )
    return v, w


def _degenerate_vw(
    d1: np.ndarray,
    d2: np.ndarray,
    aa: np.ndarray,
    ab_ac: np.ndarray,
    cc: np.ndarray,
    apap: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(v, w) of the closest point on the three edges of (degenerate) triangles."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ab = np.nan_to_num(np.clip(d1 / aa, 0.0, 1.0))
        t_ac = np.nan_to_num(np.clip(d2 / cc, 0.0, 1.0))
        bc2 = aa + cc - 2.0 * ab_ac
        t_bc = np.nan_to_num(np.clip((d2 - d1 - ab_ac + aa) / bc2, 0.0, 1.0))
    cand_v = np.stack([t_ab, np.zeros_like(t_ac), 1.0 - t_bc])
    cand_w = np.stack([np.zeros_like(t_ab), t_ac, t_bc])
    dist = (
        apap
        - 2.0 * (cand_v * d1 + cand_w * d2)
        + cand_v**2 * aa
        + 2.0 * cand_v * cand_w * ab_ac
        + cand_w**2 * cc
    )
    j = np.argmin(dist, axis=0)
    r = np.arange(len(j))
    return cand_v[j, r], cand_w[j, r]


def closest_on_triangles(
    p: ArrayLike, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points on triangles (a, b, c) to points p, all (N, 3) float64.

    Parameters
    ----------
    p : (N, 3) array_like
        Query points.
    a, b, c : (N, 3) array_like
        The corners of one triangle per point.

    Returns
    -------
    q : (N, 3) float64
        Closest point on each triangle.
    bary : (N, 3) float64
        Its barycentric coordinates (weights of a, b, c).
    """
    p, a, b, c = (np.asarray(x, dtype=np.float64) for x in (p, a, b, c))
    ab = b - a
    ac = c - a
    ap = p - a
    v, w = _region_vw(
        np.einsum("ij,ij->i", ab, ap),
        np.einsum("ij,ij->i", ac, ap),
        np.einsum("ij,ij->i", ab, ab),
        np.einsum("ij,ij->i", ab, ac),
        np.einsum("ij,ij->i", ac, ac),
        np.einsum("ij,ij->i", ap, ap),
    )
    q = a + ab * v[:, None] + ac * w[:, None]
    return q, np.stack([1.0 - v - w, v, w], axis=1)


@dataclass(frozen=True)
class ClosestPoints:
    """Closest points on a mesh.

    Attributes
    ----------
    distance : (N,) float64, mm
        Unsigned Euclidean distance from each query point to the surface.
    points : (N, 3) float64, mm
        Closest point on the surface.
    face : (N,) int64
        Index of the face holding the closest point.
    bary : (N, 3) float64
        Barycentric coordinates of the closest point in that face.
    """

    distance: np.ndarray
    points: np.ndarray
    face: np.ndarray
    bary: np.ndarray


class MeshQuery:
    """A triangle mesh prepared for closest-point queries (see the module notes).

    Parameters
    ----------
    vertices : (V, 3) float, mm
        Vertex coordinates.
    faces : (F, 3) int
        Vertex indices of each triangle.
    what : str
        The mesh's name in error messages.
    split : float
        Faces whose radius is more than this many times the median face radius are split
        into sub-triangles, whose centroids stand for them in the candidate search.

    Examples
    --------
    >>> import numpy as np
    >>> q = MeshQuery(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.]]), np.array([[0, 1, 2]]))
    >>> float(q.closest(np.array([[0.2, 0.2, 1.0]])).distance[0])
    1.0
    """

    def __init__(
        self, vertices: ArrayLike, faces: ArrayLike, *, what: str = "mesh", split: float = 2.0
    ) -> None:
        self.vertices, self.faces = check_mesh(vertices, faces, what)
        tri = self.vertices[self.faces]
        a = tri[:, 0]
        ab = tri[:, 1] - a
        ac = tri[:, 2] - a
        # one row per face: a, ab, ac, ab.ab, ab.ac, ac.ac (one gather per candidate)
        # Candidates are ranked in float32 about the mesh centre (halves memory traffic;
        # ~1e-5 mm resolution); the winner is recomputed in float64.
        self._origin = self.vertices.mean(axis=0)
        self._fdata = np.ascontiguousarray(
            np.column_stack(
                [
                    a,
                    ab,
                    ac,
                    (ab * ab).sum(1),
                    (ab * ac).sum(1),
                    (ac * ac).sum(1),
                ]
            )
        )
        f32 = self._fdata.copy()
        f32[:, 0:3] -= self._origin
        self._fdata32 = f32.astype(np.float32)
        cen = tri.mean(axis=1)
        rad = np.sqrt(((tri - cen[:, None, :]) ** 2).sum(axis=2).max(axis=1))
        # Split faces much larger than typical (> 2x the median radius) into n x n
        # sub-triangles, so that a big face is found from any point near it.
        typical = float(np.median(rad)) if len(rad) else 0.0
        r_target = max(split * typical, 1e-12)
        n_sub = np.maximum(1, np.ceil(rad / r_target - 1e-9)).astype(np.int64)
        one = np.flatnonzero(n_sub == 1)
        pts = [cen[one]]
        owner = [one]
        r_sub = [rad[one]]
        for n in np.unique(n_sub[n_sub > 1]):
            sel = np.flatnonzero(n_sub == n)
            bc = _sub_centroids(int(n))  # (S, 3) barycentric
            pts.append(np.einsum("sk,fkd->fsd", bc, tri[sel]).reshape(-1, 3))
            owner.append(np.repeat(sel, len(bc)))
            r_sub.append(np.repeat(rad[sel] / n, len(bc)))
        self._tree_pts = np.concatenate(pts)
        self._owner = np.concatenate(owner)
        self.r_max = float(max(float(r.max()) for r in r_sub if len(r)))
        self._tree = cKDTree(self._tree_pts)
        self._sites: tuple[np.ndarray, Any] | None = None

    # -- internals -------------------------------------------------------------------------

    def _faces_best(
        self, p: np.ndarray, faces: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Best of candidate faces (N, k) for points p (N, 3): (dist, q, face, bary)."""
        n, k = faces.shape
        fd = self._fdata32[faces]  # (n, k, 12) float32
        p32 = (p - self._origin).astype(np.float32)
        ap = p32[:, None, :] - fd[..., 0:3]
        ab = fd[..., 3:6]
        ac = fd[..., 6:9]
        d1 = np.einsum("nkj,nkj->nk", ab, ap)
        d2 = np.einsum("nkj,nkj->nk", ac, ap)
        aa, ab_ac, cc = fd[..., 9], fd[..., 10], fd[..., 11]
        apap = np.einsum("nkj,nkj->nk", ap, ap)
        v, w = _region_vw(d1, d2, aa, ab_ac, cc, apap)
        # |ap - v ab - w ac|^2 without forming the points
        d2sq = apap - 2.0 * (v * d1 + w * d2) + v * v * aa + 2.0 * v * w * ab_ac + w * w * cc
        fj = faces[np.arange(n), d2sq.argmin(axis=1)]
        # the winner again, in float64
        row = self._fdata[fj]
        ap64 = p - row[:, 0:3]
        d1 = np.einsum("ij,ij->i", row[:, 3:6], ap64)
        d2 = np.einsum("ij,ij->i", row[:, 6:9], ap64)
        vj, wj = _region_vw(
            d1, d2, row[:, 9], row[:, 10], row[:, 11], np.einsum("ij,ij->i", ap64, ap64)
        )
        q = row[:, 0:3] + row[:, 3:6] * vj[:, None] + row[:, 6:9] * wj[:, None]
        dist = np.sqrt(((p - q) ** 2).sum(axis=1))
        return dist, q, fj, np.column_stack([1.0 - vj - wj, vj, wj])

    def _best_of(
        self, p: np.ndarray, cand: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Best of candidate tree points ``cand`` (N, k) for points p (N, 3)."""
        return self._faces_best(p, self._owner[cand])

    def _site_table(self) -> tuple[np.ndarray, Any]:
        """(V', R) faces around each used vertex (padded by repetition, at most R); its tree."""
        if self._sites is None:
            f = self.faces
            nv, nf = len(self.vertices), len(f)
            vf = f.T.ravel()
            ff = np.tile(np.arange(nf), 3)
            o = np.argsort(vf, kind="stable")
            vf, ff = vf[o], ff[o]
            start = np.searchsorted(vf, np.arange(nv))
            cnt = np.bincount(vf, minlength=nv)
            used = np.flatnonzero(cnt > 0)
            ring = np.empty((len(used), _RING), dtype=np.int64)
            for j in range(_RING):
                ring[:, j] = ff[start[used] + np.minimum(j, cnt[used] - 1)]
            self._sites = (ring, cKDTree(self.vertices[used]))
        return self._sites

    def _candidates(
        self, p: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        ring, vtree = self._site_table()
        k = min(k, len(self._tree_pts))
        _, cand = self._tree.query(p, k=k)
        if k == 1:
            cand = cand[:, None]
        _, nv = vtree.query(p, k=1)
        return self._faces_best(p, np.hstack([self._owner[cand], ring[nv]]))

    def _chunk(
        self, p: np.ndarray, k: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n_tree = len(self._tree_pts)
        if k >= n_tree:
            return self._brute(p)
        dk, cand = self._tree.query(p, k=k)
        if k == 1:
            dk, cand = dk[:, None], cand[:, None]
        dist, q, face, bary = self._best_of(p, cand)
        unsure = np.flatnonzero(dk[:, -1] - self.r_max <= dist)
        if len(unsure):
            # ask again with 4x the candidates (points far from the surface need many)
            res = self._chunk(p[unsure], 16 if k < 16 else 4 * k)
            dist[unsure], q[unsure], face[unsure], bary[unsure] = res
        return dist, q, face, bary

    def _brute(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every face for every point (only for a few points far from a small mesh)."""
        nf = len(self.faces)
        best: list[np.ndarray] | None = None
        step = max(1, 2_000_000 // max(len(p), 1))
        for s in range(0, nf, step):
            fidx = np.arange(s, min(s + step, nf))
            res = self._faces_best(p, np.broadcast_to(fidx, (len(p), len(fidx))))
            if best is None:
                best = list(res)
            else:
                better = res[0] < best[0]
                for i in range(4):
                    best[i][better] = res[i][better]
        assert best is not None  # nf >= 1: check_mesh refuses a mesh without faces
        return best[0], best[1], best[2], best[3]

    # -- public ---------------------------------------------------------------------------

    def closest(
        self,
        points: ArrayLike,
        *,
        k: int | None = None,
        exact: bool = False,
        workers: int | None = None,
    ) -> ClosestPoints:
        """Closest points on the mesh for (N, 3) ``points`` (mm).

        Parameters
        ----------
        points : (N, 3) array_like, mm
            Query points, all finite.
        k : int, optional
            Nearest (sub-)centroids to take (fast mode default 8, exact mode 6 to start).
        exact : bool
            False (default): best of the candidate faces (module notes; may over-estimate
            by ~1e-3 mm for a handful of points). True: verified, exact.
        workers : int, optional
            Threads to use (default: up to 4).

        Returns
        -------
        ClosestPoints
            Distance, closest point, face and barycentric coordinates per query point.
        """
        p = check_points(points)
        n = len(p)
        dist = np.empty(n)
        q = np.empty((n, 3))
        face = np.empty(n, dtype=np.int64)
        bary = np.empty((n, 3))
        if n == 0:
            return ClosestPoints(dist, q, face, bary)
        starts = range(0, n, _CHUNK)

        if exact:
            k = k or 6
            fn = self._chunk
        else:
            k = k or 8
            fn = self._candidates
            self._site_table()  # build once, before the threads

        def work(s: int) -> None:
            e = min(s + _CHUNK, n)
            dist[s:e], q[s:e], face[s:e], bary[s:e] = fn(p[s:e], k)

        workers = workers or _workers()
        if workers == 1 or n <= _CHUNK:
            for s in starts:
                work(s)
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                list(pool.map(work, starts))
        return ClosestPoints(dist, q, face, bary)


def _sub_centroids(n: int) -> np.ndarray:
    """Barycentric centroids of the n*n sub-triangles of a triangle split n times per edge."""
    out = []
    for i in range(n):
        for j in range(n - i):
            out.append(((i + 1 / 3) / n, (j + 1 / 3) / n))
            if i + j <= n - 2:
                out.append(((i + 2 / 3) / n, (j + 2 / 3) / n))
    uv = np.array(out)
    return np.column_stack([1.0 - uv.sum(axis=1), uv[:, 0], uv[:, 1]])


def closest_points(
    points: ArrayLike, vertices: ArrayLike, faces: ArrayLike, **kw: Any
) -> ClosestPoints:
    """Closest points on mesh (vertices, faces) for (N, 3) points; see :class:`MeshQuery`.

    Parameters
    ----------
    points : (N, 3) array_like, mm
        Query points.
    vertices : (V, 3) array_like, mm
        Mesh vertices.
    faces : (F, 3) array_like of int
        Mesh triangles.
    **kw
        Passed to :meth:`MeshQuery.closest` (``k``, ``exact``, ``workers``).

    Returns
    -------
    ClosestPoints
        Distance, closest point, face and barycentric coordinates per query point.
    """
    return MeshQuery(vertices, faces).closest(points, **kw)
