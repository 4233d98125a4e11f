"""Stage 8b — stripe-centre correspondences: points half-way between neighbouring edges.

Vertices exist only on stripe edges, one edge spacing (half a projector period) apart on the
surface, and further apart where the surface turns away from the projector (the steep sides
of the breasts, the flanks): there a surface point half-way between two edges can be more than
the coverage radius from any vertex although every edge was found. This stage adds, on every
mesh row, a correspondence half-way (in projector coordinates) between each pair of
neighbouring matched edges of the row: the stripe's (or the black gap's) centre.

The projector's edges are equally spaced on the slide (white and black are half a period
each), and the edge id *is* the slide coordinate in edge spacings (the landmark spans ids -1 to
2, three spacings: ids 0 and 1 do not exist). Along a rectified row the left column and the
disparity are smooth functions of that coordinate, so both are interpolated at the centre by
the Lagrange polynomial through the row's neighbouring matched edges: cubic (the two edges and
one more either side), quadratic or linear where a neighbour is missing. The same slide
coordinate seen in the two images is the same surface point, so the interpolated ``(x_left,
disparity)`` is a correspondence, triangulated like the measured ones.

Across a depth discontinuity (an occluding contour, the fold under the breast) neighbouring
edges of a row belong to different surfaces: no centre is added where the disparity or the
left column is not smooth across the pair (its second differences), or where the pair is not
one edge spacing apart (one was lost).

The centres do not change the mesh's topology: :func:`bctscan.recon._mesh.grid_mesh` builds its
triangles from the edges as before and then splits every triangle at the centre of its
horizontal (same-row) side, so a centre is used only where its two edges are connected.
Centres are keyed by mesh row and the mesh column of their left edge (:func:`edge_column`);
across the landmark (three spacings, columns -1 and 1 with the landmark's midpoint vertex at
column 0) they sit at slide coordinates -0.25 (column -1) and 1.25 (column 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bctscan.recon._mesh import edge_column


@dataclass
class Centres:
    """Interpolated stripe-centre correspondences. All (C,) arrays."""

    row: np.ndarray  # rectified row (int)
    u: np.ndarray  # slide coordinate, edge spacings (edge id units)
    column: np.ndarray  # mesh column of the left neighbour (the centre splits column -> column + 1)
    x_left: np.ndarray  # rectified left column, px
    disparity: np.ndarray  # px
    run: np.ndarray  # int64: distinct per (run of left neighbour, run of right neighbour)

    def __len__(self) -> int:
        return int(self.row.size)


def lagrange_weights(nodes: np.ndarray, valid: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Weights of the Lagrange polynomial through the ``valid`` nodes, evaluated at ``at``.

    Parameters
    ----------
    nodes : (N, K) float — node abscissae (distinct among the valid ones).
    valid : (N, K) bool — which nodes take part (at least one per row).
    at : (N,) float

    Returns
    -------
    (N, K) float64 — zero on invalid nodes; sums to one on each row.

    Examples
    --------
    >>> import numpy as np
    >>> w = lagrange_weights(np.array([[0., 1, 2, 3]]), np.ones((1, 4), bool), np.array([1.5]))
    >>> np.round(w * 16, 6).tolist()
    [[-1.0, 9.0, 9.0, -1.0]]
    """
    nodes = np.asarray(nodes, np.float64)
    at = np.asarray(at, np.float64)[:, None]
    K = nodes.shape[1]
    w = np.where(valid, 1.0, 0.0)
    for j in range(K):
        for k in range(K):
            if j == k:
                continue
            use = valid[:, k] & valid[:, j]
            den = np.where(use, nodes[:, j] - nodes[:, k], 1.0)
            den = np.where(den != 0, den, 1.0)
            fac = np.where(use, (at[:, 0] - nodes[:, k]) / den, 1.0)
            w[:, j] *= fac
    return w


def stripe_centres(
    row: np.ndarray,
    edge_id: np.ndarray,
    x_left: np.ndarray,
    disparity: np.ndarray,
    run: np.ndarray,
    *,
    max_second_diff_px: float = 1.0,
    max_x_second_diff: float = 0.35,
) -> Centres:
    """Correspondences half-way between neighbouring matched edges of every row.

    Parameters
    ----------
    row, edge_id : (P,) int — rectified row and projector edge id of the matched edges.
    x_left, disparity : (P,) float — their (filtered) left column and disparity, px.
    run : (P,) int — their contiguous run along the stripe edge.
    max_second_diff_px : float
        A centre is added only where the disparity's second difference over the edges either
        side of it (per edge spacing) stays below this: not across a depth jump.
    max_x_second_diff : float
        Same for the left column, as a fraction of the pair's spacing (stripe spacing may
        change smoothly but not jump).

    Returns
    -------
    Centres
    """
    row = np.asarray(row, np.int64)
    eid = np.asarray(edge_id, np.int64)
    xl = np.asarray(x_left, np.float64)
    d = np.asarray(disparity, np.float64)
    run = np.asarray(run, np.int64)
    empty = Centres(
        np.zeros(0, np.int64),
        np.zeros(0),
        np.zeros(0, np.int64),
        np.zeros(0),
        np.zeros(0),
        np.zeros(0, np.int64),
    )
    if row.size < 2:
        return empty
    o = np.lexsort((eid, row))
    row, eid, xl, d, run = row[o], eid[o], xl[o], d[o], run[o]
    n = row.size
    a = np.arange(n - 1)
    b = a + 1
    same = row[a] == row[b]
    gap = eid[b] - eid[a]
    landmark = (eid[a] == -1) & (eid[b] == 2)
    pair = same & ((gap == 1) | landmark) & (xl[b] > xl[a])
    a, b, landmark = a[pair], b[pair], landmark[pair]
    if a.size == 0:
        return empty
    # neighbours: the previous / next matched edge of the row, at most 3 spacings away
    ia = a - 1
    ib = b + 1
    pv = ia >= 0
    ia_c = np.clip(ia, 0, n - 1)
    pv &= (row[ia_c] == row[a]) & (eid[a] - eid[ia_c] <= 3) & (xl[ia_c] < xl[a])
    nv = ib < n
    ib_c = np.clip(ib, 0, n - 1)
    nv &= (row[ib_c] == row[b]) & (eid[ib_c] - eid[b] <= 3) & (xl[ib_c] > xl[b])
    idx = np.stack([ia_c, a, b, ib_c], 1)
    valid = np.stack([pv, np.ones_like(pv), np.ones_like(pv), nv], 1)
    U = eid[idx].astype(np.float64)
    X = xl[idx]
    D = d[idx]
    # smoothness across the pair: second differences (divided, per spacing^2) on each side
    ok = np.ones(a.size, bool)
    span = U[:, 2] - U[:, 1]
    slope = (D[:, 2] - D[:, 1]) / span
    xs = (X[:, 2] - X[:, 1]) / span
    for side, v in ((0, pv), (3, nv)):
        du = np.abs(U[:, side] - (U[:, 1] if side == 0 else U[:, 2]))
        s_d = np.where(side == 0, (D[:, 1] - D[:, 0]), (D[:, 3] - D[:, 2])) / np.where(v, du, 1.0)
        s_x = np.where(side == 0, (X[:, 1] - X[:, 0]), (X[:, 3] - X[:, 2])) / np.where(v, du, 1.0)
        bad = v & (
            (np.abs(s_d - slope) > max_second_diff_px)
            | (np.abs(s_x - xs) > max_x_second_diff * np.abs(xs))
        )
        ok &= ~bad
    # a pair with no neighbour at all: nothing vouches for its smoothness
    ok &= pv | nv
    sel = np.nonzero(ok)[0]
    # targets: one centre per regular pair; across the landmark (three spacings, one mesh column
    # pair either side of its midpoint vertex) the quarter points -0.25 and 1.25
    reg = sel[~landmark[sel]]
    lmk = sel[landmark[sel]]
    t_pair = np.concatenate([reg, lmk, lmk])
    t_u = np.concatenate([U[reg, 1] + 0.5, np.full(lmk.size, -0.25), np.full(lmk.size, 1.25)])
    t_col = np.concatenate(
        [edge_column(eid[a[reg]]), np.full(lmk.size, -1), np.zeros(lmk.size, np.int64)]
    )
    w = lagrange_weights(U[t_pair], valid[t_pair], t_u)
    cx = (w * np.where(valid[t_pair], X[t_pair], 0.0)).sum(1)
    cd = (w * np.where(valid[t_pair], D[t_pair], 0.0)).sum(1)
    # the interpolant must stay between the pair (it can overshoot only if not smooth)
    inside = (cx > X[t_pair, 1]) & (cx < X[t_pair, 2])
    ra, rb = run[a[t_pair]], run[b[t_pair]]
    big = int(run.max()) + 1
    crun = -(ra * big + rb) - 1  # negative: distinct from the edges' own runs
    k = inside
    return Centres(
        row=row[a[t_pair]][k],
        u=t_u[k],
        column=t_col[k].astype(np.int64),
        x_left=cx[k],
        disparity=cd[k],
        run=crun[k],
    )
