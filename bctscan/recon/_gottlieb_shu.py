"""Stage 8 — the Gottlieb–Shu filter along each stripe (the paper's post-processing).

For one contiguous run of samples ``f[0..N-1]`` along a stripe (one value per row):

1. subtract the straight line through the first and last sample, so the remainder is zero at
   both ends and its periodic extension (period ``N - 1``) is continuous (the paper's
   first-order polynomial shift, after Dupros, Garbey & Fitzgibbon 2006);
2. FFT; multiply mode ``k`` by ``sigma(eps)``, ``eps = k / (b * k_max)`` with ``k_max`` the
   Nyquist mode (``eps >= 1`` -> 0), where
   ``sigma(eps) = y^4 (35 - 84 y + 70 y^2 - 20 y^3)``, ``y = (1 + cos(pi eps)) / 2``
   (Gottlieb & Shu 1997, eq. 2 of the paper); ``b = 1`` is the paper's filter, smaller ``b``
   smooths more;
3. inverse FFT and add the line back.

``sigma`` is 1 to eighth order at ``eps = 0`` (smooth signals pass unchanged) and 0 to eighth
order at ``eps = 1`` (noise near the grid scale is removed).
"""

from __future__ import annotations

from typing import cast

import numpy as np
import scipy.fft as sfft

from bctscan.recon._params import ReconstructionParams
from bctscan.recon._triangulate import Matches, contiguous_runs


def gs_sigma(eps: np.ndarray) -> np.ndarray:
    """The Gottlieb–Shu filter factor ``sigma(eps)`` (0 for ``|eps| >= 1``).

    Parameters
    ----------
    eps : float ndarray
        Frequency as a share of the cut-off.

    Returns
    -------
    float64 ndarray
        The factor, same shape as ``eps``: 1 at 0, falling smoothly to 0 at ``|eps| = 1``.

    Examples
    --------
    >>> s = gs_sigma(np.array([0.0, 1.0, 0.5]))
    >>> [float(v) for v in s]
    [1.0, 0.0, 0.5]
    """
    e = np.clip(np.abs(np.asarray(eps, dtype=np.float64)), 0.0, 1.0)
    y = 0.5 * (1.0 + np.cos(np.pi * e))
    return cast(np.ndarray, y**4 * (35.0 - 84.0 * y + 70.0 * y**2 - 20.0 * y**3))


def gottlieb_shu_filter(signal: np.ndarray, *, bandwidth: float = 1.0) -> np.ndarray:
    """Filter one run of samples (see the module docstring).

    Parameters
    ----------
    signal : (N,) float ndarray
        Samples along a stripe, one per row, no gaps.
    bandwidth : float in (0, 1]
        Fraction of the Nyquist mode at which ``sigma`` reaches 0 (1 = the paper).

    Returns
    -------
    (N,) float64 ndarray

    Examples
    --------
    >>> t = np.arange(101.0)
    >>> f = 0.3 * t + np.sin(2 * np.pi * t / 100)
    >>> bool(np.allclose(gottlieb_shu_filter(f), f, atol=1e-9))
    True
    """
    f = np.asarray(signal, dtype=np.float64)
    n = f.size
    if n < 3:
        return f.copy()
    i = np.arange(n, dtype=np.float64)
    trend = f[0] + (f[-1] - f[0]) * i / (n - 1)
    r = (f - trend)[:-1]  # one period of the periodic remainder (r[n-1] == r[0] == 0)
    m = r.size
    spec = sfft.rfft(r)
    k = np.arange(spec.size, dtype=np.float64)
    spec *= gs_sigma(k / (bandwidth * (m / 2.0)))
    rf = sfft.irfft(spec, n=m)
    return cast(np.ndarray, np.concatenate([rf, rf[:1]]) + trend)


def filter_runs(values: np.ndarray, run: np.ndarray, *, bandwidth: float = 1.0) -> np.ndarray:
    """Apply :func:`gottlieb_shu_filter` to each contiguous run separately.

    Parameters
    ----------
    values : (P,) or (P, C) float ndarray
        Samples, grouped by ``run`` and ordered along each run.
    run : (P,) int ndarray
        Non-decreasing run number.

    bandwidth : float
        As for :func:`gottlieb_shu_filter`.

    Returns
    -------
    float64 ndarray
        Same shape as ``values``.
    """
    v = np.asarray(values, dtype=np.float64)
    out = np.empty_like(v)
    bounds = np.flatnonzero(np.diff(run)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [run.size]])
    for s, e in zip(starts.tolist(), ends.tolist()):
        if v.ndim == 1:
            out[s:e] = gottlieb_shu_filter(v[s:e], bandwidth=bandwidth)
        else:
            for c in range(v.shape[1]):
                out[s:e, c] = gottlieb_shu_filter(v[s:e, c], bandwidth=bandwidth)
    return out


def filter_matches(
    m: Matches, p: ReconstructionParams
) -> tuple[Matches, np.ndarray, np.ndarray, np.ndarray, int]:
    """Split at disparity jumps, filter x_left and disparity, drop outliers, refilter.

    Parameters
    ----------
    m : Matches
        The matches, ordered by edge and row.
    p : ReconstructionParams
        ``jump_px``, ``gs_bandwidth``, ``gs_min_run``, ``outlier_px``.

    Returns
    -------
    m : Matches
        The matches kept.
    run_id : (K,) int ndarray
        Contiguous run of each match (along its edge, no jump).
    x_left, disparity : (K,) float ndarray
        Filtered rectified column and disparity, px.
    n_outliers : int
        Dropped by the outlier test.
    """
    n_out = 0
    for it in range(2):
        d = m.disparity
        split = np.zeros(len(m), bool)
        if len(m) > 1:
            split[1:] = np.abs(np.diff(d)) > p.jump_px
        rid = contiguous_runs(m.edge_id, m.row, split)
        cnt = np.bincount(rid)
        keep = cnt[rid] >= p.gs_min_run
        m = m.subset(keep)
        rid = contiguous_runs(m.edge_id, m.row, split[keep])
        vals = np.stack([m.x_left, m.disparity], 1)
        f = filter_runs(vals, rid, bandwidth=p.gs_bandwidth)
        if it == 1:
            break
        bad = np.abs(f[:, 1] - vals[:, 1]) > p.outlier_px
        if not bad.any():
            break
        n_out += int(bad.sum())
        m = m.subset(~bad)
    if p.trim_rows > 0 and len(m):
        # The first/last rows of a run sit on a boundary (the torso's outline, a fold, a
        # shadow) where blur mixes two surfaces: drop them.
        idx = np.arange(rid.size)
        first = np.r_[0, np.flatnonzero(np.diff(rid)) + 1]
        last = np.r_[first[1:] - 1, rid.size - 1]
        pos = idx - first[rid]
        to_end = last[rid] - idx
        keep = (pos >= p.trim_rows) & (to_end >= p.trim_rows)
        m, rid, f = m.subset(keep), rid[keep], f[keep]
    return m, rid, f[:, 0], f[:, 1], n_out
