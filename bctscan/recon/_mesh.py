"""Stage 9 — the mesh: triangles from the stripe-edge x row grid, split at discontinuities.

Vertices sit on a grid (projector edge, row). Neighbouring edges on neighbouring mesh rows
make quads, split along the shorter diagonal. A grid edge is *not* a surface edge — and no
triangle uses it — where the surface is discontinuous: along a stripe, where the filtered run
ends (a disparity jump or a gap); across stripes, where the 3D distance is far above that
column pair's typical one (the paper cut the image by hand at the line under the breast; this
does it automatically). Triangles seen nearly edge-on, slivers and tiny pieces are dropped.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def edge_column(edge_id: np.ndarray) -> np.ndarray:
    """Mesh column of a projector edge id: consecutive physical edges get consecutive columns.

    Ids 0 and 1 belong to the landmark's missing white stripe and do not exist; the landmark
    (1.5 periods, three times the normal edge spacing) keeps one column, 0, for the points
    :func:`add_landmark_midpoints` puts half-way across it.

    Parameters
    ----------
    edge_id : int ndarray
        Projector edge ids (:class:`~bctscan.recon.EdgeSet`).

    Returns
    -------
    int64 ndarray
        The mesh column of each, same shape.
    """
    e = np.asarray(edge_id, np.int64)
    return np.where(e <= -1, e, e - 1)


def add_landmark_midpoints(
    points: np.ndarray, column: np.ndarray, row: np.ndarray, run: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Add a vertex half-way across the landmark on every row where both its edges exist.

    The landmark is three edge spacings wide; without these its middle is further than the
    vertex spacing from any vertex. The new point is the midpoint of the two landmark-edge
    points (the surface's sagitta over 4-5 mm is a few micrometres on a torso).

    Parameters
    ----------
    points : (P, 3) float ndarray
        The surface points, mm.
    column, row, run : (P,) int ndarray
        Each point's mesh column (:func:`edge_column`), rectified row and contiguous run.

    Returns
    -------
    points, column, row, run : ndarray
        The same, extended by the midpoints (column 0, a run of their own per pair of runs).
    """
    lm_l = column == -1
    lm_r = column == 1
    kl = row[lm_l]
    kr = row[lm_r]
    common, il, ir = np.intersect1d(kl, kr, return_indices=True)
    if common.size == 0:
        return points, column, row, run
    pl = np.nonzero(lm_l)[0][il]
    pr = np.nonzero(lm_r)[0][ir]
    mid = 0.5 * (points[pl] + points[pr])
    big = int(run.max()) + 1 if run.size else 1
    mrun = run[pl].astype(np.int64) * big + run[pr] + big * big  # distinct from the stripes' runs
    return (
        np.concatenate([points, mid]),
        np.concatenate([column, np.zeros(common.size, column.dtype)]),
        np.concatenate([row, common]),
        np.concatenate([run.astype(np.int64), mrun]),
    )


def grid_mesh(
    points: np.ndarray,
    column: np.ndarray,
    row: np.ndarray,
    run: np.ndarray,
    *,
    jump_factor: float = 4.0,
    max_edge_mm: float = 15.0,
    max_view_angle_deg: float = 82.0,
    min_component: int = 200,
    centres: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Triangulate a (column, row) grid of 3D points.

    Parameters
    ----------
    points : (P, 3) float64, mm, left camera frame (camera centre at the origin).
    column : (P,) int — mesh column (:func:`edge_column`).
    row : (P,) int — mesh row (consecutive integers are neighbours).
    run : (P,) int — contiguous run along the stripe; vertical neighbours only connect within one.
    jump_factor : float
        A cross-stripe edge longer than this times the median for its column pair is a jump.
    max_edge_mm : float
    max_view_angle_deg : float
        Triangles whose normal is further than this from the line of sight are dropped.
    min_component : int
        Connected pieces with fewer vertices are dropped.
    centres : (points (C, 3), column (C,), row (C,)), optional
        Extra vertices half-way along horizontal grid edges (:mod:`bctscan.recon._centres`):
        the one at ``(column, row)`` splits the edge from ``(column, row)`` to
        ``(column + 1, row)``. Every triangle whose horizontal side has a centre is split in
        two there; a centre on no triangle's side, or further from its side's midpoint than a
        quarter of the side, is not used.

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int32
    """
    P = points.shape[0]
    if P < 3:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    c0, r0 = int(column.min()), int(row.min())
    nc, nr = int(column.max()) - c0 + 1, int(row.max()) - r0 + 1
    grid = np.full((nc + 1, nr + 1), -1, np.int64)
    grid[column - c0, row - r0] = np.arange(P)
    runs = np.asarray(run)

    def length(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        out: np.ndarray = np.linalg.norm(points[a] - points[b], axis=1)
        return out

    # Horizontal edge validity, per column pair median.
    ha = grid[:-1, :]
    hb = grid[1:, :]
    hv = (ha >= 0) & (hb >= 0)
    hok = np.zeros_like(hv)
    ia, ib = ha[hv], hb[hv]
    hl = length(ia, ib)
    cols = np.nonzero(hv)[0]
    med = np.zeros(nc + 1)
    if hl.size:
        order = np.argsort(cols, kind="stable")
        cs, ls = cols[order], hl[order]
        bnd = np.flatnonzero(np.diff(cs)) + 1
        for s, e in zip(np.concatenate([[0], bnd]), np.concatenate([bnd, [cs.size]])):
            med[cs[s]] = np.median(ls[s:e])
    hok[hv] = (hl <= jump_factor * med[cols]) & (hl <= max_edge_mm)
    # Vertical edge validity: same run.
    va = grid[:, :-1]
    vb = grid[:, 1:]
    vv = (va >= 0) & (vb >= 0)
    vok = np.zeros_like(vv)
    vok[vv] = (runs[va[vv]] == runs[vb[vv]]) & (length(va[vv], vb[vv]) <= max_edge_mm)
    # Quads: a=(c,r) b=(c+1,r) c=(c,r+1) d=(c+1,r+1)
    A = grid[:-1, :-1]
    B = grid[1:, :-1]
    C = grid[:-1, 1:]
    D = grid[1:, 1:]
    h_top = hok[:, :-1]
    h_bot = hok[:, 1:]
    v_l = vok[:-1, :]
    v_r = vok[1:, :]
    # diagonals a-d and b-c (must also be short)
    tris = []
    for x, y, z, e1, e2, diag in (
        (A, B, D, h_top, v_r, (A, D)),  # triangle a b d uses a-b, b-d, a-d
        (A, D, C, v_l, h_bot, (A, D)),  # a d c uses a-c, c-d, a-d
        (A, B, C, h_top, v_l, (B, C)),  # a b c uses a-b, a-c, b-c
        (B, D, C, v_r, h_bot, (B, C)),  # b d c uses b-d, c-d, b-c
    ):
        ok = (x >= 0) & (y >= 0) & (z >= 0) & e1 & e2
        tris.append((x, y, z, ok, diag))
    # Pick one diagonal per quad: the shorter one when both triangulations are possible.
    both_ad = tris[0][3] & tris[1][3]
    both_bc = tris[2][3] & tris[3][3]
    dad = np.full(A.shape, np.inf)
    dbc = np.full(A.shape, np.inf)
    m = (A >= 0) & (D >= 0)
    dad[m] = length(A[m], D[m])
    m = (B >= 0) & (C >= 0)
    dbc[m] = length(B[m], C[m])
    use_ad = both_ad & (~both_bc | (dad <= dbc))
    use_bc = both_bc & ~use_ad
    rest = ~(use_ad | use_bc)
    # Where no full quad: at most one triangle (any two would overlap).
    taken = np.zeros(A.shape, bool)
    faces = []
    for k, (x, y, z, ok, _diag) in enumerate(tris):
        single = rest & ok & ~taken
        taken |= single
        s_ = ok & ((use_ad if k < 2 else use_bc) | single)
        faces.append(np.stack([x[s_], y[s_], z[s_]], 1))
    F = np.concatenate(faces, 0) if faces else np.zeros((0, 3), np.int64)
    if F.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    # Diagonal lengths, view angle, slivers.
    p0, p1, p2 = points[F[:, 0]], points[F[:, 1]], points[F[:, 2]]
    e01, e12, e20 = p1 - p0, p2 - p1, p0 - p2
    l01, l12, l20 = (np.linalg.norm(e, axis=1) for e in (e01, e12, e20))
    nrm = np.cross(e01, -e20)
    area2 = np.linalg.norm(nrm, axis=1)
    cen = (p0 + p1 + p2) / 3.0
    cosv = np.abs((nrm * cen).sum(1)) / np.maximum(area2 * np.linalg.norm(cen, axis=1), 1e-12)
    lmax = np.maximum(np.maximum(l01, l12), l20)
    # Smallest altitude relative to the longest side: slivers have almost none.
    alt = area2 / np.maximum(lmax, 1e-12)
    keep = (
        (cosv >= np.cos(np.radians(max_view_angle_deg)))
        & (lmax <= max_edge_mm)
        & (alt > 0.02 * lmax)
    )
    F = F[keep]
    if F.size == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int32)
    if centres is not None and len(centres[0]):
        points, F = _split_at_centres(points, column, row, F, centres, c0, r0, nc, nr)
        P = points.shape[0]
    # Components.
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]], 0)
    g = coo_matrix((np.ones(e.shape[0], np.int8), (e[:, 0], e[:, 1])), shape=(P, P))
    _, lab = connected_components(g, directed=False)
    used = np.zeros(P, bool)
    used[F.ravel()] = True
    size = np.bincount(lab[used], minlength=lab.max() + 1)
    F = F[size[lab[F[:, 0]]] >= min_component]
    used = np.zeros(P, bool)
    used[F.ravel()] = True
    remap = np.full(P, -1, np.int64)
    remap[used] = np.arange(int(used.sum()))
    return points[used], remap[F].astype(np.int32)


def _split_at_centres(
    points: np.ndarray,
    column: np.ndarray,
    row: np.ndarray,
    F: np.ndarray,
    centres: tuple[np.ndarray, np.ndarray, np.ndarray],
    c0: int,
    r0: int,
    nc: int,
    nr: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Split each triangle at the centre of its horizontal side (see :func:`grid_mesh`)."""
    cp, ccol, crow = (np.asarray(a) for a in centres)
    inside = (ccol >= c0) & (ccol < c0 + nc) & (crow >= r0) & (crow < r0 + nr + 1)
    cp, ccol, crow = cp[inside], ccol[inside], crow[inside]
    P = points.shape[0]
    cgrid = np.full((nc + 1, nr + 1), -1, np.int64)
    cgrid[ccol - c0, crow - r0] = P + np.arange(ccol.size)
    allp = np.concatenate([points, cp]) if cp.size else points
    # the horizontal side of each triangle: the two corners on the same row
    R = row[F]
    C = column[F]
    out = [F]
    keep = np.ones(F.shape[0], bool)
    new = []
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        h = (R[:, i] == R[:, j]) & (np.abs(C[:, i] - C[:, j]) == 1)
        if not h.any():
            continue
        lo = np.minimum(C[h, i], C[h, j])
        m = cgrid[lo - c0, R[h, i] - r0]
        ok = m >= 0
        fi, fj, fk = F[h, i], F[h, j], F[h, k]
        # the centre must lie near its side's midpoint (a bad interpolation is not used)
        mm = np.where(ok, m, 0)
        side = np.linalg.norm(allp[fi] - allp[fj], axis=1)
        off = np.linalg.norm(allp[mm] - 0.5 * (allp[fi] + allp[fj]), axis=1)
        ok &= off <= 0.25 * side
        hi = np.nonzero(h)[0][ok]
        keep[hi] = False
        fi, fj, fk, mm = fi[ok], fj[ok], fk[ok], mm[ok]
        # keep the orientation: (i, j, k) -> (i, m, k) and (m, j, k)
        new.append(np.stack([fi, mm, fk], 1))
        new.append(np.stack([mm, fj, fk], 1))
    out = [F[keep]] + new
    return allp, np.concatenate(out, 0)
