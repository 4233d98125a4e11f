"""The side photograph: the torso segmented and its anterior edge per row, sub-pixel.

The segmentation: Otsu on the smoothed image, the largest component, holes filled.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from bctscan.assess._side_camera import SideCamera
from bctscan.assess._silhouette import Profile
from bctscan.errors import InputError


def segment_side_image(
    image: ArrayLike,
    *,
    threshold: float | None = None,
    coarse_sigma: float = 3.0,
    sigma: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Segment the torso in a side photograph (coarse, pixel-level mask).

    The image is smoothed enough to wash out projected stripes (``coarse_sigma`` px), then
    split by a three-class Otsu (background | dim skin | lit skin): the torso is everything
    on the far side of the threshold next to the background class, the background being the
    class that fills the image border. The largest connected part, holes filled.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array_like
        The side photograph, grey or colour, any integer or float range.
    threshold : float, optional
        The torso/background threshold in [0, 1]; default the three-class Otsu's.
    coarse_sigma : float
        Gaussian smoothing for the segmentation, px.
    sigma : float
        Gaussian smoothing of the returned grey image, px (0: none).

    Returns
    -------
    mask : (H, W) bool
        The torso.
    g : (H, W) float32
        The lightly smoothed (``sigma``) grey image in [0, 1], for sub-pixel refinement.
    threshold : float
        The threshold used, in [0, 1].
    bright : bool
        True when the torso is brighter than the background.
    """
    from scipy import ndimage
    from skimage.filters import threshold_multiotsu

    from bctscan.io import to_float01

    img = np.asarray(image)
    if img.ndim == 3:
        img = to_float01(img).mean(axis=2)
    if img.ndim != 2 or min(img.shape) < 8:
        raise InputError(
            f"side image must be a 2D (grey) or colour image, got shape {np.asarray(image).shape}"
        )
    f = to_float01(img)
    if float(np.ptp(f)) < 1e-3:
        raise InputError("side image is blank (no contrast); no torso to segment")
    coarse = ndimage.gaussian_filter(f, coarse_sigma)
    g = ndimage.gaussian_filter(f, sigma) if sigma > 0 else f
    if threshold is not None:
        lo = hi = float(threshold)
    else:
        try:
            lo, hi = (float(x) for x in cast(Any, threshold_multiotsu)(coarse, classes=3))
        except ValueError:
            raise InputError("side image has too few grey levels to segment the torso") from None
    border = np.concatenate([coarse[0], coarse[-1], coarse[:, 0], coarse[:, -1]])
    bright = bool(np.mean(border > lo) <= 0.5)
    thr = lo if bright else hi
    mask = coarse > thr if bright else coarse < thr
    lab, n = ndimage.label(mask)
    if n == 0:
        raise InputError("no torso found in the side image")
    sizes = np.bincount(lab.ravel())
    sizes[0] = 0
    mask = ndimage.binary_fill_holes(lab == sizes.argmax())
    return mask, g.astype(np.float32), thr, bright


def image_profile(
    image: ArrayLike,
    camera: SideCamera,
    sign: int,
    *,
    threshold: float | None = None,
    sigma: float = 1.0,
    window: int = 10,
) -> Profile:
    """Anterior silhouette edge from a side photograph, sub-pixel, per integer image row.

    The coarse edge of :func:`segment_side_image` is refined on each row where the lightly
    smoothed intensity crosses halfway between the local background (outside the edge) and
    the skin just inside the edge -- the skin's own level, so a dark projected stripe
    touching the edge does not pull the edge inwards. Three passes (the later ones re-read
    the skin level just inside the previous estimate).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array_like
        The side photograph.
    camera : SideCamera
        The side camera (its distortion, if any, is undone on the edge points).
    sign : int
        +1 when the torso's front is at larger columns, else -1
        (:func:`~bctscan.assess._side_camera.anterior_sign`).
    threshold : float, optional
        Passed to :func:`segment_side_image`.
    sigma : float
        Smoothing of the grey image the edge is refined on, px.
    window : int
        Half-width of the search around the coarse edge, px.

    Returns
    -------
    Profile
        The edge column per row (``points`` NaN, ``on_boundary`` None).
    """
    mask, g, _, bright = segment_side_image(image, threshold=threshold, sigma=sigma)
    pol = 1.0 if bright else -1.0
    gp = g * pol  # torso brighter in gp
    h, w = mask.shape
    rows = np.flatnonzero(mask.any(axis=1))
    m = mask[rows]
    # the last torso column (front at larger columns), else the first
    c0 = w - 1 - np.argmax(m[:, ::-1], axis=1) if sign > 0 else np.argmax(m, axis=1)
    inside = (c0 + sign >= 0) & (c0 + sign < w)  # an edge at the image border is no edge
    rows, c0 = rows[inside], c0[inside]

    def sample(cols: ArrayLike) -> np.ndarray:
        cols = np.asarray(cols)
        ci = np.clip(cols, 0, w - 1)
        return np.where(
            (cols >= 0) & (cols < w), gp[rows[:, None] if cols.ndim == 2 else rows, ci], np.nan
        )

    off_out = np.arange(4, window + 1)
    bg = np.nanmedian(sample(c0[:, None] + sign * off_out[None, :]), axis=1)
    edge = c0.astype(np.float64)
    off_in = np.arange(1, 2 * window + 1)
    for it in range(3):
        ref = np.round(edge).astype(np.int64)
        if it == 0:  # the coarse edge lies outside (smoothing): take the bright skin nearby
            skin = np.nanpercentile(sample(ref[:, None] - sign * off_in[None, :]), 90, axis=1)
        else:  # then the skin's own level just inside the edge found
            skin = np.nanmedian(sample(ref[:, None] - sign * np.array([2, 3])[None, :]), axis=1)
        level = 0.5 * (bg + skin)
        steps = np.arange(window, -window - 1, -1)  # outside -> inside
        cols = ref[:, None] + sign * steps[None, :]
        vals = sample(cols)
        up = vals >= level[:, None]
        first = np.argmax(up, axis=1)  # first column at/above the level, walking inwards
        found = up.any(axis=1) & (first > 0) & (skin - bg > 0.02)
        r = np.arange(len(rows))
        j = np.clip(first, 1, len(steps) - 1)
        v_out, v_in = vals[r, j - 1], vals[r, j]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.clip((level - v_out) / (v_in - v_out), 0.0, 1.0)
        new = cols[r, j - 1] - sign * t
        ok = found & np.isfinite(new) & (np.abs(new - c0) <= 2 * window)
        edge = np.where(ok, new, edge)
    u = edge
    v = rows.astype(np.float64)
    if camera.D is not None:
        import cv2

        pts = np.stack([u, v], axis=1).reshape(-1, 1, 2)
        und = cv2.undistortPoints(pts, camera.K, camera.D, P=camera.K).reshape(-1, 2)
        order = np.argsort(und[:, 1])
        rows_i = np.arange(int(np.ceil(und[order[0], 1])), int(np.floor(und[order[-1], 1])) + 1)
        u = np.interp(rows_i, und[order, 1], und[order, 0])
        rows = rows_i
    return Profile(
        rows=np.asarray(rows, dtype=np.int64), u=u, points=np.full((len(rows), 3), np.nan)
    )
