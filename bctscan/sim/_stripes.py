"""The stripe slide as seen through optics: analytic, alias-free intensity at any slide column.

The slide is a sum of white intervals ``[a_i, b_i)`` along its columns. A camera pixel sees
it through the projector's defocus (a Gaussian of sigma ``sigma`` slide px) and its own
footprint on the slide (a box ``w`` slide px wide), so the pixel value is the sum over the
intervals of ``S(s - a_i) - S(s - b_i)`` with ``S`` the unit step convolved with both kernels:

    S(u) = (G(u + w/2) - G(u - w/2)) / w,   G(x) = x Phi(x / sigma) + sigma phi(x / sigma)

(``Phi``/``phi`` the standard normal CDF/PDF). Edges fall exactly where the geometry puts
them, at any blur, with no sampling.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from bctscan.rig._pattern import landmark_columns
from bctscan.rig._profile import StripePattern

_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)


def white_intervals(pattern: StripePattern) -> np.ndarray:
    """The slide's white column intervals ``[a, b)``, sorted, landmark removed.

    Parameters
    ----------
    pattern : StripePattern
        The stripe slide (period, black width, phase, landmark, width).

    Returns
    -------
    (N, 2) float64
        Start and end column of each white interval, slide px.
    """
    p = pattern.period_px
    lo, hi = landmark_columns(pattern)
    k0 = int(np.floor((0 - pattern.phase_px) / p)) - 1
    k1 = int(np.ceil((pattern.width - pattern.phase_px) / p)) + 1
    out = []
    for k in range(k0, k1 + 1):
        a: float = pattern.phase_px + k * p + pattern.black_px
        b: float = pattern.phase_px + (k + 1) * p
        a, b = max(a, 0.0), min(b, float(pattern.width))
        # cut out the landmark
        for lo_i, hi_i in ((a, min(b, lo)), (max(a, hi), b)):
            if hi_i - lo_i > 1e-9:
                out.append((lo_i, hi_i))
    arr = np.array(sorted(set(out)), dtype=np.float64)
    return arr


def _G(x: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    z = x / sigma
    return x * ndtr(z) + sigma * np.float32(_INV_SQRT_2PI) * np.exp(np.float32(-0.5) * z * z)


def smoothed_step(u: np.ndarray, sigma: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Unit step at 0 convolved with a Gaussian (sigma) and a centred box (width w).

    Parameters
    ----------
    u : (N,) float32 or float64
        Distance from the step, slide px.
    sigma : float or (N,)
        Gaussian sigma, slide px (> 0).
    w : float or (N,)
        Box width, slide px (clipped to at least 1e-6).

    Returns
    -------
    (N,) float
        The smoothed step in [0, 1].
    """
    w = np.maximum(w, 1e-6)
    return (_G(u + 0.5 * w, sigma) - _G(u - 0.5 * w, sigma)) / w


def slide_value(
    s: np.ndarray, intervals: np.ndarray, sigma: np.ndarray | float, w: np.ndarray | float
) -> np.ndarray:
    """Blurred slide value in [0, 1] at continuous slide columns ``s``.

    Parameters
    ----------
    s : (N,) float64, slide columns (column c covers [c, c+1))
    intervals : (M, 2) float64 from :func:`white_intervals`
    sigma : float or (N,), projector defocus sigma, slide px (> 0)
    w : float or (N,), pixel footprint width along the columns, slide px

    Returns
    -------
    (N,) float64
        Evaluated in float32 relative to each edge (edge offsets are small numbers, so the
        precision is ~1e-6 slide px).
    """
    s = np.asarray(s, dtype=np.float64)
    sigma = np.maximum(np.broadcast_to(np.asarray(sigma, dtype=np.float64), s.shape), 0.02)
    w = np.broadcast_to(np.asarray(w, dtype=np.float64), s.shape)
    step = 1 << 16
    if s.ndim == 1 and len(s) > step:  # cache-sized chunks
        return np.concatenate(
            [
                slide_value(s[i : i + step], intervals, sigma[i : i + step], w[i : i + step])
                for i in range(0, len(s), step)
            ]
        )
    a, b = intervals[:, 0], intervals[:, 1]
    n = len(a)
    black = float(np.min(a[1:] - b[:-1])) if n > 1 else 1e9
    period = float(np.min(np.diff(a))) if n > 1 else 1e9
    reach = 5.0 * sigma + 0.5 * w
    idx = np.searchsorted(a, s, side="right") - 1
    out = np.zeros(s.shape, dtype=np.float32)
    # interval idx is the last starting at or before s; the edges of intervals outside
    # idx - k_lo .. idx + k_hi lie further than ``reach`` from s. Points with a small reach
    # (almost all) need only idx and idx + 1.
    small = reach < min(black, period)
    groups = [(np.flatnonzero(small), 0, 1)]
    rest = np.flatnonzero(~small)
    if len(rest):
        rmax = float(reach[rest].max())
        groups.append((rest, 1 + int(rmax // period), 1 + int(rmax // period)))
    for sel, k_lo, k_hi in groups:
        if not len(sel):
            continue
        ss, ii = s[sel], idx[sel]
        sg = sigma[sel].astype(np.float32)
        ww = w[sel].astype(np.float32)
        acc = np.zeros(len(sel), dtype=np.float32)
        for j in range(-k_lo, k_hi + 1):
            i = ii + j
            ok = (i >= 0) & (i < n)
            ic = np.clip(i, 0, n - 1)
            v = smoothed_step((ss - a[ic]).astype(np.float32), sg, ww) - smoothed_step(
                (ss - b[ic]).astype(np.float32), sg, ww
            )
            acc += np.where(ok, v, np.float32(0))
        out[sel] = acc
    return np.clip(out, 0.0, 1.0).astype(np.float64)
