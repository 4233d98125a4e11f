"""The exposure assistant's advice: from one test pair's measures to the next settings.

The proposal moves each camera's exposure (shutter time, then ISO, in the usual 1/3-stop
steps, within :class:`ExposureLimits`) by the stops that bring its white level to
:attr:`ExposureTargets.white_level`. Only when a camera cannot go darker does the slide's
white level ``alpha`` (the intensity scaling factor of Vanegas et al.'s structured-light breast
scanner, slide white ``= 255 alpha``) come down: it dims the projector's light but not the
room's, so it lowers the stripe contrast, and exposure is used first. ``alpha`` is shared by
both cameras (one projector): a camera brighter than the other keeps its own exposure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from bctscan.errors import InputError
from bctscan.recon._assistant_exposure import Exposure, ExposureLimits, realise
from bctscan.recon._assistant_measure import CameraMeasure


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

    def as_dict(self) -> dict[str, Any]:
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

    def as_dict(self) -> dict[str, Any]:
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
    scaled: np.ndarray = np.rint(np.asarray(slide, np.float32) * np.float32(level))
    return scaled.astype(np.uint8)
