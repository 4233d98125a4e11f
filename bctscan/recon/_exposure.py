"""Stage 0 — is there a picture at all, and where is it saturated; the camera's tone curve.

Blank, black, white and fully saturated images are refused with a message that names the
image and the likely cause. Saturation is judged where it matters: a clipped white stripe
moves its edges (the half-way level is no longer half-way), so saturated pixels are taken
out of the stripe area, and a pair is refused only when a large share of the *stripe area*
-- the subject, not a lamp or a white box behind it -- is saturated.
"""

from __future__ import annotations

from typing import Literal, cast

import numpy as np

from bctscan.errors import InputError
from bctscan.io import full_scale  # one definition for reading and reconstruction

ToneCurve = Literal["srgb", "gamma2.2", "linear"]


def check_picture(a: np.ndarray, name: str) -> np.ndarray:
    """Refuse an image with nothing to measure; return its saturated-pixel mask.

    Parameters
    ----------
    a : (M, N) uint8 / uint16 / float ndarray
        Grey image as read.
    name : str
        ``"left"`` or ``"right"``, for the message.

    Returns
    -------
    (M, N) bool ndarray
        Pixels at full scale.

    Raises
    ------
    InputError
        Black, white, fully saturated or uniform (blank) image.
    """
    top = full_scale(a)
    sub = np.asarray(a[::4, ::4], np.float32) / np.float32(top)
    lo, hi = (float(v) for v in np.percentile(sub, [1, 99]))
    saturated = a >= (top if a.dtype.kind in "ui" else 1.0)
    sat_frac = float(np.count_nonzero(saturated)) / saturated.size
    if hi < 0.02:
        raise InputError(
            f"the {name} image is black (99% of its pixels are below 2% of full scale); check "
            "that the projector is on, the lens cap is off and the exposure is not far too short"
        )
    if sat_frac > 0.9 or lo > 0.98:
        raise InputError(
            f"the {name} image is white ({100 * sat_frac:.0f}% of its pixels are saturated); "
            "lower the exposure (shutter, ISO or aperture) or the projector brightness and "
            "capture again"
        )
    if hi - lo < 0.02:
        raise InputError(
            f"the {name} image is blank (uniform grey around {100 * 0.5 * (lo + hi):.0f}% of full "
            "scale, no stripes); check that the projector shows the stripe slide and the camera "
            "sees it"
        )
    return saturated


def linearise(image: np.ndarray, curve: ToneCurve) -> np.ndarray:
    """Undo the camera's tone curve: encoded values in [0, 1] to linear light in [0, 1].

    Edges are located at the half-way level between the local black and white; that is the
    projector's edge for a symmetric blur only in linear light (in gamma-encoded values the
    crossing moves towards the dark side by an amount that grows with the blur, and the two
    cameras blur differently).

    Parameters
    ----------
    image : (M, N) float32 ndarray, [0, 1]
    curve : {"srgb", "gamma2.2", "linear"}
        ``"srgb"`` (IEC 61966-2-1, what DSLR JPEGs use), a pure 2.2 power, or already linear
        (e.g. 16-bit TIFFs converted from raw).

    Returns
    -------
    (M, N) float32 ndarray
    """
    x = np.clip(np.asarray(image, np.float32), 0.0, 1.0)
    if curve == "linear":
        return x
    if curve == "gamma2.2":
        return np.power(x, np.float32(2.2))
    if curve == "srgb":
        lut_n = 4096
        grid = np.linspace(0.0, 1.0, lut_n, dtype=np.float64)
        lin = np.where(grid <= 0.04045, grid / 12.92, ((grid + 0.055) / 1.055) ** 2.4).astype(
            np.float32
        )
        return np.interp(x, grid.astype(np.float32), lin).astype(np.float32)
    raise ValueError(f"unknown tone curve {curve!r}")


def linear_image(raw: np.ndarray, curve: ToneCurve) -> np.ndarray:
    """Raw camera values (uint8 / uint16 / float) to linear light, float32 in [0, 1].

    Integer images go through a look-up table (one entry per code value, scaled to the
    image's full scale: 12-bit data in a 16-bit file reaches 1.0 at 4095).

    Parameters
    ----------
    raw : ndarray
        The picture as read (uint8, uint16 or float in [0, 1]).
    curve : ToneCurve
        The camera's tone curve (``"srgb"``, ``"gamma2.2"`` or ``"linear"``), undone here.

    Returns
    -------
    float32 ndarray
        Linear light, same shape.
    """
    top = full_scale(raw)
    if raw.dtype in (np.uint8, np.uint16):
        n = 256 if raw.dtype == np.uint8 else 65536
        codes = np.minimum(np.arange(n, dtype=np.float32) / np.float32(top), 1.0)
        lut = linearise(codes, curve)
        return cast(np.ndarray, lut[raw])
    return linearise(np.asarray(raw, np.float32), curve)
