"""The exposure and slide-intensity assistant: test shots until the stripes are right.

Test shots until the stripes on the skin are bright, unclipped and contrasted.

Per camera a test pair is measured with the pipeline's own stages (:func:`check_picture`,
the tone curve of :func:`linear_image`, the stripe spectrum, the envelopes of
:func:`bias_correct`, the Gabor stripe area and :func:`drop_saturated`), on the skin
only -- the torso, not the wall behind it:

* the **white level**: the 99.5th percentile of the upper stripe envelope, linear light,
  1.0 = saturation (estimated from the unclipped part when white stripes clip);
* the **saturated share**: skin pixels at full scale, and the share of the stripe area the
  pipeline would leave out for saturation;
* the **dark-stripe level**: median lower envelope, linear light;
* the **stripe contrast**: median Michelson contrast ``(U - L) / (U + L)``, linear light.

The proposal moves each camera's exposure (shutter time, then ISO, in the usual 1/3-stop
steps, within :class:`ExposureLimits`) by the stops that bring its white level to
:attr:`ExposureTargets.white_level`. Only when a camera cannot go darker does the slide's
white level ``alpha`` (the intensity scaling factor of Vanegas et al.'s structured-light breast
scanner, slide white ``= 255 alpha``) come down: it dims the projector's light but not the
room's, so it lowers the stripe contrast, and exposure is used first. ``alpha`` is shared by
both cameras (one projector): a camera brighter than the other keeps its own exposure.

:func:`run_assistant` drives a rig (anything with ``capture(slide)`` returning frames with
``decode()``): shoot, measure, propose, apply on cameras that accept remote settings
(``exposure()`` and ``set_exposure(shutter_s, iso)``, returning what the camera accepted),
until both cameras are within the targets or the shot budget is spent.
:class:`SkinToneStore` remembers per patient the skin-tone class and the settings that worked.
This module imports nothing of ``bctscan.rig``: the rig is passed in.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from bctscan.errors import DeviceError, InputError
from bctscan.recon._bias import bias_correct, envelopes
from bctscan.recon._exposure import check_picture, full_scale, linear_image
from bctscan.recon._gabor import gabor_modulation, measure_stripes_locally
from bctscan.recon._params import ReconstructionParams
from bctscan.recon._stripe_area import drop_saturated, stripe_area_masks

#: Shutter times a DSLR offers in 1/3-stop steps, s (nominal values, as cameras label them).
SHUTTER_STEPS_S: tuple[float, ...] = tuple(
    1.0 / d
    for d in (
        8000,
        6400,
        5000,
        4000,
        3200,
        2500,
        2000,
        1600,
        1250,
        1000,
        800,
        640,
        500,
        400,
        320,
        250,
        200,
        160,
        125,
        100,
        80,
        60,
        50,
        40,
        30,
        25,
        20,
        15,
        13,
        10,
        8,
        6,
        5,
        4,
    )
) + (0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
#: ISO values in 1/3-stop steps.
ISO_STEPS: tuple[int, ...] = (
    50,
    64,
    80,
    100,
    125,
    160,
    200,
    250,
    320,
    400,
    500,
    640,
    800,
    1000,
    1250,
    1600,
    2000,
    2500,
    3200,
    4000,
    5000,
    6400,
    8000,
    10000,
    12800,
)
#: Reference exposure of the skin's exposure value :attr:`CameraMeasure` ``skin_ev``.
REFERENCE_SHUTTER_S, REFERENCE_ISO = 1.0 / 60.0, 100
#: Default boundaries of the skin-tone classes on ``skin_ev`` (stops): lighter than the first
#: is "light", darker than the last "dark". Measured on the virtual rig at 1.3 m (skin tone
#: 0.15 at -1.8 EV, tone 0.5 at -2.5, tone 0.9 at -3.7); a rig with another projector,
#: aperture or distance sets its own in the store file (``class_bounds_ev``).
CLASS_BOUNDS_EV: tuple[float, float] = (-2.2, -3.1)
SKIN_CLASSES: tuple[str, str, str] = ("light", "medium", "dark")


def _fraction_text(t: float) -> str:
    return f"1/{round(1.0 / t):d}" if t < 0.3 else f"{t:g}"


@dataclass(frozen=True)
class Exposure:
    """One camera's exposure settings.

    Attributes
    ----------
    shutter_s : float
        Shutter time, s.
    iso : float
        Sensitivity, ISO.
    """

    shutter_s: float
    iso: float

    @property
    def stops(self) -> float:
        """Exposure relative to :data:`REFERENCE_SHUTTER_S` at :data:`REFERENCE_ISO`, stops.

        Returns
        -------
        float
        """
        return math.log2(self.shutter_s / REFERENCE_SHUTTER_S) + math.log2(self.iso / REFERENCE_ISO)

    @property
    def shutter_text(self) -> str:
        """The shutter time as cameras write it (``"1/125"``).

        Returns
        -------
        str
        """
        return _fraction_text(self.shutter_s)

    def as_dict(self) -> dict:
        """The settings as a record.

        Returns
        -------
        dict
            ``shutter`` (text), ``shutter_s`` (s), ``iso`` (int) and ``stops``.
        """
        return {
            "shutter": self.shutter_text,
            "shutter_s": self.shutter_s,
            "iso": int(round(self.iso)),
            "stops": round(self.stops, 3),
        }


@dataclass(frozen=True)
class ExposureLimits:
    """What the assistant may set.

    Attributes
    ----------
    shutter_min_s : float
        Shortest shutter time, s: a focal-plane shutter faster than about 1/125 s shows a
        video projector's refresh as bands.
    shutter_max_s : float
        Longest shutter time, s: breathing moves the chest about 1 mm in 50 ms.
    iso_min, iso_max : float
        Sensitivity range (higher ISO: more noise on the dark stripes).
    alpha_min : float
        Lowest slide white level (fraction of full white): below it the stripes drown in the
        room light.
    """

    shutter_min_s: float = 1.0 / 125.0
    shutter_max_s: float = 1.0 / 30.0
    iso_min: float = 100
    iso_max: float = 1600
    alpha_min: float = 0.2

    def __post_init__(self) -> None:
        if not (0 < self.shutter_min_s <= self.shutter_max_s):
            raise InputError(
                "exposure limits: shutter range "
                f"{self.shutter_min_s:g}-{self.shutter_max_s:g} s is empty"
            )
        if not (0 < self.iso_min <= self.iso_max):
            raise InputError(
                f"exposure limits: ISO range {self.iso_min:g}-{self.iso_max:g} is empty"
            )
        if not (0 < self.alpha_min <= 1):
            raise InputError(f"exposure limits: alpha_min {self.alpha_min:g} must lie in (0, 1]")

    def shutters(self) -> list[float]:
        """The camera shutter steps within the limits (1/3 stop apart).

        Returns
        -------
        list of float
            Shutter times, s, ascending.
        """
        return [
            t
            for t in SHUTTER_STEPS_S
            if self.shutter_min_s * 0.97 <= t <= self.shutter_max_s * 1.03
        ]

    def isos(self) -> list[float]:
        """The ISO steps within the limits (1/3 stop apart).

        Returns
        -------
        list of float
            ISO values, ascending.
        """
        return [float(i) for i in ISO_STEPS if self.iso_min * 0.97 <= i <= self.iso_max * 1.03]

    @property
    def darkest(self) -> Exposure:
        """The least exposure allowed: shortest shutter time, lowest ISO.

        Returns
        -------
        Exposure
        """
        return Exposure(min(self.shutters()), min(self.isos()))

    @property
    def brightest(self) -> Exposure:
        """The most exposure allowed: longest shutter time, highest ISO.

        Returns
        -------
        Exposure
        """
        return Exposure(max(self.shutters()), max(self.isos()))


@dataclass(frozen=True)
class ExposureTargets:
    """When a test pair is good enough.

    Attributes
    ----------
    white_level : float
        Aim for the stripe white level (99.5th percentile of the upper envelope on the skin,
        linear light, 1.0 = saturation): about half a stop of headroom.
    below_stops, above_stops : float
        A camera whose white level is within ``below_stops`` under or ``above_stops`` over the
        aim, stops, needs no change.
    max_saturated : float
        Share of skin pixels that may be at full scale (0: none).
    min_contrast : float
        Median Michelson stripe contrast below which the report warns (room light too bright).
    """

    white_level: float = 0.70
    below_stops: float = 0.75
    above_stops: float = 0.3
    max_saturated: float = 0.0
    min_contrast: float = 0.5

    def __post_init__(self) -> None:
        if not (0.05 <= self.white_level < 1.0):
            raise InputError(
                f"exposure target white level {self.white_level:g} must lie in [0.05, 1)"
            )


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

    def as_dict(self) -> dict:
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


@dataclass(frozen=True)
class CameraPlan:
    """The proposal for one camera.

    Attributes
    ----------
    role : str
    current, proposed : Exposure
    change_stops : float
        ``proposed.stops - current.stops`` (what the operator turns the dials by).
    off_stops : float
        How far the white level is from the aim in this shot, stops (+: too bright).
    ok : bool
        This camera's picture meets the targets.
    notes : list of str
    """

    role: str
    current: Exposure
    proposed: Exposure
    change_stops: float
    off_stops: float
    ok: bool
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """The camera's plan as a record.

        Returns
        -------
        dict
            JSON-ready values (the capture's and the report's records).
        """
        return {
            "role": self.role,
            "current": self.current.as_dict(),
            "proposed": self.proposed.as_dict(),
            "change_stops": round(self.change_stops, 3),
            "off_stops": None if not math.isfinite(self.off_stops) else round(self.off_stops, 3),
            "ok": self.ok,
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class ExposurePlan:
    """The proposal for the pair: per-camera exposure and the slide's white level.

    Attributes
    ----------
    cameras : dict of str -> CameraPlan
    alpha, alpha_proposed : float
        Slide white level of this shot and the proposed one, fraction of full white.
    done : bool
        Both cameras meet the targets: the test pair is good, keep these settings.
    reachable : bool
        False when a camera would need more than the limits allow (the notes say which).
    notes : list of str
    """

    cameras: dict[str, CameraPlan]
    alpha: float
    alpha_proposed: float
    done: bool
    reachable: bool = True
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """The plan as a record.

        Returns
        -------
        dict
            JSON-ready values (the capture's and the report's records).
        """
        return {
            "done": self.done,
            "reachable": self.reachable,
            "alpha": round(self.alpha, 4),
            "alpha_proposed": round(self.alpha_proposed, 4),
            "cameras": {k: v.as_dict() for k, v in self.cameras.items()},
            "notes": list(self.notes),
        }


def _nearest_log(values: list[float], x: float) -> float:
    return min(values, key=lambda v: abs(math.log(v) - math.log(x)))


def realise(stops: float, limits: ExposureLimits) -> Exposure:
    """The camera settings nearest to an exposure of ``stops`` (see :attr:`Exposure.stops`).

    The lowest ISO with a shutter time within the limits, a higher ISO only beyond the
    longest shutter time; clamped to the limits, in 1/3-stop steps.

    Parameters
    ----------
    stops : float
        Wanted exposure relative to the reference, stops.
    limits : ExposureLimits
        Shutter and ISO ranges allowed.

    Returns
    -------
    Exposure
    """
    want = REFERENCE_SHUTTER_S * 2.0**stops * REFERENCE_ISO  # shutter_s * iso
    isos, shutters = limits.isos(), limits.shutters()
    iso = min(isos)
    t = want / iso
    if t > max(shutters):
        t = max(shutters)
        iso = _nearest_log(isos, min(max(want / t, min(isos)), max(isos)))
    return Exposure(_nearest_log(shutters, min(max(t, min(shutters)), max(shutters))), iso)


def plan_exposure(
    measures: dict[str, CameraMeasure],
    current: dict[str, Exposure],
    alpha: float = 1.0,
    *,
    limits: ExposureLimits | None = None,
    targets: ExposureTargets | None = None,
) -> ExposurePlan:
    """Propose each camera's exposure and the slide's white level from one test pair.

    Parameters
    ----------
    measures : dict of role -> CameraMeasure
    current : dict of role -> Exposure
        The settings the test pair was taken with.
    alpha : float
        The slide white level it was taken with, (0, 1].
    limits : ExposureLimits, optional
    targets : ExposureTargets, optional

    Returns
    -------
    ExposurePlan
    """
    limits = limits or ExposureLimits()
    targets = targets or ExposureTargets()
    if not (0 < alpha <= 1):
        raise InputError(f"slide white level alpha {alpha:g} must lie in (0, 1]")
    lo_ev, hi_ev = limits.darkest.stops, limits.brightest.stops
    want: dict[str, float] = {}  # wanted effective exposure (camera stops + log2 alpha)
    off: dict[str, float] = {}
    ok: dict[str, bool] = {}
    notes: dict[str, list[str]] = {r: [] for r in measures}
    for role, m in measures.items():
        eff = current[role].stops + math.log2(alpha)
        if m.status == "black":
            off[role], ok[role] = -4.0, False
            notes[role].append("the picture is black: 4 stops more light")
        elif m.status == "white":
            off[role], ok[role] = 4.0, False
            notes[role].append("the picture is white: 4 stops less light")
        elif m.status != "ok":
            raise InputError(m.message or f"the {role} test picture cannot be measured")
        else:
            off[role] = math.log2(m.white_level / targets.white_level)
            within = -targets.below_stops <= off[role] <= targets.above_stops
            ok[role] = within and m.saturated <= targets.max_saturated
            if m.saturated > targets.max_saturated:
                notes[role].append(f"{100 * m.saturated:.2f}% of the skin is saturated")
                off[role] = max(off[role], 0.5)  # clipped: darker in any case
            if m.contrast < targets.min_contrast and not m.saturated:  # clipping flattens it too
                notes[role].append(
                    f"stripe contrast {m.contrast:.2f} is low (dark stripes at "
                    f"{100 * m.dark_level:.1f}% of full scale): dim the room light"
                )
        want[role] = eff if ok[role] else eff - off[role]
    # alpha comes down only as far as a camera that cannot go darker needs
    new_alpha = 1.0
    for role in measures:
        new_alpha = min(new_alpha, 2.0 ** (want[role] - lo_ev))
    reachable = True
    plan_notes: list[str] = []
    if new_alpha < limits.alpha_min:
        reachable = False
        plan_notes.append(
            f"even at {limits.darkest.shutter_text} s, ISO {limits.darkest.iso:g} and the slide at "
            f"{100 * limits.alpha_min:.0f}% white the pictures are too bright: close the aperture "
            "or move the projector back"
        )
        new_alpha = limits.alpha_min
    plans = {}
    for role in measures:
        target_stops = want[role] - math.log2(new_alpha)
        if target_stops > hi_ev + 1e-6:
            reachable = False
            notes[role].append(
                f"needs {target_stops - hi_ev:.1f} stops more than "
                f"{limits.brightest.shutter_text} s at ISO {limits.brightest.iso:g}: "
                "open the aperture or bring the projector closer"
            )
        prop = (
            current[role]
            if ok[role] and abs(new_alpha - alpha) < 1e-9
            else realise(target_stops, limits)
        )
        plans[role] = CameraPlan(
            role,
            current[role],
            prop,
            prop.stops - current[role].stops,
            off[role],
            ok[role],
            notes[role],
        )
    done = all(ok.values())
    if done:
        new_alpha = alpha
        plans = {r: replace(p, proposed=p.current, change_stops=0.0) for r, p in plans.items()}
    else:
        # the 1/3-stop rounding of the cameras' settings, taken up by the slide where it can be
        fine = min(2.0 ** (want[r] - plans[r].proposed.stops) for r in plans)
        if new_alpha < 1.0:
            new_alpha = min(1.0, max(limits.alpha_min, fine))
    return ExposurePlan(plans, alpha, float(new_alpha), done, reachable, plan_notes)


def scaled_slide(slide: np.ndarray, alpha: float, *, projector_gamma: float = 1.0) -> np.ndarray:
    """The slide with its white level scaled: white ``255 * alpha ** (1 / projector_gamma)``.

    Parameters
    ----------
    slide : (H, W) or (H, W, 3) uint8 ndarray
    alpha : float, (0, 1]
        White level, as a fraction of the projector's full white light.
    projector_gamma : float
        The projector's tone curve (light ~ value ** gamma): 1 for the virtual projector, about
        2.2 for a video projector fed an sRGB signal.

    Returns
    -------
    ndarray, uint8, same shape
    """
    if not (0 < alpha <= 1):
        raise InputError(f"slide white level alpha {alpha:g} must lie in (0, 1]")
    if alpha == 1.0:
        return np.asarray(slide)
    level = alpha ** (1.0 / projector_gamma)
    return np.rint(np.asarray(slide, np.float32) * np.float32(level)).astype(np.uint8)


# --------------------------------------------------------------------------- the loop ----
@dataclass(frozen=True)
class ShotRecord:
    """One test pair: the settings it was taken with, what it showed, what was proposed.

    Attributes
    ----------
    number : int
        1 for the first test pair.
    exposures : dict of role -> Exposure
        What the cameras reported (read back) for this pair.
    alpha : float
    measures : dict of role -> CameraMeasure
    plan : ExposurePlan
    """

    number: int
    exposures: dict[str, Exposure]
    alpha: float
    measures: dict[str, CameraMeasure]
    plan: ExposurePlan

    def as_dict(self) -> dict:
        """The shot as a record.

        Returns
        -------
        dict
            JSON-ready values (the capture's and the report's records).
        """
        return {
            "shot": self.number,
            "alpha": round(self.alpha, 4),
            "exposures": {k: v.as_dict() for k, v in self.exposures.items()},
            "measures": {k: v.as_dict() for k, v in self.measures.items()},
            "plan": self.plan.as_dict(),
        }


@dataclass(frozen=True)
class AssistantResult:
    """What the assistant did.

    Attributes
    ----------
    shots : list of ShotRecord
    converged : bool
        The last test pair meets the targets (``pair`` is good to reconstruct).
    applied : bool
        The settings were set on the cameras (False: a proposal for the operator).
    exposures : dict of role -> Exposure
        The settings to use from now on (the last shot's when converged, else the proposal).
    alpha : float
        The slide white level to use from now on.
    skin_ev : float
        Exposure-normalised skin brightness of the last measurable shot, stops (see
        :func:`skin_ev`); NaN if none.
    skin_class : str
        ``light``, ``medium`` or ``dark`` (``""`` if unknown).
    pair : tuple of two ndarrays or None
        The last test pair's grey pictures (left, right).
    """

    shots: list[ShotRecord]
    converged: bool
    applied: bool
    exposures: dict[str, Exposure]
    alpha: float
    skin_ev: float = float("nan")
    skin_class: str = ""
    pair: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def as_dict(self) -> dict:
        """The result as a record (without the test pair's pictures).

        Returns
        -------
        dict
            JSON-ready values (the capture's and the report's records).
        """
        return {
            "converged": self.converged,
            "applied": self.applied,
            "shots_used": len(self.shots),
            "exposures": {k: v.as_dict() for k, v in self.exposures.items()},
            "alpha": round(self.alpha, 4),
            "skin_ev": None if not math.isfinite(self.skin_ev) else round(self.skin_ev, 3),
            "skin_class": self.skin_class,
            "shots": [s.as_dict() for s in self.shots],
        }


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


def _control(camera):
    """``(get, set)`` of a camera's exposure, or None where it takes no remote settings.

    A camera offers ``exposure() -> (shutter_s, iso)`` and ``set_exposure(shutter_s, iso) ->
    (shutter_s, iso)`` (what it accepted, read back); the virtual rig's cameras do.
    """
    if callable(getattr(camera, "set_exposure", None)):
        return getattr(camera, "exposure", None), camera.set_exposure
    return None


def camera_exposure(camera, fallback: Exposure) -> Exposure:
    """The camera's current exposure, if it can tell, else ``fallback``.

    Parameters
    ----------
    camera : Camera
        A rig camera.
    fallback : Exposure
        What to assume when the camera cannot tell.

    Returns
    -------
    Exposure
    """
    ctl = _control(camera)
    got = ctl[0]() if ctl is not None and callable(ctl[0]) else None
    return Exposure(float(got[0]), float(got[1])) if got is not None else fallback


def accepts_settings(camera) -> bool:
    """Whether the camera takes exposure settings remotely (see :func:`_control`).

    Parameters
    ----------
    camera : Camera
        A rig camera.

    Returns
    -------
    bool
    """
    return _control(camera) is not None


def _set(camera, role: str, e: Exposure) -> Exposure:
    try:
        got = _control(camera)[1](e.shutter_s, e.iso)
    except DeviceError:
        raise
    except Exception as exc:
        raise DeviceError(
            f"the {role} camera refused shutter {e.shutter_text} s, ISO {e.iso:g}: {exc}"
        ) from exc
    return Exposure(float(got[0]), float(got[1])) if got is not None else e


def run_assistant(
    rig,
    slide: np.ndarray,
    *,
    apply: bool = True,
    max_shots: int = 3,
    start: tuple[dict[str, Exposure], float] | None = None,
    fallback: dict[str, Exposure] | None = None,
    params: ReconstructionParams | None = None,
    limits: ExposureLimits | None = None,
    targets: ExposureTargets | None = None,
    projector_gamma: float = 1.0,
    class_bounds: tuple[float, float] = CLASS_BOUNDS_EV,
    controls: dict | None = None,
    progress: Callable[[ShotRecord], None] | None = None,
) -> AssistantResult:
    """Take test pairs until both cameras are well exposed, or ``max_shots`` are spent.

    Parameters
    ----------
    rig : Rig-like
        ``rig.left``, ``rig.right`` (cameras), ``rig.projector`` (with ``black()``) and
        ``rig.capture(slide)`` returning frames with ``decode(grey=True)``.
    slide : (H, W) uint8 ndarray
        The stripe slide at full white (``bctscan.rig.render_slide(profile.pattern)``).
    apply : bool
        Set the proposed exposure on cameras that accept remote settings and the slide's
        white level on the projector, and shoot again. False (or a camera without remote
        settings): one test pair and a proposal.
    max_shots : int
        Test pairs at most (>= 1).
    start : (dict of role -> Exposure, alpha), optional
        Settings to begin with (a patient's remembered ones, :meth:`SkinToneStore.start`).
    fallback : dict of role -> Exposure, optional
        The settings of cameras that cannot report theirs (the rig profile's); default
        1/60 s, ISO 200.
    params : ReconstructionParams, optional
        The pipeline's parameters (tone curve, stripe search).
    limits, targets : optional
    projector_gamma : float
        See :func:`scaled_slide`.
    class_bounds : (float, float)
        Skin-tone class boundaries, stops (:func:`skin_class`).
    controls : dict of role -> object, optional
        What sets each camera's exposure instead of the camera itself (an object with
        ``exposure()`` and ``set_exposure(shutter_s, iso)``; e.g. an adapter over a DSLR's
        settings and read-back).
    progress : callable, optional
        Called with each :class:`ShotRecord` as it is measured.

    Returns
    -------
    AssistantResult

    Raises
    ------
    DeviceError
        A device failed, or refused a setting (the message names it).
    InputError
        ``max_shots`` < 1, or a picture that cannot be measured for another reason than its
        exposure.
    """
    if max_shots < 1:
        raise InputError(f"--max-shots must be at least 1, not {max_shots}")
    limits = limits or ExposureLimits()
    roles = ("left", "right")
    cams = {r: (controls or {}).get(r) or getattr(rig, r) for r in roles}
    fb = fallback or {}
    exposures = {r: camera_exposure(cams[r], fb.get(r, Exposure(1.0 / 60.0, 200))) for r in roles}
    remote = apply and all(accepts_settings(cams[r]) for r in roles)
    alpha = 1.0
    if start is not None:
        alpha = float(start[1])
        if remote:
            exposures = {r: _set(cams[r], r, start[0][r]) for r in roles}
    shots: list[ShotRecord] = []
    pair = None
    for n in range(1, max_shots + 1):
        shot = rig.capture(scaled_slide(slide, alpha, projector_gamma=projector_gamma))
        _black(rig)
        frames = {"left": shot.left, "right": shot.right}
        pictures = {r: frames[r].decode(grey=True) for r in roles}
        pair = (pictures["left"], pictures["right"])
        measures = {r: measure_picture(pictures[r], r, params=params) for r in roles}
        plan = plan_exposure(measures, exposures, alpha, limits=limits, targets=targets)
        t = ShotRecord(n, dict(exposures), alpha, measures, plan)
        shots.append(t)
        if progress is not None:
            progress(t)
        if plan.done or not remote or n == max_shots or not plan.reachable and _same(plan):
            break
        exposures = {r: _set(cams[r], r, plan.cameras[r].proposed) for r in roles}
        alpha = plan.alpha_proposed
    last = shots[-1]
    converged = last.plan.done
    final = last.exposures if converged else {r: p.proposed for r, p in last.plan.cameras.items()}
    final_alpha = last.alpha if converged else last.plan.alpha_proposed
    evs = [skin_ev(s.measures[r], s.exposures[r], s.alpha) for s in reversed(shots) for r in roles]
    evs = [e for e in evs if math.isfinite(e)]
    ev = float(np.mean(evs[:2])) if evs else float("nan")
    return AssistantResult(
        shots, converged, remote, final, float(final_alpha), ev, skin_class(ev, class_bounds), pair
    )


def _same(plan: ExposurePlan) -> bool:
    return (
        all(abs(p.change_stops) < 1e-9 for p in plan.cameras.values())
        and abs(plan.alpha_proposed - plan.alpha) < 1e-9
    )


def _black(rig) -> None:
    proj = getattr(rig, "projector", None)
    if proj is not None and callable(getattr(proj, "black", None)):
        proj.black()


# --------------------------------------------------------------------------- the store ---
class SkinToneStore:
    """Per patient, the skin-tone class and the settings that gave a good test pair.

    A JSON file, by default beside the rig profile (``<profile>.exposure.json``)::

        {"schema_version": 1,
         "class_bounds_ev": [-1.0, -2.3],
         "patients": {"P-001": {"skin_class": "dark", "skin_ev": -3.1, "alpha": 1.0,
                                "exposures": {"left": {"shutter_s": 0.0333, "iso": 400}, ...},
                                "updated": "2026-12-20T14:02:11Z"}},
         "classes": {"dark": {... the last good settings of any patient of that class ...}}}

    Parameters
    ----------
    path : path
        The file; it need not exist yet.
    """

    SCHEMA_VERSION = 1

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.data = {
            "schema_version": self.SCHEMA_VERSION,
            "class_bounds_ev": list(CLASS_BOUNDS_EV),
            "patients": {},
            "classes": {},
        }
        if self.path.exists():
            try:
                loaded = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(
                    f"skin-tone store {self.path} is not readable JSON: {exc}"
                ) from exc
            if not isinstance(loaded, dict) or loaded.get("schema_version") != self.SCHEMA_VERSION:
                raise InputError(
                    f"skin-tone store {self.path} is not a schema {self.SCHEMA_VERSION} store"
                )
            self.data.update(loaded)

    @staticmethod
    def beside(profile_path: str | Path) -> SkinToneStore:
        """The store beside a rig profile file: ``rig.json`` -> ``rig.exposure.json``.

        Parameters
        ----------
        profile_path : str or Path
            The rig profile file.

        Returns
        -------
        SkinToneStore
        """
        p = Path(profile_path)
        return SkinToneStore(p.with_name(p.stem + ".exposure.json"))

    @property
    def class_bounds(self) -> tuple[float, float]:
        """The skin-class bounds in use (see :func:`skin_class`), stops.

        Returns
        -------
        tuple of two float
        """
        b = self.data.get("class_bounds_ev", CLASS_BOUNDS_EV)
        return float(b[0]), float(b[1])

    def remember(self, patient: str, result: AssistantResult) -> bool:
        """Keep a converged result's class and settings for ``patient`` (and its class).

        Parameters
        ----------
        patient : str
            Patient ID; ``""`` keeps the class's settings only.
        result : AssistantResult
            What the assistant did.

        Returns
        -------
        bool
            False (nothing kept) when the result did not converge or has no class.
        """
        if not result.converged or not result.skin_class:
            return False
        entry = {
            "skin_class": result.skin_class,
            "skin_ev": round(result.skin_ev, 3),
            "alpha": result.alpha,
            "exposures": {
                r: {"shutter_s": e.shutter_s, "iso": e.iso} for r, e in result.exposures.items()
            },
            "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        if patient:
            self.data["patients"][str(patient)] = entry
        self.data["classes"][result.skin_class] = {k: v for k, v in entry.items() if k != "skin_ev"}
        self.save()
        return True

    def patient_class(self, patient: str) -> str:
        """The remembered class of ``patient`` ("" if unknown).

        Parameters
        ----------
        patient : str
            Patient ID.

        Returns
        -------
        str
        """
        return self.data["patients"].get(str(patient), {}).get("skin_class", "")

    def start(
        self, patient: str | None = None, skin_class: str | None = None
    ) -> tuple[dict[str, Exposure], float] | None:
        """Settings to begin the test shots with.

        The patient's own, else those last good for their (or the given) skin class.

        Parameters
        ----------
        patient : str, optional
            Patient ID.
        skin_class : str, optional
            Skin class to fall back on when the patient has no settings kept.

        Returns
        -------
        tuple of (dict of role -> Exposure, float) or None
            Per-camera exposures and the slide white level; None when nothing is known.
        """
        entry = self.data["patients"].get(str(patient)) if patient else None
        if entry is None:
            cls = skin_class or (self.patient_class(patient) if patient else "")
            entry = self.data["classes"].get(cls) if cls else None
        if entry is None:
            return None
        ex = {
            r: Exposure(float(v["shutter_s"]), float(v["iso"]))
            for r, v in entry["exposures"].items()
        }
        return ex, float(entry["alpha"])

    def save(self) -> None:
        """Write the store (through a temporary file beside it, replaced in one step)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.data, indent=2, sort_keys=True))
        tmp.replace(self.path)
