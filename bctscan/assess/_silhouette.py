"""A mesh seen by the side camera.

The exact anterior edge of its silhouette per image row, the scan's open boundary edges, the
ROI's height range and the surface-nearness test used to tell a covered row from an
uncovered one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import check_mesh
from bctscan.assess._side_camera import SideCamera
from bctscan.errors import InputError


@dataclass(frozen=True)
class Profile:
    """Anterior silhouette edge per image row.

    ``rows`` (R,) int; ``u`` (R,) float, column of the edge (px, ideal pinhole); ``points``
    (R, 3) the edge's 3D point in the side frame, mm (NaN for an image profile);
    ``on_boundary`` (R,) bool, for a mesh profile: the edge is (within ``boundary_px`` of)
    the crossing of an open boundary edge of the mesh (an edge used by one triangle), i.e.
    the edge of a hole or of the scan, not the surface's silhouette (None for an image).
    """

    rows: np.ndarray
    u: np.ndarray
    points: np.ndarray
    on_boundary: np.ndarray | None = None


def boundary_edge_mask(faces: np.ndarray) -> np.ndarray:
    """Which edges of a triangle set are open boundary edges (used by exactly one triangle).

    Parameters
    ----------
    faces : (F, 3) int ndarray
        The triangles.

    Returns
    -------
    (3F,) bool ndarray
        Over the edges ``faces[:, [0, 1]], [1, 2], [2, 0]`` in that stacked order.
    """
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    key = e[:, 0] * (int(f.max()) + 1) + e[:, 1]
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    return cast(np.ndarray, cnt[inv.reshape(-1)] == 1)


def mesh_profile(
    vertices: ArrayLike,
    faces: ArrayLike,
    camera: SideCamera,
    sign: int,
    *,
    what: str = "mesh",
    boundary_px: float | None = 1.0,
) -> Profile:
    """Exact anterior silhouette edge of a mesh in the side camera, per integer image row.

    On each row the edge is the extreme crossing (in the anterior direction ``sign``) of the
    row line with the projected triangle edges. ``on_boundary`` marks the rows where that
    crossing is, or lies within ``boundary_px`` columns of, a crossing of an open boundary
    edge (the rim of a hole or of the scan, which is no silhouette of the surface);
    ``boundary_px=None`` skips that test (``on_boundary`` is None).

    Parameters
    ----------
    vertices : (V, 3) float, mm
        The mesh's vertices, left camera frame.
    faces : (F, 3) int
        Its triangles.
    camera : SideCamera
        The side camera.
    sign : int
        +1 when the torso's front is at larger columns, else -1.
    what : str
        The mesh's name in error messages.
    boundary_px : float or None
        Tolerance of the open-boundary test, image columns; None skips it.

    Returns
    -------
    Profile
        The edge column and 3D point (side frame, mm) per row.
    """
    v, f = check_mesh(vertices, faces, what)
    uv, xs = camera.project(v)
    front = xs[:, 2] > 1e-6
    f = f[front[f].all(axis=1)]
    if len(f) == 0:
        raise InputError(f"the {what} is not in front of the side camera")
    rows_all, u_all, p_all, b_all = [], [], [], []
    nf = len(f)
    # open edges, in the same stacked order as below, over all faces
    open_edge = boundary_edge_mask(f) if boundary_px is not None else np.zeros(3 * nf, dtype=bool)
    chunk = 1_000_000
    for s in range(0, nf, chunk):
        fc = f[s : s + chunk]
        e = np.concatenate([fc[:, [0, 1]], fc[:, [1, 2]], fc[:, [2, 0]]])
        m = len(fc)
        ob = np.concatenate(
            [
                open_edge[s : s + m],
                open_edge[nf + s : nf + s + m],
                open_edge[2 * nf + s : 2 * nf + s + m],
            ]
        )
        va, vb = uv[e[:, 0], 1], uv[e[:, 1], 1]
        lo = np.ceil(np.minimum(va, vb)).astype(np.int64)
        hi = np.floor(np.maximum(va, vb)).astype(np.int64)
        # half-open at the top end so a row through a shared vertex is counted once per edge
        hi = np.where(hi == np.maximum(va, vb), hi - 1, hi)
        n = hi - lo + 1
        keep = n > 0
        e, lo, n, ob = e[keep], lo[keep], n[keep], ob[keep]
        if len(e) == 0:
            continue
        idx = np.repeat(np.arange(len(e)), n)
        offs = np.arange(len(idx)) - np.repeat(np.cumsum(n) - n, n)
        r = lo[idx] + offs
        a, b = e[idx, 0], e[idx, 1]
        t = (r - uv[a, 1]) / (uv[b, 1] - uv[a, 1])
        u = uv[a, 0] + t * (uv[b, 0] - uv[a, 0])
        # the 3D point: perspective-correct parameter along the edge
        za, zb = xs[a, 2], xs[b, 2]
        t3 = t * za / ((1.0 - t) * zb + t * za)
        p = xs[a] + t3[:, None] * (xs[b] - xs[a])
        rows_all.append(r)
        u_all.append(u)
        p_all.append(p)
        b_all.append(ob[idx])
    if not rows_all:
        raise InputError(f"the {what} covers no side-camera row")
    r = np.concatenate(rows_all)
    u = np.concatenate(u_all)
    p = np.concatenate(p_all)
    isb = np.concatenate(b_all)
    r0 = r.min()
    ri = r - r0
    su = sign * u
    best = np.full(ri.max() + 1, -np.inf)
    np.maximum.at(best, ri, su)
    best_open = np.full(len(best), -np.inf)
    if isb.any():
        np.maximum.at(best_open, ri[isb], su[isb])
    winner = np.full(len(best), -1, dtype=np.int64)
    hit = np.flatnonzero(su == best[ri])
    winner[ri[hit]] = hit
    ok = winner >= 0
    rows = np.flatnonzero(ok) + r0
    w = winner[ok]
    on_boundary = None if boundary_px is None else best[ok] - best_open[ok] <= boundary_px
    return Profile(rows=rows, u=u[w], points=p[w], on_boundary=on_boundary)


def roi_height_range(
    truth_or_vertices: Any,
    camera: SideCamera,
    faces: ArrayLike | None = None,
    face_roi: ArrayLike | None = None,
) -> tuple[float, float] | None:
    """Height range (mm, ``-Y_side``) of a mesh's ROI faces; None when there is no ROI.

    Parameters
    ----------
    truth_or_vertices : GroundTruth-like or (V, 3) float, mm
        An object with ``vertices``, ``faces`` and ``face_roi`` (when ``faces`` is None), or
        the vertices.
    camera : SideCamera
        The side camera.
    faces : (F, 3) int, optional
        The triangles, with vertices given.
    face_roi : (F,) bool, optional
        The ROI faces, with vertices given.

    Returns
    -------
    tuple of float or None
        ``(lowest, highest)`` in mm, or None without ROI faces.
    """
    if faces is None:
        v = np.asarray(truth_or_vertices.vertices, dtype=np.float64)
        faces = np.asarray(truth_or_vertices.faces)
        face_roi = getattr(truth_or_vertices, "face_roi", None)
    else:
        v = np.asarray(truth_or_vertices, dtype=np.float64)
    if face_roi is None:
        return None
    face_roi = np.asarray(face_roi, dtype=bool)
    if not face_roi.any():
        return None
    idx = np.unique(np.asarray(faces)[face_roi])
    hgt = -camera.to_side(v[idx])[:, 1]
    return float(hgt.min()), float(hgt.max())


def _mesh_parts(obj: Any, what: str) -> tuple[Any, Any, Any]:
    if isinstance(obj, (tuple, list)) and len(obj) in (2, 3):
        return obj[0], obj[1], (obj[2] if len(obj) == 3 else None)
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return obj.vertices, obj.faces, getattr(obj, "face_roi", None)
    raise InputError(f"{what} must be (vertices, faces[, face_roi]) or have .vertices and .faces")


def near_surface(
    points: ArrayLike, vertices: ArrayLike, faces: ArrayLike, radius: float
) -> np.ndarray:
    """Whether the mesh's surface (not just a vertex) comes within ``radius`` mm of each point.

    Exact: a vertex within ``radius`` decides at once; for the other points only the faces
    with a corner within ``radius`` + the longest edge can come that close, and those are
    searched exactly (point-to-triangle).

    Parameters
    ----------
    points : (N, 3) array_like, mm
        The points (non-finite ones are never near).
    vertices : (V, 3) float, mm
        The mesh's vertices.
    faces : (F, 3) int
        Its triangles.
    radius : float
        The distance, mm.

    Returns
    -------
    (N,) bool ndarray
        True where the surface is within ``radius``.
    """
    from scipy.spatial import cKDTree

    from bctscan.assess._closest import MeshQuery

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(p), dtype=bool)
    fin = np.isfinite(p).all(axis=1)
    if not fin.any():
        return out
    v, f = check_mesh(vertices, faces, "mesh")
    used = np.zeros(len(v), dtype=bool)  # vertices of no face are no surface
    used[f] = True
    if not used.all():
        v, f = v[used], (np.cumsum(used) - 1)[f]
    tree = cKDTree(v)
    d, _ = tree.query(p[fin], distance_upper_bound=radius)
    near = np.isfinite(d)
    idx_fin = np.flatnonzero(fin)
    out[idx_fin[near]] = True
    rest = idx_fin[~near]
    if len(rest) == 0:
        return out
    tri = v[f]
    longest = float(np.sqrt(((tri - np.roll(tri, 1, axis=1)) ** 2).sum(axis=2).max()))
    hits = tree.query_ball_point(p[rest], radius + longest)
    cand = np.zeros(len(v), dtype=bool)
    for h in hits:
        cand[h] = True
    sub = f[cand[f].any(axis=1)]
    if len(sub) == 0:
        return out
    dist = MeshQuery(v, sub).closest(p[rest], exact=True).distance
    out[rest] = dist <= radius
    return out
