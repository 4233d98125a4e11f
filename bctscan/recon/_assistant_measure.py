"""The measurements of one test picture for the exposure assistant, on the skin only.

Measured with the pipeline's own stages (:func:`check_picture`, the tone curve of
:func:`linear_image`, the stripe spectrum, the envelopes of :func:`bias_correct`, the Gabor
stripe area and :func:`drop_saturated`), on the torso, not the wall behind it:

* the **white level**: the 99.5th percentile of the upper stripe envelope, linear light,
  1.0 = saturation (estimated from the unclipped part when white stripes clip);
* the **saturated share**: skin pixels at full scale, and the share of the stripe area the
  pipeline would leave out for saturation;
* the **dark-stripe level**: median lower envelope, linear light;
* the **stripe contrast**: median Michelson contrast ``(U - L) / (U + L)``, linear light.

:func:`skin_ev` and :func:`skin_class` turn a measure into the skin's exposure value and
its skin-tone class.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from bctscan.errors import InputError
from bctscan.io import full_scale
from bctscan.recon._assistant_exposure import Exposure
from bctscan.recon._bias import bias_correct, envelopes
from bctscan.recon._exposure import check_picture, linear_image
from bctscan.recon._gabor import gabor_modulation, measure_stripes_locally
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._stripe_area import drop_saturated, stripe_area_masks

#: Default boundaries of the skin-tone classes on ``skin_ev`` (stops): lighter than the first
#: is "light", darker than the last "dark". Measured on the virtual rig at 1.3 m (skin tone
#: 0.15 at -1.8 EV, tone 0.5 at -2.5, tone 0.9 at -3.7); a rig with another projector,
#: aperture or distance sets its own in the store file (``class_bounds_ev``).
CLASS_BOUNDS_EV: tuple[float, float] = (-2.2, -3.1)
SKIN_CLASSES: tuple[str, str, str] = ("light", "medium", "dark")


@dataclass(frozen=True)
class CameraMeasure:
    """What one test picture shows (levels in linear light, 1.0 = saturation).

    Attributes
    ----------
    role : str
    status : {"ok", "black", "white", "blank", "no-stripes"}
        Anything but ``ok``: the picture could not be measured; ``message`` says why.
    white_level : float
        99.5th percentile of the upper stripe envelope on the skin (NaN if unknown).
    white_clipped : bool
        The white stripes clip: ``white_level`` is extrapolated from the unclipped part of
        the envelope's distribution (a log-normal through two of its quantiles) and is a
        lower bound when more than 90 % of them clip.
    saturated : float
        Share of the skin pixels at full scale.
    saturated_stripe_area : float
        Share of the stripe area the pipeline leaves out for saturation (saturated pixels and
        half a period around them, :func:`drop_saturated`).
    dark_level : float
        Median lower envelope (the dark stripes) on the skin.
    contrast : float
        Median Michelson contrast ``(U - L) / (U + L)`` on the skin.
    area_fraction : float
        Share of the picture that is skin (stripe area bright enough, :data:`SKIN_SHARE`).
    period_px : float
        Stripe period, px.
    message : str
    """

    role: str
    status: str
    white_level: float = float("nan")
    white_clipped: bool = False
    saturated: float = 0.0
    saturated_stripe_area: float = 0.0
    dark_level: float = float("nan")
    contrast: float = float("nan")
    area_fraction: float = 0.0
    period_px: float = float("nan")
    message: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The measures as a record, NaN as None.

        Returns
        -------
        dict
            JSON-ready values (the capture's and the report's records).
        """
        d = asdict(self)
        return {
            k: (
                None
                if isinstance(v, float) and not math.isfinite(v)
                else round(v, 5)
                if isinstance(v, float)
                else v
            )
            for k, v in d.items()
        }


def measure_picture(
    raw: np.ndarray, role: str, *, params: ReconstructionParams | None = None
) -> CameraMeasure:
    """Measure one test picture: white level, saturation, dark-stripe level, contrast.

    Parameters
    ----------
    raw : (M, N) uint8 / uint16 / float ndarray
        Grey picture as read (the pipeline's input).
    role : str
        ``"left"`` or ``"right"``, for messages.
    params : ReconstructionParams, optional
        The pipeline parameters (tone curve, stripe search, thresholds) the pair will be
        reconstructed with.

    Returns
    -------
    CameraMeasure
        Never raises for a bad picture: a black, white or stripe-less one comes back with
        its ``status`` and ``message``.
    """
    p = params or ReconstructionParams()
    raw = np.asarray(raw)
    if raw.ndim != 2:
        raise InputError(
            f"the {role} test picture must be a grey (M, N) image, not shape {raw.shape}"
        )
    try:
        saturated = check_picture(raw, role)
    except InputError as exc:
        text = str(exc)
        status = "black" if " is black" in text else "white" if " is white" in text else "blank"
        return CameraMeasure(
            role, status, saturated=1.0 if status == "white" else 0.0, message=text
        )
    image = np.minimum(raw.astype(np.float32) / np.float32(full_scale(raw)), np.float32(1.0))
    local = measure_stripes_locally(
        image,
        min_period_px=p.min_period_px,
        max_period_px=p.max_period_px,
        min_peak_ratio=p.min_peak_ratio,
    )
    s = local.overall
    if s.peak_ratio < p.min_peak_ratio:
        return CameraMeasure(
            role,
            "no-stripes",
            saturated=float(saturated.mean()),
            message=f"no stripes found in the {role} test picture; check that the projector "
            "shows the slide and the camera sees the subject",
        )
    period = float(p.period_px or s.period_px)
    norm, contrast = bias_correct(
        image, period, window_periods=p.bias_window_periods, smooth_periods=p.bias_smooth_periods
    )
    scales, angles = (
        local.bank(p.gabor_scales) if p.local_bank else (p.gabor_scales, (s.angle_rad,))
    )
    modulation, _ = gabor_modulation(
        norm,
        s,
        sigma_across_periods=p.gabor_sigma_across,
        sigma_along_periods=p.gabor_sigma_along,
        highpass_sigma_periods=p.highpass_sigma_periods,
        scales=scales,
        angles=angles,
    )
    strict, grown = stripe_area_masks(modulation, contrast, period, p)
    _, _, sat_area = drop_saturated(strict, grown, saturated, period)
    area = grown if grown is not None else strict
    if not area.any():
        return CameraMeasure(
            role,
            "no-stripes",
            saturated=float(saturated.mean()),
            message=f"no stripe area in the {role} test picture",
        )
    linear = linear_image(raw, p.tone_curve)
    upper, lower = envelopes(
        linear, period, window_periods=p.bias_window_periods, smooth_periods=p.bias_smooth_periods
    )
    u = upper[area]
    skin = area & (upper >= np.float32(SKIN_SHARE * float(np.percentile(u, 99.5))))
    u, lo = upper[skin], lower[skin]
    sat = float(np.count_nonzero(saturated & skin)) / float(np.count_nonzero(skin))
    white, clipped = _white_level(u)
    michelson = (u - lo) / np.maximum(u + lo, 1e-6)
    return CameraMeasure(
        role,
        "ok",
        white_level=white,
        white_clipped=clipped,
        saturated=sat,
        saturated_stripe_area=sat_area,
        dark_level=float(np.median(lo)),
        contrast=float(np.median(michelson)),
        area_fraction=float(skin.mean()),
        period_px=period,
    )


#: Upper-envelope values at or above this share of full scale count as clipped.
_CLIP = 0.97
#: The skin: stripe-area pixels whose white envelope reaches this share of the brightest
#: (leaves out a black cloth or a far wall behind the subject, whose stripes the stripe area
#: also holds).
SKIN_SHARE = 0.08
#: Where white stripes clip, the white level is extrapolated from an unclipped quantile of
#: the skin's white envelope times these ratios (stops): the brightest skin 0.75 stop above
#: the median, 2 stops above the darkest 5 % (on the virtual rig's torsos 0.6 and 1.8). An
#: over-estimate only makes the next test pair a little dark, which the one after corrects.
_TOP_OVER_MEDIAN_STOPS, _TOP_OVER_P5_STOPS = 0.75, 2.0


def _white_level(u: np.ndarray) -> tuple[float, bool]:
    """99.5th percentile of the skin's white envelope ``u``, extrapolated when clipped."""
    clipped = float(np.count_nonzero(u >= _CLIP)) / u.size
    if clipped * u.size < 1:
        return float(np.percentile(u, 99.5)), False
    if clipped < 0.45:
        est = float(np.median(u)) * 2.0**_TOP_OVER_MEDIAN_STOPS
    elif clipped < 0.9:
        est = float(np.percentile(u, 5)) * 2.0**_TOP_OVER_P5_STOPS
    else:  # nearly all the skin clips: at least this much over
        est = 8.0
    return max(est, 1.0 / _CLIP), True


def skin_ev(measure: CameraMeasure, exposure: Exposure, alpha: float) -> float:
    """The skin's white level at the reference exposure and full slide white, stops.

    ``log2`` of the share of saturation; 0 would just saturate at 1/60 s, ISO 100.

    Parameters
    ----------
    measure : CameraMeasure
        A test picture's measures.
    exposure : Exposure
        The settings it was taken with.
    alpha : float
        The slide's white level it was taken with, fraction of full white.

    Returns
    -------
    float
        Stops; NaN when the picture was not measurable or its white stripes clipped.
    """
    if measure.status != "ok" or measure.white_clipped or not math.isfinite(measure.white_level):
        return float("nan")
    return math.log2(measure.white_level) - exposure.stops - math.log2(alpha)


def skin_class(ev: float, bounds: tuple[float, float] = CLASS_BOUNDS_EV) -> str:
    """``light``, ``medium`` or ``dark`` for a skin exposure value (:func:`skin_ev`).

    Parameters
    ----------
    ev : float
        Skin exposure value, stops.
    bounds : tuple of two float
        Light above ``bounds[0]``, medium above ``bounds[1]``, else dark; stops.

    Returns
    -------
    str
        The class, ``""`` for a NaN ``ev``.
    """
    if not math.isfinite(ev):
        return ""
    return (
        SKIN_CLASSES[0]
        if ev > bounds[0]
        else SKIN_CLASSES[1]
        if ev > bounds[1]
        else SKIN_CLASSES[2]
    )
