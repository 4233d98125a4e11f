"""Stage 6b, first half — stripe runs and their 2D connectivity.

A *run* is a horizontal stretch of white stripe on one rectified row. Runs on neighbouring rows
that are each other's nearest and nearly coincide are *linked*; linked runs form a stripe
*piece* (a connected band, cut automatically where the stripe jumps, e.g. at the occlusion
under the breast). Consecutive runs on a row whose spacing is a clean multiple of the local
period give *counting evidence* (:attr:`Runs.gap_delta`), which
:func:`bctscan.recon._labels.label_runs` turns into labels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


@dataclass
class Runs:
    """White-stripe runs of one image, sorted by (row, start).

    Attributes
    ----------
    row, start, end : (R,) int32 ndarray
        Row, first white column, one past the last white column.
    period : (R,) float32 ndarray
        Local stripe period, px (median spacing of nearby runs on the row).
    gap_delta : (R,) int8 ndarray
        Slot difference to the next run on the row (0 = unknown / no next); counted only
        where the gap, its neighbours and the two stripes' slopes are regular.
    gap_black : (R,) int32 ndarray
        Black pixels between this run and the next on the row (-1 = none).
    gap_valid : (R,) bool ndarray
        The gap to the next run lies wholly inside the stripe area.
    piece : (R,) int32 ndarray
        Connected stripe piece (-1 = too short / dropped).
    """

    row: np.ndarray
    start: np.ndarray
    end: np.ndarray
    period: np.ndarray
    gap_delta: np.ndarray
    gap_black: np.ndarray
    gap_valid: np.ndarray
    piece: np.ndarray
    n_pieces: int
    shape: tuple[int, int]
    spacing_delta: np.ndarray | None = (
        None  # gap_delta from the spacing alone (before the parallel test)
    )

    def __len__(self) -> int:
        return int(self.row.size)

    @property
    def centre(self) -> np.ndarray:
        """(R,) float32 middle column of each run.

        Returns
        -------
        (R,) float32 ndarray
            ``(start + end) / 2``.
        """
        return cast(np.ndarray, 0.5 * (self.start + self.end).astype(np.float32))

    @property
    def same_row_next(self) -> np.ndarray:
        """(R,) bool: the next run is on the same row.

        Returns
        -------
        (R,) bool ndarray
            True where run ``i + 1`` lies on run ``i``'s row.
        """
        out = np.zeros(len(self), bool)
        out[:-1] = self.row[1:] == self.row[:-1]
        return out


def _nanmedian_window(v: np.ndarray, half: int) -> np.ndarray:
    """Median of the finite values in a sliding window of ``2 * half + 1`` (NaN if none).

    Written without ``np.nanmedian`` so that no RuntimeWarning is ever raised (the warnings
    filter is process-global and the two images are processed in threads).
    """
    v = np.asarray(v, np.float32)
    pad = np.concatenate([np.full(half, np.nan, np.float32), v, np.full(half, np.nan, np.float32)])
    w = np.sort(sliding_window_view(pad, 2 * half + 1), axis=1)  # NaNs sort last
    cnt = np.isfinite(w).sum(1)
    lo = np.take_along_axis(w, np.maximum((cnt - 1) // 2, 0)[:, None], 1)[:, 0]
    hi = np.take_along_axis(w, np.maximum(cnt // 2, 0)[:, None], 1)[:, 0]
    return np.where(cnt > 0, 0.5 * (lo + hi), np.nan)


def find_runs(
    white: np.ndarray,
    valid: np.ndarray,
    period_px: float,
    *,
    link_tolerance: float = 0.3,
    spacing_tolerance: float = 0.28,
    max_gap_periods: int = 1,
    min_piece_rows: int = 6,
    regularity: float = 0.4,
    slope_tolerance: float = 0.2,
    wide_gap_periods: float = 6.0,
) -> Runs:
    """Extract white runs, their local period, counting evidence and stripe pieces.

    Parameters
    ----------
    white : (M, N) bool ndarray
        White-stripe mask (stage 3), rectified.
    valid : (M, N) bool ndarray
        Where stripes are present.
    period_px : float
        Global stripe period (fallback for the local one), px.
    link_tolerance : float
        Max shift of a run's start and end between rows for a link, periods.
    spacing_tolerance : float
        Max distance of spacing / period from an integer for counting evidence.
    max_gap_periods : int
        Largest slot difference accepted as evidence.
    min_piece_rows : int
        Pieces spanning fewer rows are dropped (noise, specks).
    regularity : float
        Max relative difference between a gap's period and its neighbours' for counting.
    slope_tolerance : float
        Max difference of two neighbouring stripes' slopes (columns per row) for counting.
    wide_gap_periods : float
        A gap up to this wide (periods) whose two ends are in the stripe area is inside it even
        where its middle is not (a wide landmark, which the Gabor filter does not reach into).

    Returns
    -------
    Runs
    """
    m, n = white.shape
    wv = np.ascontiguousarray(white, dtype=bool)
    # Transitions along rows: column c where white[c-1] != white[c] (c in 1..n-1).
    flat = np.flatnonzero(wv[:, 1:] != wv[:, :-1])
    r_t = flat // (n - 1)
    c_t = flat % (n - 1) + 1
    is_start = wv.ravel()[r_t * n + c_t]  # white begins at c_t
    # A run needs a start and the following end on the same row; runs touching the border
    # (incomplete) have no partner and are dropped.
    pair = is_start[:-1] & ~is_start[1:] & (r_t[:-1] == r_t[1:])
    i0 = np.nonzero(pair)[0]
    row = r_t[i0].astype(np.int32)
    start = c_t[i0].astype(np.int32)
    end = c_t[i0 + 1].astype(np.int32)
    R = row.size
    centre = 0.5 * (start + end).astype(np.float32)
    same = np.zeros(R, bool)
    same[:-1] = row[1:] == row[:-1]
    # Gap validity: stripes present at both ends and the middle of the gap to the next run.
    vv = np.ascontiguousarray(valid, dtype=bool).ravel()
    gap_valid = np.zeros(R, bool)
    gap_black = np.full(R, -1, np.int32)
    idx = np.nonzero(same)[0]
    s_next = start[idx + 1]
    gap_black[idx] = s_next - end[idx]
    base = row[idx].astype(np.int64) * n
    e_i = end[idx].astype(np.int64)
    # A gap wider than a period may be a landmark wider than the Gabor window: its middle has
    # no modulation. Flanked by stripes on both sides within wide_gap_periods, it counts.
    wide = (s_next - e_i) > period_px
    mid_ok = vv[base + (e_i + s_next) // 2] | (
        wide & ((s_next - e_i) <= wide_gap_periods * period_px)
    )
    gap_valid[idx] = vv[base + e_i] & vv[base + s_next - 1] & mid_ok
    # Local period: median spacing of the 5 gaps around (valid ones only).
    spacing = np.full(R, np.nan, np.float32)
    spacing[idx] = centre[idx + 1] - centre[idx]
    sp = np.where(gap_valid, spacing, np.nan)
    # Discard gross spacings before the median (e.g. across a missing stripe counts double).
    loc = _nanmedian_window(sp, 2)
    loc = np.where(np.isfinite(loc), loc, period_px).astype(np.float32)
    width = (end - start).astype(np.float32)
    wr = width / loc
    run_ok = (wr > 0.15) & (wr < 0.85)
    q = sp / loc
    k = np.rint(q)
    delta = np.where(
        gap_valid
        & np.isfinite(q)
        & (np.abs(q - k) <= spacing_tolerance)
        & (k >= 1)
        & (k <= max_gap_periods),
        k,
        0,
    ).astype(np.int8)
    ok_next = np.zeros(R, bool)
    ok_next[:-1] = run_ok[1:]
    delta[~(run_ok & ok_next)] = 0
    # Counting across a gap also needs a regular neighbourhood: the spacings either side and
    # both runs' widths must match the gap's own period. Where stripes compress towards a
    # crease or an occluding contour (under the breast, its lateral side) this fails and no
    # count is made across, however plausible the gap alone looks.
    unit = sp / np.maximum(delta, 1)
    prev_sp = np.full(R, np.nan, np.float32)
    next_sp = np.full(R, np.nan, np.float32)
    prev_sp[1:] = np.where(same[:-1] & gap_valid[:-1], sp[:-1], np.nan)
    next_sp[:-1] = np.where(same[1:] & gap_valid[1:], sp[1:], np.nan)
    w_next = np.zeros(R, np.float32)
    w_next[:-1] = width[1:]
    reg = np.ones(R, bool)
    for nb in (prev_sp, next_sp):
        r = nb / np.maximum(np.rint(nb / unit), 1) / unit
        reg &= ~(
            np.isfinite(r) & (np.abs(r - 1) > regularity)
        )  # a missing neighbour is no evidence against
    reg &= np.isfinite(prev_sp) | np.isfinite(next_sp)
    for wdt in (width, w_next):
        reg &= np.abs(wdt / unit - 0.5) < 0.5 * regularity + 0.2
    delta[~reg] = 0
    # ----- vertical links (mutual nearest on adjacent rows, start and end both close)
    stride = float(n + 1)
    key = row.astype(np.float64) * stride + centre
    tol = link_tolerance * loc

    def nearest(target_row: np.ndarray) -> np.ndarray:
        t = target_row.astype(np.float64) * stride + centre
        j = np.searchsorted(key, t)
        j0 = np.clip(j - 1, 0, R - 1)
        j1 = np.clip(j, 0, R - 1)
        d0 = np.where(row[j0] == target_row, np.abs(centre[j0] - centre), np.inf)
        d1 = np.where(row[j1] == target_row, np.abs(centre[j1] - centre), np.inf)
        best = np.where(d0 <= d1, j0, j1)
        found = np.minimum(d0, d1) < np.inf
        return np.where(found, best, -1)

    up = nearest(row - 1)
    down = nearest(row + 1)
    a = np.nonzero(up >= 0)[0]
    b = up[a]
    mutual = down[b] == a
    close = (np.abs(start[a] - start[b]) <= tol[a]) & (np.abs(end[a] - end[b]) <= tol[a])
    sel = mutual & close & run_ok[a] & run_ok[b]
    # Smoothness: a stripe bends gradually; where its row-to-row shift changes abruptly it has
    # jumped to another stripe (an occluding contour) or kinked at a crease: cut the link
    # there (the pieces either side are counted separately).
    link_up = np.full(R, -1, np.int64)
    link_up[a[sel]] = b[sel]
    shift_b = centre[a] - centre[b]  # shift of the link b -> a (down the image)
    ab = link_up[b]  # b's own upward link (row - 2)
    has = sel & (ab >= 0)
    prev_shift = np.where(has, centre[b] - centre[np.maximum(ab, 0)], 0.0)
    kink = has & (np.abs(shift_b - prev_shift) > np.maximum(2.0, 0.15 * loc[a]))
    sel &= ~kink
    a, b = a[sel], b[sel]
    # Stripe slope (columns per row) from the kept links, over up to 8 rows each way.
    up_l = np.full(R, -1, np.int64)
    dn_l = np.full(R, -1, np.int64)
    up_l[a] = b
    dn_l[b] = a
    slope = np.full(R, np.nan, np.float32)
    hi = np.arange(R)
    lo = np.arange(R)
    for _ in range(8):
        nh = np.where(up_l[hi] >= 0, up_l[hi], hi)
        nl = np.where(dn_l[lo] >= 0, dn_l[lo], lo)
        hi, lo = nh, nl
    span = (row[lo] - row[hi]).astype(np.float32)
    ok_s = span >= 5
    slope[ok_s] = (centre[lo[ok_s]] - centre[hi[ok_s]]) / span[ok_s]
    # Neighbours on a row must run parallel to count across their gap: at an occluding
    # contour or a crease the stripes either side bend differently (and one may be hidden).
    s_next = np.full(R, np.nan, np.float32)
    s_next[:-1] = slope[1:]
    par = np.isfinite(slope) & np.isfinite(s_next) & (np.abs(slope - s_next) <= slope_tolerance)
    spacing_delta = delta.copy()
    delta[~par] = 0
    g = coo_matrix((np.ones(a.size, np.int8), (a, b)), shape=(R, R))
    _, comp = connected_components(g, directed=False)
    # Where a stripe's neighbours on BOTH sides change piece from one row to the next, the
    # whole band has jumped (the fold under the breast seen edge-on) and this link most
    # likely joins two different stripes: cut it too.
    left_nb = np.full(R, -1, np.int64)
    right_nb = np.full(R, -1, np.int64)
    gv = same & gap_valid
    right_nb[:-1] = np.where(gv[:-1], comp[1:], -1)
    left_nb[1:] = np.where(gv[:-1], comp[:-1], -1)
    chg_r = (right_nb[a] >= 0) & (right_nb[b] >= 0) & (right_nb[a] != right_nb[b])
    chg_l = (left_nb[a] >= 0) & (left_nb[b] >= 0) & (left_nb[a] != left_nb[b])
    cut = chg_r & chg_l
    if cut.any():
        a, b = a[~cut], b[~cut]
        g = coo_matrix((np.ones(a.size, np.int8), (a, b)), shape=(R, R))
        _, comp = connected_components(g, directed=False)
    # Drop short pieces.
    nc = int(comp.max()) + 1 if R else 0
    # Runs are sorted by row: a component's first run has its lowest row, its last the highest.
    _, first = np.unique(comp, return_index=True)
    _, last_rev = np.unique(comp[::-1], return_index=True)
    rmin = row[first].astype(np.int64)
    rmax = row[R - 1 - last_rev].astype(np.int64)
    tall = np.zeros(nc, bool)
    tall[:] = (rmax - rmin + 1) >= min_piece_rows
    good = tall[comp] & run_ok
    _, piece = np.unique(np.where(good, comp, -1), return_inverse=True)
    piece = piece.astype(np.int32)
    if (~good).any():
        piece -= 1  # the -1 group sorts first
    piece[~good] = -1
    n_pieces = int(piece.max()) + 1 if R else 0
    return Runs(
        row=row,
        start=start,
        end=end,
        period=loc,
        gap_delta=delta,
        gap_black=gap_black,
        gap_valid=gap_valid,
        piece=piece,
        n_pieces=n_pieces,
        shape=(m, n),
        spacing_delta=spacing_delta,
    )
