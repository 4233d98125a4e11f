"""Stage 6a — sub-pixel stripe edges.

An edge is where the bias-corrected signal crosses one half, i.e. half-way between the local
black and white levels: for any symmetric blur (projector defocus, lens, sensor) that is where
the projector's black/white edge lies, seen from either camera, so both views locate the same
surface curve. The crossing is found next to each run boundary of the stripe mask and refined
with the cubic through the four nearest samples (a few vectorised Newton steps; linear
interpolation where the cubic is not monotonic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bctscan.recon._labels import NO_SLOT
from bctscan.recon._runs import Runs


@dataclass
class EdgeSet:
    """Labelled sub-pixel edges of one rectified image.

    Attributes
    ----------
    row : (E,) int32 ndarray
        Rectified row.
    edge_id : (E,) int32 ndarray
        Projector edge: ``2 * slot`` for a stripe's left (rising) edge, ``2 * slot + 1`` for
        its right (falling) edge; the landmark's edges are -1 and 2.
    x : (E,) float64 ndarray
        Rectified column, px (pixel centres at integers).
    """

    row: np.ndarray
    edge_id: np.ndarray
    x: np.ndarray

    def __len__(self) -> int:
        return int(self.row.size)


def subpixel_crossings(
    signal: np.ndarray,
    rows: np.ndarray,
    guess: np.ndarray,
    rising: bool,
    *,
    level: float = 0.5,
    search: int = 3,
) -> np.ndarray:
    """Sub-pixel columns where ``signal`` crosses ``level`` on given rows.

    Parameters
    ----------
    signal : (M, N) float ndarray
    rows : (E,) int ndarray
    guess : (E,) float ndarray
        Approximate crossing column (between pixel ``floor(guess)`` and the next).
    rising : bool
        Look for low-to-high (True) or high-to-low crossings, left to right.
    level : float
    search : int
        Half-width of the search window, px.

    Returns
    -------
    (E,) float64 ndarray
        Crossing column (pixel centres at integers); NaN if none in the window.

    Examples
    --------
    >>> import numpy as np
    >>> s = (0.5 + 0.5 * np.tanh((np.arange(20.0) - 7.3) / 2))[None, :]
    >>> round(float(subpixel_crossings(s, np.array([0]), np.array([7.0]), True)[0]), 3)
    7.3
    """
    m, n = signal.shape
    rows = np.asarray(rows, np.int64)
    g0 = np.floor(np.asarray(guess, np.float64)).astype(np.int64)
    offs = np.arange(-search, search + 1)
    cols = np.clip(g0[:, None] + offs[None, :], 0, n - 1)
    v = signal[rows[:, None], cols].astype(np.float64) - level
    if not rising:
        v = -v
    # Intervals [k, k+1] with v[k] < 0 <= v[k+1]
    cross = (v[:, :-1] < 0) & (v[:, 1:] >= 0)
    dist = np.abs(offs[:-1] + 0.5 - (np.asarray(guess) - g0)[:, None])
    dist = np.where(cross, dist, np.inf)
    k = np.argmin(dist, axis=1)
    found = np.isfinite(dist[np.arange(k.size), k])
    base = g0 + offs[k]  # crossing between base and base + 1
    idx = np.clip(base[:, None] + np.arange(-1, 3)[None, :], 0, n - 1)
    f = signal[rows[:, None], idx].astype(np.float64) - level
    if not rising:
        f = -f
    fm1, f0, f1, f2 = f[:, 0], f[:, 1], f[:, 2], f[:, 3]
    lin = f0 / np.where(f0 != f1, f0 - f1, 1.0)
    # Lagrange cubic through u = -1, 0, 1, 2.
    a0 = f0
    a1 = -fm1 / 3 - f0 / 2 + f1 - f2 / 6
    a2 = fm1 / 2 - f0 + f1 / 2
    a3 = -fm1 / 6 + f0 / 2 - f1 / 2 + f2 / 6
    u = lin.copy()
    for _ in range(4):
        p = a0 + u * (a1 + u * (a2 + u * a3))
        dp = a1 + u * (2 * a2 + 3 * u * a3)
        u = u - p / np.where(dp > 1e-9, dp, np.inf)
    # Use the cubic only where it is increasing on the interval and the root stayed inside.
    dp0, dp1 = a1, a1 + 2 * a2 + 3 * a3
    good = (u >= 0) & (u <= 1) & (dp0 > 0) & (dp1 > 0) & np.isfinite(u)
    u = np.where(good, u, lin)
    x = base + u
    return np.where(found, x, np.nan)


def stripe_edges(
    signal: np.ndarray,
    runs: Runs,
    slots: np.ndarray,
    *,
    search: int = 3,
    keep_left: np.ndarray | None = None,
    keep_right: np.ndarray | None = None,
) -> EdgeSet:
    """Both edges of every labelled run, to sub-pixel precision.

    Parameters
    ----------
    signal : (M, N) float32 ndarray
        Bias-corrected rectified image (edges at 0.5).
    runs : Runs
    slots : (R,) int32 ndarray
        From :func:`bctscan.recon._labels.label_runs`.
    search : int
        Half-width of the sub-pixel search window, px.
    keep_left, keep_right : (R,) bool ndarray, optional
        Which runs' left (rising) / right (falling) edges to locate (default all).

    Returns
    -------
    EdgeSet
    """
    lab = slots != NO_SLOT
    r = runs.row[lab]
    s = slots[lab].astype(np.int64)
    xl = subpixel_crossings(signal, r, runs.start[lab] - 0.5, True, search=search)
    xr = subpixel_crossings(signal, r, runs.end[lab] - 0.5, False, search=search)
    row = np.concatenate([r, r]).astype(np.int32)
    eid = np.concatenate([2 * s, 2 * s + 1]).astype(np.int32)
    x = np.concatenate([xl, xr])
    ok = np.isfinite(x)
    if keep_left is not None or keep_right is not None:
        kl = keep_left[lab] if keep_left is not None else np.ones(r.size, bool)
        kr = keep_right[lab] if keep_right is not None else np.ones(r.size, bool)
        ok &= np.concatenate([kl, kr])
    # The two edges of a run must stay in order and a run width apart.
    w_ok = np.isfinite(xl) & np.isfinite(xr) & (xr > xl)
    ok &= np.concatenate([w_ok, w_ok])
    return EdgeSet(row=row[ok], edge_id=eid[ok], x=x[ok])


def projector_edges(
    runs: Runs, slots: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Which runs' left and right edges are projector edges (by the run's width and beyond).

    In linear light every white stripe is the same share of its period (0.5 for this
    project's slide). A run much wider or narrower is a stripe merged with another
    surface's at an outline (a lit wall right behind the torso's side) or cut by the outline
    or a shadow: the edge on that side is not the projector's, and is off by a fraction of a
    period -- millimetres of depth. The edge facing a regular labelled neighbour (the next
    slot, a period away) is kept; the other is dropped.

    An edge at an outline (no regular neighbour on its black side) is kept only when the black
    beyond it is at least a black stripe wide: a bright patch closer than that (another
    surface's stripe seen past the outline) is within the blur of the edge and moves it.

    Parameters
    ----------
    runs : Runs
        The labelled runs.
    slots : (R,) int ndarray
        Each run's projector stripe (``NO_SLOT``: unknown).
    tolerance : float
        How far a run's width may stray from the slide's white share of the period
        (a share of the period).

    Returns
    -------
    keep_left, keep_right : (R,) bool ndarray
        Whether each run's left / right edge is kept.
    """
    R = len(runs)
    keep_l = np.ones(R, bool)
    keep_r = np.ones(R, bool)
    lab = slots != NO_SLOT
    if tolerance <= 0 or lab.sum() < 100:
        return keep_l, keep_r
    share = (runs.end - runs.start).astype(np.float32) / runs.period
    duty = float(np.median(share[lab]))
    same = runs.same_row_next
    nxt_ok = np.zeros(R, bool)  # the next run on the row is the next slot, about a period on
    i = np.flatnonzero(same[:-1])
    q = (runs.centre[i + 1] - runs.centre[i]) / runs.period[i]
    nxt_ok[i] = lab[i] & lab[i + 1] & (slots[i + 1] - slots[i] == 1) & (np.abs(q - 1) < 0.3)
    prv_ok = np.zeros(R, bool)
    prv_ok[1:] = nxt_ok[:-1]
    odd = lab & (np.abs(share - duty) > tolerance)
    keep_l[odd] = prv_ok[odd] & ~nxt_ok[odd]  # regular on the left only: cut or merged on the right
    keep_r[odd] = nxt_ok[odd] & ~prv_ok[odd]
    # outline edges with something bright close beyond them
    black = (1.0 - duty) * runs.period
    gap_next = np.full(R, np.inf, np.float32)
    gap_next[i] = (runs.start[i + 1] - runs.end[i]).astype(np.float32)
    gap_prev = np.full(R, np.inf, np.float32)
    gap_prev[i + 1] = gap_next[i]
    landmark_side_r = np.zeros(R, bool)  # beside the landmark the neighbour is two slots on
    landmark_side_r[i] = lab[i] & lab[i + 1] & (slots[i + 1] - slots[i] >= 2)
    landmark_side_l = np.zeros(R, bool)
    landmark_side_l[i + 1] = landmark_side_r[i]
    keep_r &= ~(lab & ~nxt_ok & ~landmark_side_r & (gap_next < (1.0 - tolerance) * black))
    keep_l &= ~(lab & ~prv_ok & ~landmark_side_l & (gap_prev < (1.0 - tolerance) * black))
    return keep_l, keep_r
