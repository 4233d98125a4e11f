"""Stage 7 — correspondences (same projector edge, same rectified row) and triangulation.

Each labelled edge is the image of one projector edge; on a rectified row the left and right
images' edges with the same label are the same surface point. Its disparity
``x_left - x_right`` and ``Q`` give the point in the rectified left frame, rotated back into
the ORIGINAL (unrectified) left camera frame (OpenCV: x right, y down, z forward, mm).
"""

from __future__ import annotations

from dataclasses import dataclass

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
        return self.x_left - self.x_right

    def subset(self, keep: np.ndarray) -> "Matches":
        return Matches(self.row[keep], self.edge_id[keep], self.x_left[keep], self.x_right[keep])


def _keys(e: EdgeSet) -> np.ndarray:
    return (e.edge_id.astype(np.int64) + _ID_OFF) << 24 | e.row.astype(np.int64)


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
    return Matches(row=left.row[pl].astype(np.int32), edge_id=left.edge_id[pl].astype(np.int32),
                   x_left=left.x[pl].astype(np.float64), x_right=right.x[pr].astype(np.float64))


def contiguous_runs(edge_id: np.ndarray, row: np.ndarray, split: np.ndarray | None = None) -> np.ndarray:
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
    return np.cumsum(new) - 1
