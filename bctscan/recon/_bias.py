"""Stage 1 — bias correction: flatten the projector's hot spot, shading and skin tone.

The paper (Lepoutre et al. 2014) fitted the slope of the signal either side of the landmark
and tilted it flat. We normalise by local envelopes instead, which also absorbs skin tone,
shading and the beam's fall-off in both directions: per pixel, the upper envelope ``U`` is a
running maximum and the lower ``L`` a running minimum over a window wider than the landmark
(so a white stripe is always inside it), both smoothed; the output is ``(I - L) / (U - L)``,
0 on black stripes and 1 on white ones whatever the local brightness.
"""

from __future__ import annotations

import cv2
import numpy as np


def _odd(n: float) -> int:
    n = max(3, int(round(n)))
    return n if n % 2 else n + 1


def envelopes(
    image: np.ndarray, period_px: float, *, window_periods: float = 2.2, smooth_periods: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower stripe envelopes.

    Parameters
    ----------
    image : (M, N) float32 ndarray, values in [0, 1]
    period_px : float
        Stripe period across the stripes (columns), px.
    window_periods : float
        Width of the running max/min along rows, in periods. Must exceed the landmark's
        1.5 periods of black so that a white stripe is always in the window.
    smooth_periods : float
        Box smoothing of the envelopes, periods (applied twice: a triangle kernel).

    Returns
    -------
    upper, lower : (M, N) float32 ndarray
    """
    img = np.ascontiguousarray(image, dtype=np.float32)
    pre = cv2.GaussianBlur(img, (0, 0), sigmaX=max(0.5, 0.06 * period_px), sigmaY=1.0)
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (_odd(window_periods * period_px), 1))
    upper = cv2.dilate(pre, k)
    lower = cv2.erode(pre, k)
    # The envelopes are smooth on the scale of a period: smooth them on a grid decimated by
    # about a quarter period (box filter = INTER_AREA), then interpolate back.
    m, n = img.shape
    q = max(1, int(period_px // 4))
    sm = max(2, m // q), max(2, n // q)
    s = _odd(smooth_periods * period_px / q)
    sv = _odd(smooth_periods * period_px * 0.5 / q)
    out = []
    for env in (upper, lower):
        e = cv2.resize(env, (sm[1], sm[0]), interpolation=cv2.INTER_AREA) if q > 1 else env
        for _ in range(2):
            e = cv2.blur(e, (s, sv))
        out.append(cv2.resize(e, (n, m), interpolation=cv2.INTER_LINEAR) if q > 1 else e)
    return out[0], out[1]


def bias_correct(
    image: np.ndarray,
    period_px: float,
    *,
    window_periods: float = 2.2,
    smooth_periods: float = 1.0,
    wide_window_periods: float = 6.0,
    wide_floor: float = 0.6,
) -> tuple[np.ndarray, np.ndarray]:
    """Normalise the stripe signal to [0, 1] between its local envelopes.

    Parameters
    ----------
    image : (M, N) float32 ndarray, values in [0, 1]
    period_px : float
        Stripe period, px (from :func:`bctscan.recon.measure_stripes`).
    window_periods, smooth_periods : float
        See :func:`envelopes`.
    wide_window_periods : float
        A second, wide running max (periods; wider than the widest landmark) ...
    wide_floor : float
        ... of which this share of the white-black gap is the least the upper envelope may
        fall to (0 = off).

    Returns
    -------
    normalised : (M, N) float32 ndarray
        ``(I - L) / (U - L)``: about 0 on black stripes, 1 on white ones (not clipped).
    contrast : (M, N) float32 ndarray
        ``U - L``, the local white-black gap in the input's units (0 where unlit).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(400)
    >>> stripes = np.tile(((x // 10) % 2).astype(np.float32), (50, 1))
    >>> img = stripes * np.linspace(0.2, 0.9, 400, dtype=np.float32)
    >>> n, c = bias_correct(img + 0.05, 20.0)
    >>> bool(abs(float(np.median(n[25, 100:300][img[25, 100:300] > 0])) - 1) < 0.1)
    True
    """
    upper, lower = envelopes(
        image, period_px, window_periods=window_periods, smooth_periods=smooth_periods
    )
    contrast = upper - lower
    if wide_window_periods > window_periods and wide_floor > 0:
        # Inside a landmark wider than the window no white stripe is in reach and the upper
        # envelope falls to the black level: the landmark would normalise to noise. A wide
        # window's white, scaled down, is a floor for it (it never lifts a normal stripe's).
        kw = cv2.getStructuringElement(cv2.MORPH_RECT, (_odd(wide_window_periods * period_px), 1))
        wide = cv2.dilate(upper, kw)
        upper = np.maximum(upper, lower + np.float32(wide_floor) * (wide - lower))
    norm = (np.asarray(image, np.float32) - lower) / np.maximum(upper - lower, 1e-6)
    return norm.astype(np.float32, copy=False), contrast
