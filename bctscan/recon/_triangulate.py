"""Stage 7 — correspondences (same projector edge, same rectified row) and triangulation.

Each labelled edge is the image of one projector edge; on a rectified row the left and right
images' edges with the same label are the same surface point. Its disparity
``x_left - x_right`` and ``Q`` give the point in the rectified left frame, rotated back into
the ORIGINAL (unrectified) left camera frame (OpenCV: x right, y down, z forward, mm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from bctscan.recon._edges import EdgeSet

_ID_BITS = 20
_ID_OFF = 1 << (_ID_BITS - 1)


@dataclass
class Matches:
    """Matched edges, sorted by (edge id, row). All (P,) arrays."""

    row: np.ndarray
    edge_id: np.ndarray
    x_left: np.ndarray
    x_right: np.ndarray

    def __len__(self) -> int:
        return int(self.row.size)

    @property
    def disparity(self) -> np.ndarray:
        """(K,) ``x_left - x_right``, px.

        Returns
        -------
        (K,) float ndarray
            Left minus right rectified column, px.
        """
        return cast(np.ndarray, self.x_left - self.x_right)

    def subset(self, keep: np.ndarray) -> Matches:
        """The matches selected by ``keep``.

        Parameters
        ----------
        keep : (K,) bool ndarray or index array
            Which matches to keep.

        Returns
        -------
        Matches
            A new record with those matches only.
        """
        return Matches(self.row[keep], self.edge_id[keep], self.x_left[keep], self.x_right[keep])


def _keys(e: EdgeSet) -> np.ndarray:
    return cast(np.ndarray, (e.edge_id.astype(np.int64) + _ID_OFF) << 24 | e.row.astype(np.int64))


def match_edges(left: EdgeSet, right: EdgeSet) -> Matches:
    """Pair left and right edges with the same label on the same rectified row.

    Parameters
    ----------
    left, right : EdgeSet

    Returns
    -------
    Matches
        Sorted by edge id, then row (so each stripe edge is a contiguous, ordered block).
    """
    kl, kr = _keys(left), _keys(right)
    # Drop any duplicated (row, id) in either image: ambiguous, never guessed.
    ul, cl = np.unique(kl, return_counts=True)
    ur, cr = np.unique(kr, return_counts=True)
    common = np.intersect1d(ul[cl == 1], ur[cr == 1], assume_unique=True)
    il = np.argsort(kl, kind="stable")
    ir = np.argsort(kr, kind="stable")
    pl = il[np.searchsorted(kl[il], common)]
    pr = ir[np.searchsorted(kr[ir], common)]
    return Matches(
        row=left.row[pl].astype(np.int32),
        edge_id=left.edge_id[pl].astype(np.int32),
        x_left=left.x[pl].astype(np.float64),
        x_right=right.x[pr].astype(np.float64),
    )


def contiguous_runs(
    edge_id: np.ndarray, row: np.ndarray, split: np.ndarray | None = None
) -> np.ndarray:
    """Run number of each sample: a new run starts at a new edge id, a missing row, or ``split``.

    Parameters
    ----------
    edge_id, row : (P,) int ndarrays sorted by (edge_id, row).
    split : (P,) bool ndarray, optional
        True where a run must start regardless (e.g. a disparity jump).

    Returns
    -------
    (P,) int64 ndarray
    """
    new = np.ones(edge_id.size, bool)
    if edge_id.size > 1:
        new[1:] = (edge_id[1:] != edge_id[:-1]) | (row[1:] != row[:-1] + 1)
    if split is not None:
        new |= split
    return cast(np.ndarray, np.cumsum(new) - 1)


def consistent_ends(
    m: Matches, tolerance: float, beyond: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """Which matches to keep at the two ends of each row (the outlines).

    Seen from two cameras, the half-stripes of a smooth surface are foreshortened by ratios
    (left width over right width) that change smoothly from one to the next. At an outline the
    outer edge can lie on another surface in one picture (a lit wall whose stripe continues
    the torso's): its half-stripe's ratio then breaks from the ratios inside it, and the edge
    triangulates to a point on the right light plane but at the wrong depth. Such outer
    edges are dropped.

    Parameters
    ----------
    m : Matches
    tolerance : float
        Largest relative difference between the outer half-stripe's ratio and the one
        extrapolated linearly from the next two (0: keep everything).
    beyond : ((P,) bool ndarray, (P,) bool ndarray), optional
        Whether there is striped surface just left / right of each match (in either
        picture). Only an outer edge with stripes beyond it can have taken another surface's
        light; without this, every row end is checked.

    Returns
    -------
    keep : (P,) bool ndarray
    """
    keep = np.ones(len(m), bool)
    if tolerance <= 0 or len(m) < 4:
        return keep
    o = np.lexsort((m.edge_id, m.row))
    row, eid, xl, xr = m.row[o], m.edge_id[o], m.x_left[o], m.x_right[o]
    # half-stripe j spans edges j and j + 1 where they are consecutive on one row
    nxt = (row[1:] == row[:-1]) & (eid[1:] - eid[:-1] == 1)
    wl, wr = xl[1:] - xl[:-1], xr[1:] - xr[:-1]
    ok = nxt & (wl > 0) & (wr > 0)
    ratio = np.where(ok, wl / np.where(wr > 0, wr, 1.0), np.nan)
    drop = np.zeros(o.size, bool)
    # the bound follows the measurement's own scatter: the same extrapolation inside the rows
    # (noisy, blurred edges scatter more than sharp ones)
    tri = np.flatnonzero(ok[:-2] & ok[1:-1] & ok[2:]) if ok.size > 3 else np.zeros(0, int)
    if tri.size >= 50:
        inner = np.abs(ratio[tri] / (2 * ratio[tri + 1] - ratio[tri + 2]) - 1)
        sigma = 1.4826 * float(np.median(inner))
        tolerance = max(tolerance, 4.0 * sigma)
    # the outer half-stripe at the start of a row ...
    same_row = row[1:] == row[:-1]
    starts = np.flatnonzero(
        ok[:-2] & ok[1:-1] & ok[2:] & np.r_[True, ~same_row[:-3]] if ok.size > 3 else []
    )
    ref = 2 * ratio[starts + 1] - ratio[starts + 2]
    bad = np.abs(ratio[starts] / np.where(ref > 0, ref, np.nan) - 1) > tolerance
    bad = bad | ~(ref > 0)
    if beyond is not None:
        bad &= beyond[0][o[starts]]
    drop[starts[bad]] = True
    # ... and at its end
    ends = (
        np.flatnonzero(
            ok[2:] & ok[1:-1] & ok[:-2] & np.r_[~same_row[3:], True] if ok.size > 3 else []
        )
        + 2
    )
    ref = 2 * ratio[ends - 1] - ratio[ends - 2]
    bad = np.abs(ratio[ends] / np.where(ref > 0, ref, np.nan) - 1) > tolerance
    bad = bad | ~(ref > 0)
    if beyond is not None:
        bad &= beyond[1][o[ends + 1]]
    drop[ends[bad] + 1] = True
    keep[o[drop]] = False
    return keep
