"""Rigid registration of a scan onto a surface (trimmed ICP) and the visit-to-visit change."""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._closest import MeshQuery, check_points
from bctscan.assess._compare import MeshDistance, face_normals, mesh_distance
from bctscan.errors import InputError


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
