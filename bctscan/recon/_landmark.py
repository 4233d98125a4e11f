"""Stage 5 — the landmark: the widest black stripe, found in a rectified image.

On the slide the landmark is 1.5 periods of black (three normal black stripes' worth, one
white stripe missing). On a row it shows as a black gap about three times as wide as the
black gaps beside it, with the run spacing across it about two local periods. Candidate gaps
are painted into an image and grouped with 2D connectivity; the landmark is the tallest
group. Its confidence is how much it dominates the next best group times how many of the
stripe rows it covers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bctscan.recon._labels import NO_SLOT
from bctscan.recon._runs import Runs, _nanmedian_window


@dataclass
class Landmark:
    """The landmark found in one image.

    Attributes
    ----------
    anchors : (A,) int ndarray
        Indices of the runs just left of the landmark, one per row where it was seen.
    rows : (A,) int ndarray
    column : (A,) float ndarray
        Centre column of the landmark gap on those rows (rectified px).
    confidence : float in [0, 1]
        Before labelling: dominance of the chosen group over the next times its coverage of
        the stripe rows; :func:`confirm_landmark` replaces it by the share of all candidate
        rows that the final labels agree are the landmark, times coverage.
    n_rows : int
    candidates : (C,) int ndarray
        All candidate gaps (run indices), whichever group.
    coverage : float
    """

    anchors: np.ndarray
    rows: np.ndarray
    column: np.ndarray
    confidence: float
    n_rows: int
    candidates: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    coverage: float = 0.0

    @property
    def found(self) -> bool:
        """Whether the landmark was found on any row.

        Returns
        -------
        bool
            ``n_rows > 0``.
        """
        return self.n_rows > 0

    @property
    def median_column(self) -> float:
        """The landmark's median rectified column, px.

        Returns
        -------
        float
            NaN when it was not found.
        """
        return float(np.median(self.column)) if self.column.size else float("nan")


def find_landmark(
    runs: Runs,
    *,
    min_ratio: float = 2.0,
    max_ratio: float = 40.0,
    min_rows: int = 20,
    max_spacing_periods: float = 7.0,
) -> Landmark:
    """Find the widest black stripe.

    Parameters
    ----------
    runs : Runs
        From :func:`bctscan.recon._labels.find_runs`.
    min_ratio, max_ratio : float
        Bounds on (landmark black width) / (median black width of the neighbouring gaps).
    min_rows : int
        Fewer landmark rows than this means "not found".
    max_spacing_periods : float
        Largest run spacing across the landmark, periods (its black width plus a white stripe).

    Returns
    -------
    Landmark
        ``n_rows == 0`` if not found.
    """
    R = len(runs)
    empty = Landmark(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), 0.0, 0)
    if R < 3:
        return empty
    same = runs.same_row_next
    gb = np.where(same & runs.gap_valid, runs.gap_black, -1).astype(np.float32)
    gbn = np.where(gb > 0, gb, np.nan)
    # Median of the neighbours' black widths, excluding the gap itself (window 5 minus centre).
    sd = runs.spacing_delta if runs.spacing_delta is not None else runs.gap_delta
    med = _nanmedian_window(np.where(sd == 1, gbn, np.nan), 3)
    ratio = gbn / med
    spacing = np.full(R, np.nan, np.float32)
    spacing[:-1] = runs.centre[1:] - runs.centre[:-1]
    q = spacing / runs.period
    # Both neighbouring gaps must be regular single-period ones.
    prev_reg = np.zeros(R, bool)
    prev_reg[1:] = sd[:-1] == 1
    next_reg = np.zeros(R, bool)
    next_reg[:-1] = sd[1:] == 1
    prev_reg &= np.concatenate([[False], same[:-1]])
    next_reg &= np.concatenate([same[1:], [False]])
    # the run spacing across the landmark: its black width plus about half a period of white
    cand = (
        same
        & runs.gap_valid
        & (ratio >= min_ratio)
        & (ratio <= max_ratio)
        & (q > 1.3)
        & (q < max_spacing_periods)
        & prev_reg
        & next_reg
    )
    ci = np.nonzero(cand)[0]
    if ci.size == 0:
        return empty
    # 2D connectivity of the candidates: link each to the nearest candidate on the previous
    # 1-8 rows whose centre is within half a period.
    m, n = runs.shape
    cc = 0.5 * (runs.end[ci] + runs.start[ci + 1]).astype(np.float64)
    cr = runs.row[ci].astype(np.int64)
    stride = float(n + 1)
    key = cr * stride + cc
    tol = 0.5 * runs.period[ci]
    src_parts: list[np.ndarray] = []
    dst_parts: list[np.ndarray] = []
    for back in range(1, 9):
        t = (cr - back) * stride + cc
        j = np.searchsorted(key, t)
        for jj in (np.clip(j - 1, 0, ci.size - 1), np.clip(j, 0, ci.size - 1)):
            ok = (cr[jj] == cr - back) & (np.abs(cc[jj] - cc) <= tol)
            src_parts.append(np.nonzero(ok)[0])
            dst_parts.append(jj[ok])
    src = np.concatenate(src_parts)
    dst = np.concatenate(dst_parts)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(ci.size, ci.size))
    nlab, glab = connected_components(g, directed=False)
    glab = glab + 1  # group 0 is "none" below
    nlab += 1
    rows_per = np.zeros(nlab, np.int64)
    # Distinct rows per group.
    key = np.unique(glab.astype(np.int64) * m + runs.row[ci])
    np.add.at(rows_per, key // m, 1)
    rows_per[0] = 0
    # The landmark runs the whole height of the striped area; gaps where stripes are hidden
    # (an occlusion, a shadow, a scar) are shorter. Among groups nearly as tall as the
    # tallest (80%), the widest is the landmark (it is the widest black stripe of the slide).
    width_per = np.zeros(nlab)
    gw = gb[ci]
    for g in np.unique(glab).tolist():
        width_per[g] = float(np.median(gw[glab == g]))
    near_top = rows_per >= 0.8 * rows_per.max()
    rank = np.where(near_top, width_per, -1.0)
    lead = int(np.argmax(rank))
    order = np.argsort(rows_per)[::-1]
    order = np.concatenate([[lead], order[order != lead]])
    best = int(order[0])
    nbest = int(rows_per[best])
    second = int(rows_per[order[1]]) if nlab > 2 else 0
    if nbest < min_rows:
        return empty
    sel = ci[glab == best]
    # One anchor per row (the widest gap if several).
    r = runs.row[sel]
    _, first = np.unique(r, return_index=True)
    sel = sel[first]
    stripe_rows = np.unique(runs.row[runs.piece >= 0]).size if (runs.piece >= 0).any() else m
    dominance = nbest / max(nbest + second, 1)
    coverage = min(1.0, nbest / max(0.5 * stripe_rows, 1))
    conf = float(dominance * coverage)
    col = 0.5 * (runs.end[sel] + runs.start[sel + 1]).astype(np.float64)
    return Landmark(
        anchors=sel.astype(np.int64),
        rows=runs.row[sel].astype(np.int64),
        column=col,
        confidence=conf,
        n_rows=int(sel.size),
        candidates=ci.astype(np.int64),
        coverage=coverage,
    )


def confirm_landmark(landmark: Landmark, slots: np.ndarray, runs: Runs) -> float:
    """The landmark's confidence after labelling.

    The share of candidate rows whose gap the labels put between slots -1 and +1 (the
    landmark), over all candidate rows, times the coverage. A landmark seen in two pieces
    (e.g. above and below the breasts) keeps full confidence; false candidates (a hidden
    stripe, a birthmark) lower it.

    Parameters
    ----------
    landmark : Landmark
        As :func:`find_landmark` found it.
    slots : (R,) int ndarray
        Each run's projector stripe.
    runs : Runs
        The runs labelled.

    Returns
    -------
    float
        The confidence in [0, 1].
    """
    c = landmark.candidates
    if c.size == 0:
        return 0.0
    rows_all = np.unique(runs.row[c]).size
    good = c[(slots[c] == -1) & (slots[c + 1] == 1)]
    rows_good = np.unique(runs.row[good]).size
    stripe_rows = np.unique(runs.row[slots != NO_SLOT]).size
    coverage = min(1.0, rows_good / max(0.5 * stripe_rows, 1))
    return float(rows_good / max(rows_all, 1) * coverage)


def widest_gap_hint(runs: Runs, width: int) -> str:
    """Where to look when no landmark was found: the widest black gap between stripes.

    Parameters
    ----------
    runs : Runs
        The strict stripe area's runs.
    width : int
        The rectified picture's width, px.

    Returns
    -------
    str
        The clause to append to the refusal ("; the widest gaps between stripes there are
        ..."); empty when no run has a neighbour on its row.
    """
    same = runs.same_row_next & runs.gap_valid
    if not same.any():
        return ""
    i = np.flatnonzero(same)
    q = (runs.centre[i + 1] - runs.centre[i]) / runs.period[i]
    order = np.argsort(q)[::-1][: max(1, i.size // 200)]  # the widest half-percent
    col = float(np.median(0.5 * (runs.end[i[order]] + runs.start[i[order] + 1])))
    return (
        f"; the widest gaps between stripes there are {float(np.median(q[order])):.1f} periods "
        f"centre to centre, {100 * col / max(width, 1):.0f}% across the rectified picture (across "
        "the landmark of bctscan's slide it is 2 or more)"
    )


def landmark_spacing_periods(landmark: Landmark, runs: Runs) -> float:
    """Median run spacing across the landmark, in stripe periods (2 for this project's slide).

    ``runs`` are the runs the landmark's anchors index.

    Parameters
    ----------
    landmark : Landmark
        As found.
    runs : Runs
        The runs its anchors index.

    Returns
    -------
    float
        NaN when the landmark has no anchors.
    """
    a = landmark.anchors
    if a.size == 0:
        return float("nan")
    return float(np.median((runs.centre[a + 1] - runs.centre[a]) / runs.period[a]))
