"""Stage 3 — stripe spectrum, Gabor filter tuned to it, and the stripe mask.

The stripe frequency and orientation are *measured* from the image's own spectrum (the peak of
the sinc that a periodic rectangle signal makes, as in the paper's Figure 4), never hard-coded:
rigs, distances and resolutions differ. The Gabor filter (a Gaussian in the Fourier domain
centred on that peak) then keeps only the stripe band; its magnitude is the local stripe
*modulation* (1 for an ideal black/white square wave after bias correction), thresholded into
the map of where stripes are. Because the filter is narrow-band, its response is computed on
a small crop of the spectrum (the band around the peak), i.e. directly on a grid decimated by
about half a period, and interpolated back: same numbers, a fraction of the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
import scipy.fft as sfft

from bctscan.recon._highpass import highpass_transfer


@dataclass(frozen=True)
class StripeSpectrum:
    """The dominant stripe wave measured from an image.

    Attributes
    ----------
    period_px : float
        Stripe period (one black + one white stripe) across the stripes, px.
    angle_rad : float
        Direction of the wave vector (across the stripes) from the column axis, towards +rows;
        0 for vertical stripes.
    peak_ratio : float
        Energy concentration at the peak: power in the 3x3 bins around it over 9 times the
        mean power in the searched band. ~2 for noise, hundreds for a stripe image.
    """

    period_px: float
    angle_rad: float
    peak_ratio: float

    @property
    def frequency(self) -> float:
        """Cycles per pixel.

        Returns
        -------
        float
            ``1 / period_px``.
        """
        return 1.0 / self.period_px


def measure_stripes(
    image: np.ndarray, *, min_period_px: float = 5.0, max_period_px: float = 120.0, crop: int = 512
) -> StripeSpectrum:
    """Measure the stripe period and orientation from the spectrum of a central crop.

    Pictures of rooms and bodies (outlines, shading, the edge of a lit wall) put most of their
    power at the lowest frequencies, falling about as 1/f^2, while the stripes make a peak. So
    the peak is searched in the spectrum weighted by f^2 (in which that background is flat), it
    must be a peak along its own direction (at least twice the power at 0.6x its frequency: an
    outline's ridge falls monotonically), and the fundamental is taken where the weighting
    would favour an odd harmonic of sharp stripes (at 3x the frequency a square wave has 1/9
    of the power, the same weighted).

    Parameters
    ----------
    image : (M, N) float ndarray
    min_period_px, max_period_px : float
        Search range for the period, px.
    crop : int
        Side of the central square analysed (Hann-windowed), px.

    Returns
    -------
    StripeSpectrum
        ``peak_ratio`` 0 when the strongest feature is not a stripe peak.
    """
    img = np.asarray(image, dtype=np.float32)
    m, n = img.shape
    s = int(min(crop, m, n))
    r0, c0 = (m - s) // 2, (n - s) // 2
    win = np.hanning(s).astype(np.float32)
    a = img[r0 : r0 + s, c0 : c0 + s]
    a = (a - a.mean()) * win[:, None] * win[None, :]
    p = np.abs(sfft.rfft2(a)) ** 2
    fy = sfft.fftfreq(s)[:, None]
    fx = sfft.rfftfreq(s)[None, :]
    fr = np.hypot(fx, fy)
    band = (fr >= 1.0 / max_period_px) & (fr <= 1.0 / min_period_px) & (fx >= np.abs(fy))
    if not band.any():
        return StripeSpectrum(float("nan"), 0.0, 0.0)
    pb = np.where(band, p * fr * fr, 0.0)
    if not np.isfinite(pb).all() or pb.max() <= 0.0:  # a uniform image: no wave at all
        return StripeSpectrum(float("nan"), 0.0, 0.0)
    iy: Any
    ix: Any
    iy, ix = np.unravel_index(int(np.argmax(pb)), pb.shape)
    ky0 = float(fy[iy, 0] * s)  # signed row bin

    def local_max(ky: float, kx: float) -> tuple[int, int]:
        """The strongest (unweighted) bin within one bin of (ky, kx)."""
        best, at = -1.0, (int(round(ky)) % s, int(round(kx)))
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                y, x = (int(round(ky)) + dy) % s, int(round(kx)) + dx
                if 0 <= x < p.shape[1] and band[y, x] and p[y, x] > best:
                    best, at = float(p[y, x]), (y, x)
        return at

    def radial_peak(y: int, x: int) -> bool:
        ky = fy[y, 0] * s
        return cast(bool, p[y, x] >= 2.0 * p[int(round(0.6 * ky)) % s, int(round(0.6 * x))])

    for div in (3, 2):  # the fundamental under a harmonic
        y, x = local_max(ky0 / div, ix / div)
        if band[y, x] and p[y, x] > 2.0 * p[iy, ix] and radial_peak(y, x):
            iy, ix = y, x
            break

    def _refine(lm: float, l0: float, lp: float) -> float:
        den = lm - 2 * l0 + lp
        return 0.0 if den >= 0 else float(np.clip(0.5 * (lm - lp) / den, -0.5, 0.5))

    lp = np.log(p + 1e-30)
    dx = _refine(lp[iy, ix - 1], lp[iy, ix], lp[iy, ix + 1]) if 0 < ix < p.shape[1] - 1 else 0.0
    dy = _refine(lp[(iy - 1) % s, ix], lp[iy, ix], lp[(iy + 1) % s, ix])
    kx = (ix + dx) / s
    ky = (fy[iy, 0] * s + dy) / s
    f = float(np.hypot(kx, ky))
    ys = [(iy + d) % s for d in (-1, 0, 1)]
    xs = [x for x in (ix - 1, ix, ix + 1) if 0 <= x < p.shape[1]]
    peak = float(p[np.ix_(ys, xs)].sum()) / (len(ys) * len(xs))
    ratio = peak / max(float(p[band].mean()), 1e-30) if radial_peak(iy, ix) else 0.0
    return StripeSpectrum(period_px=1.0 / f, angle_rad=float(np.arctan2(ky, kx)), peak_ratio=ratio)


@dataclass(frozen=True)
class LocalStripes:
    """Stripe period and orientation measured tile by tile.

    Attributes
    ----------
    overall : StripeSpectrum
        The median over the striped tiles (weighted by how clear each tile's peak is); its
        ``peak_ratio`` is the clearest tile's.
    periods, angles : (T,) float64 ndarray
        Period (px) and angle (rad) of each striped tile.
    """

    overall: StripeSpectrum
    periods: np.ndarray
    angles: np.ndarray

    def bank(
        self, base_scales: tuple[float, ...], *, angle_step_deg: float = 6.0, max_angles: int = 5
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Frequency scales and angles of a Gabor bank that covers the tiles.

        The base scales, widened to the periods of the tiles within 5x of the overall one,
        and the overall angle plus steps of ``angle_step_deg`` out to the tiles' 10th and
        90th percentile angles.

        Parameters
        ----------
        base_scales : tuple of float
            Multiples of the overall frequency always in the bank.
        angle_step_deg : float
            Step between the bank's angles, degrees.
        max_angles : int
            At most this many angles.

        Returns
        -------
        scales : tuple of float
            Multiples of the overall frequency.
        angles : tuple of float
            Angles, rad.
        """
        P = self.overall.period_px
        sc = set(base_scales)
        # the tiles within 5x of the overall period either way (a tile on the torso's
        # outline or on a shadow edge can show a spurious long "period"); the angles of the
        # central 80% of them
        near = (self.periods >= P / 5.0) & (self.periods <= 5.0 * P)
        per, ang = self.periods[near], self.angles[near]
        if per.size:
            p_lo, p_hi = float(per.min()), float(per.max())
            lo, hi = P / float(p_hi), P / float(p_lo)
            s = min(base_scales)
            while s / 1.4 >= lo * 0.9 and s > 0.2:
                s /= 1.4
                sc.add(round(s, 3))
            s = max(base_scales)
            while s * 1.4 <= hi * 1.1 and s < 8:
                s *= 1.4
                sc.add(round(s, 3))
        a0 = self.overall.angle_rad
        angles = [a0]
        if ang.size:
            step = np.radians(angle_step_deg)
            a_lo, a_hi = np.percentile(ang, [10, 90])
            k_lo = int(np.floor((a_lo - a0) / step + 0.5))
            k_hi = int(np.ceil((a_hi - a0) / step - 0.5))
            ks = [k for k in range(k_lo, k_hi + 1) if k != 0]
            ks = sorted(ks, key=abs)[: max_angles - 1]
            angles += [a0 + k * step for k in ks]
        return tuple(sorted(sc)), tuple(angles)


def measure_stripes_locally(
    image: np.ndarray,
    *,
    min_period_px: float = 5.0,
    max_period_px: float = 120.0,
    tile: int = 384,
    min_peak_ratio: float = 8.0,
) -> LocalStripes:
    """Measure the stripes in overlapping tiles, not only at the centre.

    A breast turning away triples the period; a rolled projector tilts every stripe.

    Parameters
    ----------
    image : (M, N) float ndarray
    min_period_px, max_period_px : float
        Search range for the period, px.
    tile : int
        Tile side, px (tiles overlap by half); smaller images use one tile.
    min_peak_ratio : float
        Tiles whose spectral peak is weaker than this are not striped.

    Returns
    -------
    LocalStripes
        ``overall.period_px`` is NaN when no tile is striped.
    """
    img = np.asarray(image, dtype=np.float32)
    m, n = img.shape
    t = int(min(tile, m, n))
    found = []
    for r0 in range(0, max(1, m - t + 1), max(1, t // 2)):
        for c0 in range(0, max(1, n - t + 1), max(1, t // 2)):
            s = measure_stripes(
                img[r0 : r0 + t, c0 : c0 + t],
                min_period_px=min_period_px,
                max_period_px=max_period_px,
                crop=t,
            )
            if np.isfinite(s.period_px) and s.peak_ratio >= min_peak_ratio:
                found.append(s)
    if not found:
        centre = measure_stripes(img, min_period_px=min_period_px, max_period_px=max_period_px)
        return LocalStripes(centre, np.zeros(0), np.zeros(0))
    per = np.array([s.period_px for s in found])
    ang = np.array([s.angle_rad for s in found])
    w = np.log(np.array([s.peak_ratio for s in found]))

    def wmedian(v: np.ndarray) -> float:
        o = np.argsort(v)
        c = np.cumsum(w[o])
        return float(v[o][np.searchsorted(c, 0.5 * c[-1])])

    overall = StripeSpectrum(wmedian(per), wmedian(ang), float(max(s.peak_ratio for s in found)))
    return LocalStripes(overall, per, ang)


def gabor_transfer(
    fy: np.ndarray,
    fx: np.ndarray,
    stripes: StripeSpectrum,
    sigma_across_px: float,
    sigma_along_px: float,
) -> np.ndarray:
    """One-sided Gabor transfer function (peak 1 at the stripe wave vector).

    Parameters
    ----------
    fy, fx : float ndarray
        Frequencies, cycles per pixel (broadcast against each other).
    stripes : StripeSpectrum
        The stripes' period and angle.
    sigma_across_px, sigma_along_px : float
        The Gaussian window's sigma across and along the stripes, px.

    Returns
    -------
    float ndarray
        The transfer function on the broadcast grid.
    """
    c, s = np.cos(stripes.angle_rad), np.sin(stripes.angle_rad)
    fu = fx * c + fy * s
    fv = -fx * s + fy * c
    return cast(
        np.ndarray,
        np.exp(
            -2.0
            * np.pi**2
            * (sigma_across_px**2 * (fu - stripes.frequency) ** 2 + sigma_along_px**2 * fv**2)
        ),
    )


def _band_grid(
    shape: tuple[int, int], f_hi: float, fy_ext: float, spec_width: int
) -> tuple[int, int]:
    m, n = shape
    nx = min(spec_width, sfft.next_fast_len(int(np.ceil(min(f_hi, 0.5) * n)) + 2))
    ny = min(m, sfft.next_fast_len(2 * int(np.ceil(min(fy_ext, 0.5) * m)) + 3))
    return ny, nx


def _band_response(
    spec: np.ndarray,
    shape: tuple[int, int],
    grid: tuple[int, int],
    stripes: StripeSpectrum,
    sa: float,
    sl: float,
    hp_sigma: float,
    workers: int,
) -> np.ndarray:
    """|Gabor response| on a decimated ``grid`` (ny, nx) covering the filter's band.

    The spectrum is cropped to the band and inverse-transformed on the small grid: exactly the
    full-resolution response sampled every ``n / nx`` columns and ``m / ny`` rows (sample ``i``
    at pixel ``(i + .5) * scale - .5``, cv2.resize's convention).
    """
    m, n = shape
    ny, nx = grid
    ky_idx = np.concatenate([np.arange(0, (ny + 1) // 2), np.arange(-(ny // 2), 0)])
    sub = spec[ky_idx % m, :nx]
    fy = (ky_idx / m)[:, None]
    fx = (np.arange(nx) / n)[None, :]
    g = gabor_transfer(fy, fx, stripes, sa, sl).astype(np.float32)
    g *= (1.0 - np.exp(-2.0 * np.pi**2 * hp_sigma**2 * (fx * fx + fy * fy))).astype(np.float32)
    sxs, sys_ = n / nx, m / ny
    # separable sub-pixel shift of the sampling grid
    shift = np.exp(2j * np.pi * fx * (0.5 * sxs - 0.5)).astype(np.complex64) * np.exp(
        2j * np.pi * fy * (0.5 * sys_ - 0.5)
    ).astype(np.complex64)
    small = sfft.ifft2(sub * (g * shift), workers=workers)
    small *= np.float32((ny * nx) / (m * n))
    return cast(np.ndarray, np.abs(small).astype(np.float32))


def gabor_modulation(
    image: np.ndarray,
    stripes: StripeSpectrum,
    *,
    sigma_across_periods: float = 0.6,
    sigma_along_periods: float = 1.5,
    highpass_sigma_periods: float = 1.0,
    scales: tuple[float, ...] = (0.7, 1.0, 1.4, 2.0),
    workers: int = 1,
    spectrum: np.ndarray | None = None,
    full: bool = False,
    angles: tuple[float, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Gabor filter (on the high-passed image) tuned to ``stripes``.

    Parameters
    ----------
    image : (M, N) float32 ndarray
        Normally the bias-corrected image (stripes 0..1).
    stripes : StripeSpectrum
    sigma_across_periods, sigma_along_periods : float
        Gaussian envelope of the filter across / along the stripes, in periods.
    highpass_sigma_periods : float
        Stage 2's low-pass sigma (periods); the filter acts on the high-passed image.
    scales : tuple of float
        Frequencies of a small filter bank, as multiples of the measured one (steep surfaces
        compress the stripes: 2 = half the period); the modulation is the bank's maximum.
    workers : int
        Threads for the FFTs.
    spectrum : complex ndarray, optional
        ``scipy.fft.rfft2(image)`` if already computed.
    full : bool
        Also return the full-resolution complex response of the tuned (scale 1) filter, for
        debug images (slower).
    angles : tuple of float, optional
        Orientations of the bank (rad); default the measured one only. Stripes tilted
        differently in parts of the image (a rolled projector, bending on the breast) need more.

    Returns
    -------
    modulation : (M, N) float32 ndarray
        ``pi * |response|``: 1 for an ideal 0/1 square wave at the tuned frequency, ~0 where
        there are no stripes.
    response : (M, N) complex64 ndarray or None
        The complex Gabor response (only if ``full``); its real part is the band-passed signal.
    """
    img = np.asarray(image, dtype=np.float32)
    m, n = img.shape
    P = stripes.period_px
    spec = sfft.rfft2(img, workers=workers) if spectrum is None else spectrum
    hp = highpass_sigma_periods * P
    # One small grid wide enough for the whole bank.
    angles = (stripes.angle_rad,) if not angles else tuple(angles)
    f_hi = fy_ext = 0.0
    for sc in scales:
        f = sc / P
        ext = 4.3 / (2 * np.pi * min(sigma_across_periods * P / sc, sigma_along_periods * P))
        for a in angles:
            f_hi = max(f_hi, f * abs(np.cos(a)) + ext)
            fy_ext = max(fy_ext, f * abs(np.sin(a)) + ext)
    grid = _band_grid((m, n), f_hi, fy_ext, spec.shape[1])
    small: Any = None
    for sc in scales:
        for a in angles:
            st = StripeSpectrum(P / sc, a, stripes.peak_ratio)
            r = _band_response(
                spec,
                (m, n),
                grid,
                st,
                sigma_across_periods * st.period_px,
                sigma_along_periods * P,
                hp,
                workers,
            )
            small = r if small is None else np.maximum(small, r)
    modulation = cv2.resize(small * np.float32(np.pi), (n, m), interpolation=cv2.INTER_LINEAR)
    response = None
    if full:
        sa, sl = sigma_across_periods * P, sigma_along_periods * P
        full_spec = np.zeros((m, n), np.complex64)
        fyf = sfft.fftfreq(m)[:, None]
        fxf = sfft.rfftfreq(n)[None, :]
        full_spec[:, : spec.shape[1]] = (
            spec * gabor_transfer(fyf, fxf, stripes, sa, sl) * highpass_transfer((m, n), hp)
        )
        response = (sfft.ifft2(full_spec, workers=workers) * 2.0).astype(np.complex64)
    return modulation, response


def stripe_mask(
    normalised: np.ndarray,
    modulation: np.ndarray,
    *,
    threshold: float = 0.3,
    smooth_px: float = 1.2,
) -> tuple[np.ndarray, np.ndarray]:
    """Threshold to the stripe mask.

    Parameters
    ----------
    normalised : (M, N) float32 ndarray
        Bias-corrected image.
    modulation : (M, N) float32 ndarray
        Gabor modulation (:func:`gabor_modulation`).
    threshold : float
        Minimum modulation of a stripe pixel.
    smooth_px : float
        Gaussian sigma applied to ``normalised`` before the 0.5 threshold (topology only).

    Returns
    -------
    white : (M, N) bool ndarray
        Pixels on a white (lit) stripe where stripes are present.
    valid : (M, N) bool ndarray
        Pixels where stripes are present (modulation above threshold).
    """
    valid = modulation >= threshold
    sm = cv2.GaussianBlur(normalised, (0, 0), smooth_px) if smooth_px > 0 else normalised
    return (sm > 0.5) & valid, valid
