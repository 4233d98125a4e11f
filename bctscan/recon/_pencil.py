"""Stage 7b — the light-plane pencil: a check of the stripe labels that does not use them.

A pinhole projector throws every slide column into a plane through its centre, and because
the stripes are columns, all these light planes contain one line: the *projector axis* (the
line through the projector's centre along its column direction). A point triangulated from a
correctly labelled pair of edges lies on the light plane of its projector edge; a point
triangulated from a miscounted edge (in one image or both) lies somewhere else — on another
stripe's plane, or on no light plane at all when the two images disagree.

The check, independent of how the labels were made:

1. fit a plane to the points of each projector edge (robustly);
2. fit the axis that these planes share, with a robust least-squares over the planes
   (planes that do not pass through it — a phantom region's — are outliers);
3. measure every point's angle about the axis; the angles of one edge's points must agree,
   and the edges' angles must progress smoothly from the landmark outwards. The model of
   that progression is grown from the landmark, slot by slot, accepting an edge only where
   its measured angle continues the curve of the edges already accepted;
4. each point's residual is its angular distance from its edge's modelled plane, in stripe
   periods (scale-free: the same on any rig, distance and slide). A miscounted stripe is a
   whole period (or more) off; points beyond a fraction of a period are dropped.

Lengths are mm; angles radians. Points are (P, 3) arrays in any fixed camera frame with the
image rows along ``y``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np


@dataclass(frozen=True)
class LightPencil:
    """The projector axis and the modelled angle of each projector edge about it.

    Attributes
    ----------
    origin : (3,) float64, mm
        A point on the axis (at the height of the data's centre).
    direction : (3,) float64
        Unit direction of the axis (close to the camera's ``y``).
    e1, e2 : (3,) float64
        Orthonormal basis perpendicular to the axis; ``e1`` points from the axis to the data.
    edge_ids : (K,) int64
        Projector edges with a modelled angle (sorted).
    angle : (B, K) float64, rad
        Modelled angle of each edge's light plane in each height band (NaN: not modelled
        there). Bands let a rolled or distorting projector bend its "planes" slowly.
    period : (B, K) float64, rad
        Angular length of one stripe period at that edge (the spacing of same-kind edges).
    accepted : (B, K) bool
        The edge's own points agreed with the model (False: modelled across a gap only).
    axis_rms_mm : float
        RMS distance of the inlier planes from the axis at the two reference heights.
    band_edges : (B + 1,) float64, mm
        ``y`` limits of the height bands (the first and last are open-ended).
    """

    origin: np.ndarray
    direction: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    edge_ids: np.ndarray
    angle: np.ndarray
    period: np.ndarray
    accepted: np.ndarray
    axis_rms_mm: float
    band_edges: np.ndarray = None  # type: ignore[assignment]

    def angles(self, points: np.ndarray) -> np.ndarray:
        """Angle of each point about the axis.

        Parameters
        ----------
        points : (P, 3) float ndarray
            Points, mm, left camera frame.

        Returns
        -------
        (P,) float64 ndarray
            Angle about the axis, rad.
        """
        d = np.asarray(points, np.float64) - self.origin
        return cast(np.ndarray, np.arctan2(d @ self.e2, d @ self.e1))

    def band_of(self, points: np.ndarray) -> np.ndarray:
        """Height band of each point.

        Parameters
        ----------
        points : (P, 3) float ndarray
            Points, mm, left camera frame.

        Returns
        -------
        (P,) int ndarray
            Index of the band (``band_edges``) each point's height falls in.
        """
        inner = self.band_edges[1:-1]
        return np.searchsorted(inner, np.asarray(points, np.float64)[:, 1])

    def residual_periods(self, edge_id: np.ndarray, points: np.ndarray) -> np.ndarray:
        """How far each point is from its edge's modelled light plane.

        Parameters
        ----------
        edge_id : (P,) int ndarray
            Each point's projector edge.
        points : (P, 3) float ndarray
            The points, mm, left camera frame.

        Returns
        -------
        (P,) float64 ndarray
            ``|angle - modelled angle of its edge|`` in stripe periods; inf where the edge
            (or the point's height band) is not modelled.
        """
        edge_id = np.asarray(edge_id, np.int64)
        out = np.full(edge_id.size, np.inf)
        if self.edge_ids.size == 0:
            return out
        j = np.clip(np.searchsorted(self.edge_ids, edge_id), 0, self.edge_ids.size - 1)
        b = self.band_of(points)
        has = self.edge_ids[j] == edge_id
        a_hat = np.where(has, self.angle[b, j], np.nan)
        per = np.where(has, self.period[b, j], np.nan)
        has &= np.isfinite(a_hat)
        a = self.angles(points[has])
        out[has] = np.abs(a - a_hat[has]) / per[has]
        return out


def fit_edge_planes(
    edge_id: np.ndarray, points: np.ndarray, *, min_points: int = 40, iterations: int = 3
) -> dict[int, tuple[np.ndarray, float, int, float]]:
    """Robust plane of each projector edge's points.

    Parameters
    ----------
    edge_id : (P,) int ndarray
        Each point's projector edge.
    points : (P, 3) float ndarray
        The points, mm.
    min_points : int
        Edges with fewer inliers get no plane.
    iterations : int
        Rounds of refitting to the inliers (3 robust sigmas).

    Returns
    -------
    dict
        ``{edge_id: (normal (3,), offset mm, inliers, rms mm)}`` with ``normal @ x == offset``
        on the plane, for edges with at least ``min_points`` inliers.
    """
    planes: dict[int, tuple[np.ndarray, float, int, float]] = {}
    order = np.argsort(edge_id, kind="stable")
    ids, P = np.asarray(edge_id)[order], np.asarray(points, np.float64)[order]
    u, first = np.unique(ids, return_index=True)
    last = np.r_[first[1:], ids.size]
    for k, a, b in zip(u.tolist(), first.tolist(), last.tolist()):
        X = P[a:b]
        X = X[np.isfinite(X).all(1)]
        if X.shape[0] < min_points:
            continue
        inl = np.ones(X.shape[0], bool)
        n: Any = None
        c: Any = None
        r: Any = None
        for _ in range(iterations):
            c = X[inl].mean(0)
            _, _, vt = np.linalg.svd(X[inl] - c, full_matrices=False)
            n = vt[-1]
            r = (X - c) @ n
            mad = np.median(np.abs(r[inl])) * 1.4826
            new = np.abs(r) < max(3.0 * mad, 1e-3)
            if new.sum() < min_points:
                break
            inl = new
        if inl.sum() >= min_points:
            planes[int(k)] = (n, float(n @ c), int(inl.sum()), float(np.sqrt(np.mean(r[inl] ** 2))))
    return planes


def _axis_points(
    planes: dict[int, tuple[np.ndarray, float, int, float]],
    heights: tuple[float, float],
    *,
    iterations: int = 6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """Two points (at the two ``heights`` in y) of the line the planes share, robustly.

    At a fixed height ``y`` the line's point ``(x, y, z)`` satisfies ``n_x x + n_z z =
    d - n_y y`` for every plane through it: a two-unknown least squares, well conditioned
    because the planes' normals turn about the axis. Planes far from the solution (more
    than 3 robust sigmas) are left out and the fit is repeated.
    """
    ids = np.array(sorted(planes))
    N = np.array([planes[k][0] for k in ids.tolist()])
    d = np.array([planes[k][1] for k in ids.tolist()])
    w = np.sqrt(np.array([planes[k][2] for k in ids.tolist()], np.float64))
    inl = np.ones(ids.size, bool)
    pts: Any = None
    res = np.zeros(ids.size)
    for _ in range(iterations):
        if inl.sum() < 4:
            return None
        pts = []
        res = np.zeros(ids.size)
        for y in heights:
            A = N[:, [0, 2]]
            rhs = d - N[:, 1] * y
            sol, *_ = np.linalg.lstsq(A[inl] * w[inl, None], rhs[inl] * w[inl], rcond=None)
            p = np.array([sol[0], y, sol[1]])
            pts.append(p)
            res = np.maximum(res, np.abs(N @ p - d))
        scale = 1.4826 * np.median(res[inl])
        new = res <= max(3.0 * scale, 1e-6)
        if np.array_equal(new, inl):
            break
        inl = new
    return pts[0], pts[1], ids, inl, float(np.sqrt(np.mean(res[inl] ** 2)))


def _grow_side(
    ids: np.ndarray,
    theta: np.ndarray,
    *,
    max_skip: int,
    tolerance: float,
    seed_edges: int = 4,
    samples: list[Any] | None = None,
) -> tuple[list[int], list[float], list[float], list[bool]]:
    """Model the angle of one kind of edge (every other edge id) on one side of the landmark.

    ``ids`` are the edges of this kind ordered outward from the landmark (consecutive ids
    two apart), ``theta`` their measured median angle (NaN where unmeasured). The seed is
    the ``seed_edges`` nearest the landmark that lie on one straight line (within
    ``tolerance`` periods); then each next edge is predicted from a quadratic through the
    last accepted ones and accepted if its angle lies within ``tolerance`` periods of the
    prediction (or, when ``samples`` gives each edge's point angles, if a third of its
    points do: an edge partly miscounted still has its own plane). Up to ``max_skip``
    consecutive unmeasured or rejected edges are bridged by the prediction; the model stops
    beyond that.

    Returns ``(edge ids, angle, period, accepted)`` for the modelled edges.
    """
    out_id: list[int] = []
    out_a: list[float] = []
    out_p: list[float] = []
    out_ok: list[bool] = []
    meas = np.isfinite(theta)
    if meas.sum() < seed_edges:
        return out_id, out_a, out_p, out_ok
    # Seed: the first measured edges, kept only if they are evenly spaced (one line).
    first = np.flatnonzero(meas)[:seed_edges]
    if first[-1] > seed_edges + max_skip:
        return out_id, out_a, out_p, out_ok
    c = np.polyfit(first.astype(float), theta[first], 1)
    step = abs(c[0])
    if step <= 0 or np.max(np.abs(np.polyval(c, first) - theta[first])) > tolerance * step:
        return out_id, out_a, out_p, out_ok
    acc_i = list(first.tolist())
    acc_a = list(theta[first].tolist())
    for i in range(0, int(first[-1]) + 1):
        a = float(np.polyval(c, i))
        out_id.append(int(ids[i]))
        out_a.append(a if i not in acc_i else float(theta[i]))
        out_p.append(step)
        out_ok.append(i in acc_i)
    skipped = 0
    for i in range(int(first[-1]) + 1, ids.size):
        xi = np.array(acc_i[-6:], float)
        ya = np.array(acc_a[-6:], float)
        deg = 2 if xi.size >= 5 else 1
        cc = np.polyfit(xi, ya, deg)
        pred = float(np.polyval(cc, i))
        step = abs(float(np.polyval(np.polyder(cc), i)))
        if step <= 0:
            break
        ok = False
        a_i = float(theta[i])
        if meas[i] and abs(a_i - pred) <= tolerance * step:
            ok = True
        elif samples is not None and samples[i] is not None and samples[i].size:
            # a mixture (part of the edge miscounted): the edge continues the model if at
            # least a third of its points do; its angle is theirs
            near = samples[i][np.abs(samples[i] - pred) <= tolerance * step]
            if near.size >= max(3, samples[i].size / 3):
                ok, a_i = True, float(np.median(near))
        if ok:
            acc_i.append(i)
            acc_a.append(a_i)
            skipped = 0
        else:
            skipped += 1
            if skipped > max_skip:
                break
        out_id.append(int(ids[i]))
        out_a.append(a_i if ok else pred)
        out_p.append(step)
        out_ok.append(bool(ok))
    # Drop trailing bridged edges: a model is not extrapolated past the last accepted edge.
    while out_ok and not out_ok[-1]:
        out_id.pop(), out_a.pop(), out_p.pop(), out_ok.pop()
    return out_id, out_a, out_p, out_ok


def fit_pencil(
    edge_id: np.ndarray,
    points: np.ndarray,
    *,
    tolerance_periods: float = 0.25,
    max_skip: int = 3,
    min_points: int = 40,
    bands: int = 8,
    min_band_points: int = 8,
) -> LightPencil | None:
    """Fit the light-plane pencil to labelled, triangulated edge points.

    Parameters
    ----------
    edge_id : (P,) int ndarray
        Projector edge of each point (``2 * slot`` rising, ``2 * slot + 1`` falling; slots
        count from the landmark, negative to its left, never 0).
    points : (P, 3) float ndarray, mm
    tolerance_periods : float
        An edge continues the model when its angle is within this many periods of the
        prediction.
    max_skip : int
        Consecutive edges (of one kind) that may be missing or rejected inside the model.
    min_points : int
        Points an edge needs for its own plane.
    bands : int
        Most height bands, each modelled on its own (fewer when there are few points).
    min_band_points : int
        Points an edge needs in a band for its angle there to be measured.

    Returns
    -------
    LightPencil or None
        None when too few edges have planes to define the axis (too little surface).
    """
    edge_id = np.asarray(edge_id, np.int64)
    points = np.asarray(points, np.float64)
    planes = fit_edge_planes(edge_id, points, min_points=min_points)
    if len(planes) < 8:
        return None
    heights = (float(np.percentile(points[:, 1], 10)), float(np.percentile(points[:, 1], 90)))
    if heights[1] - heights[0] < 1e-6:
        return None
    got = _axis_points(planes, heights)
    if got is None:
        return None
    p1, p2, _, inl, rms = got
    direction = p2 - p1
    direction /= np.linalg.norm(direction)
    origin = 0.5 * (p1 + p2)
    centroid = points.mean(0)
    e1 = centroid - origin
    e1 -= (e1 @ direction) * direction
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(direction, e1)
    pencil0 = LightPencil(
        origin,
        direction,
        e1,
        e2,
        np.zeros(0, np.int64),
        np.zeros((1, 0)),
        np.zeros((1, 0)),
        np.zeros((1, 0), bool),
        rms,
        np.array([-np.inf, np.inf]),
    )
    ang = pencil0.angles(points)
    lo, hi = int(edge_id.min()), int(edge_id.max())
    K = np.arange(lo, hi + 1)
    # The model of the whole height first (missing edges only where missing on every row) ...
    A_g, P_g, OK_g = _grow_all(
        edge_id, ang, K, max_skip=max_skip, tolerance=tolerance_periods, min_count=min_band_points
    )
    if not np.isfinite(A_g).any():
        return None
    # ... then a slow correction per height band: a rolled or distorting projector bends its
    # light "planes" a little; the band follows that bend, never the count.
    y = points[:, 1]
    nb = int(np.clip(np.sqrt(points.shape[0] / 4000.0), 1, bands))
    edges_y = np.percentile(y, np.linspace(0, 100, nb + 1))
    edges_y[0], edges_y[-1] = -np.inf, np.inf
    band = np.searchsorted(edges_y[1:-1], y)
    A = np.repeat(A_g[None, :], nb, 0)
    Pd = np.repeat(P_g[None, :], nb, 0)
    OK = np.zeros((nb, K.size), bool)
    model = np.isfinite(A_g)
    for bi in range(nb):
        th = _median_per_edge(edge_id[band == bi], ang[band == bi], K, min_band_points)
        dev = (th - A_g) / P_g
        good = model & np.isfinite(dev) & (np.abs(dev) <= tolerance_periods)
        if good.sum() < 6:
            continue
        kk = K[good].astype(float)
        deg = 2 if good.sum() >= 12 else 1
        c = np.polyfit(kk, dev[good], deg)
        fit = np.polyval(c, K.astype(float))
        A[bi] = A_g + fit * P_g
        OK[bi] = model & np.isfinite(dev) & (np.abs(dev - fit) <= tolerance_periods)
    keep = model
    return LightPencil(
        origin,
        direction,
        e1,
        e2,
        K[keep].astype(np.int64),
        A[:, keep],
        Pd[:, keep],
        OK[:, keep],
        rms,
        edges_y,
    )


def _median_per_edge(
    edge_id: np.ndarray, ang: np.ndarray, K: np.ndarray, min_count: int
) -> np.ndarray:
    """(K,) median angle of each edge's points (NaN with fewer than ``min_count``)."""
    out = np.full(K.size, np.nan)
    if edge_id.size == 0:
        return out
    order = np.argsort(edge_id, kind="stable")
    ids_s, ang_s = edge_id[order], ang[order]
    u, first, cnt = np.unique(ids_s, return_index=True, return_counts=True)
    med = np.array([np.median(ang_s[a : a + n]) for a, n in zip(first.tolist(), cnt.tolist())])
    med[cnt < min_count] = np.nan
    out[u - K[0]] = med
    return out


def _grow_all(
    edge_id: np.ndarray,
    ang: np.ndarray,
    K: np.ndarray,
    *,
    max_skip: int,
    tolerance: float,
    min_count: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The four series (rising/falling edges, either side of the landmark) grown outward."""
    th_all = _median_per_edge(edge_id, ang, K, min_count)
    order = np.argsort(edge_id, kind="stable")
    ids_s, ang_s = edge_id[order], ang[order]
    u, first, cnt = np.unique(ids_s, return_index=True, return_counts=True)
    per_edge: list[np.ndarray | None] = [None] * K.size
    for k, a, n in zip(u.tolist(), first.tolist(), cnt.tolist()):
        if n >= min_count:
            per_edge[k - int(K[0])] = ang_s[a : a + n]
    A = np.full(K.size, np.nan)
    P = np.full(K.size, np.nan)
    OK = np.zeros(K.size, bool)
    lo, hi = int(K[0]), int(K[-1])
    for start, stepdir in ((-1, -1), (-2, -1), (2, 1), (3, 1)):
        end = lo if stepdir < 0 else hi
        if (end - start) * stepdir < 0:
            continue
        ids = np.arange(start, end + stepdir, 2 * stepdir)
        r_id, r_a, r_p, r_ok = _grow_side(
            ids,
            th_all[ids - lo],
            max_skip=max_skip,
            tolerance=tolerance,
            samples=[per_edge[k - lo] for k in ids.tolist()],
        )
        if r_id:
            jj = np.asarray(r_id) - lo
            A[jj], P[jj], OK[jj] = r_a, r_p, r_ok
    return A, P, OK
