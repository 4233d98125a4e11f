"""Stage 3c — the stripe area: where the Gabor modulation says stripes are, and where not.

Two masks per image: the strict area (modulation above a threshold relative to what this
image's stripes reach) and the grown one (hysteresis near strict pixels, for the boundaries).
Saturated pixels and half a period around them are taken out of both.
"""

from __future__ import annotations

import cv2
import numpy as np

from bctscan.recon._params import ReconstructionParams


def stripe_area_masks(
    modulation: np.ndarray, contrast: np.ndarray, period_px: float, p: ReconstructionParams
) -> tuple[np.ndarray, np.ndarray | None]:
    """Stripe pixels (strict, grown): modulation above the threshold, and grown by hysteresis.

    The Gabor window straddles the torso's outline, a shadow's edge or the fold under the
    breast, so the modulation of good stripes fades within about a period of every boundary
    (most of all where the stripes are compressed, on surfaces turned away from one camera).
    Pixels above the lower threshold within ``modulation_grow_periods`` (along rows and columns:
    a square neighbourhood) of a strong pixel are kept in the grown mask (None when off),
    whose runs take their labels from the strict mask's
    (:func:`bctscan.recon._labels.inherit_slots`): counting on the grown mask itself lets a
    doubtful boundary run break the count of whole stripes.

    Parameters
    ----------
    modulation : (H, W) float32 ndarray
        The Gabor modulation.
    contrast : (H, W) float32 ndarray
        The bias correction's local contrast (unlit pixels are left out).
    period_px : float
        The stripe period, px (sets the growth distance).
    p : ReconstructionParams
        ``min_contrast``, the modulation thresholds, ``modulation_grow_periods``.

    Returns
    -------
    strict : (H, W) bool ndarray
        Modulation above the threshold on lit pixels.
    grown : (H, W) bool ndarray or None
        The strict mask grown by hysteresis (None when growing is off).
    """
    lit = contrast >= p.min_contrast
    # Relative to what this image's stripes reach: on real, textured skin and through a
    # camera's sharpening the modulation of good stripes is lower than on the virtual rig.
    thr, low = p.modulation_threshold, p.modulation_low_threshold
    sample = modulation[::4, ::4][lit[::4, ::4]]
    if sample.size:
        reach = float(np.percentile(sample, 90))
        scale = min(1.0, max(p.modulation_floor / thr, 0.5 * reach / thr))
        thr, low = thr * scale, low * scale
    strong = (modulation >= thr) & lit
    if p.modulation_grow_periods <= 0 or low >= thr:
        return strong, None
    r = max(1, int(round(p.modulation_grow_periods * period_px)))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))  # separable: fast
    near = cv2.dilate(strong.view(np.uint8), k) > 0
    return strong, strong | (near & lit & (modulation >= low))


def drop_saturated(
    valid: np.ndarray, valid_g: np.ndarray | None, saturated: np.ndarray, period_px: float
) -> tuple[np.ndarray, np.ndarray | None, float]:
    """Take saturated pixels (and half a period around them) out of the stripe area.

    Parameters
    ----------
    valid : (H, W) bool ndarray
        The strict stripe area.
    valid_g : (H, W) bool ndarray or None
        The grown stripe area, if any.
    saturated : (H, W) bool ndarray
        Saturated pixels.
    period_px : float
        Stripe period, px.

    Returns
    -------
    valid, valid_g : (H, W) bool ndarray (``valid_g`` None when it was None)
        The two masks without the saturated pixels and half a period around them.
    fraction : float
        Share of the stripe area that was saturated.
    """
    if not saturated.any():
        return valid, valid_g, 0.0
    r = max(1, int(round(0.5 * period_px)))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
    near = cv2.dilate(saturated.view(np.uint8), k) > 0
    area = valid_g if valid_g is not None else valid
    # saturated pixels touching the stripe area: clipped stripes (the flat white of a lamp or
    # a box away from the stripes does not count)
    sat_in = near & (cv2.dilate(area.view(np.uint8), k) > 0)
    frac = float(np.count_nonzero(sat_in)) / max(int(np.count_nonzero(area | sat_in)), 1)
    return valid & ~near, (valid_g & ~near) if valid_g is not None else None, frac
