"""The projector slide: vertical stripes with a wide black landmark stripe."""

from __future__ import annotations

import numpy as np

from bctscan.rig._profile import StripePattern


def landmark_columns(pattern: StripePattern) -> tuple[int, int]:
    """First and one-past-last slide column of the landmark stripe.

    The landmark starts on the black stripe nearest ``landmark_center`` and spans about
    ``landmark_width_periods`` periods, so it is the widest black stripe on the slide: it
    swallows ``n >= 1`` white stripes and ends where a regular black stripe ends, so it is
    ``n * period_px + black_px`` columns wide, at least ``1 + 1 / (1 - white_fraction)``
    times a regular black stripe.

    Parameters
    ----------
    pattern : StripePattern
        The slide's stripes.

    Returns
    -------
    tuple of int
        ``(start, stop)`` slide columns, projector px.
    """
    p = pattern.period_px
    centre = pattern.landmark_center * pattern.width
    k = round((centre - pattern.phase_px) / p)
    start = pattern.phase_px + k * p
    width = int(round(pattern.landmark_width_periods * p))
    # A landmark must end on a black->white edge of the regular grid to keep the count
    # honest either side of it: round the width to end where a black stripe ends.
    black = pattern.black_px
    n_full = max(1, int(round((width - black) / p)))
    return start, start + n_full * p + black


def stripe_profile(pattern: StripePattern, columns: np.ndarray) -> np.ndarray:
    """Slide intensity in [0, 1] at (possibly fractional) slide columns.

    Parameters
    ----------
    pattern : StripePattern
    columns : (...) float ndarray
        Slide column coordinates, projector px; pixel ``c`` covers ``[c, c + 1)``.

    Returns
    -------
    (...) float64 ndarray
        1 where white, 0 where black (a hard-edged profile; blur is the optics' job).
    """
    c = np.asarray(columns, dtype=np.float64)
    p = pattern.period_px
    white = np.mod(c - pattern.phase_px, p) >= pattern.black_px
    lo, hi = landmark_columns(pattern)
    white &= ~((c >= lo) & (c < hi))
    white &= (c >= 0) & (c < pattern.width)
    return white.astype(np.float64)


def render_slide(pattern: StripePattern) -> np.ndarray:
    """The slide as an image.

    Parameters
    ----------
    pattern : StripePattern
        The slide's stripes and size.

    Returns
    -------
    (height, width) uint8 ndarray
        0 for black, 255 for white.
    """
    row = stripe_profile(pattern, np.arange(pattern.width) + 0.5)
    return np.repeat((row * 255).astype(np.uint8)[None, :], pattern.height, axis=0)
