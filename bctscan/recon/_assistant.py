"""The exposure and slide-intensity assistant: test shots until the stripes are right.

Test shots until the stripes on the skin are bright, unclipped and contrasted. Per camera
a test pair is measured on the skin (:func:`measure_picture`, in
``_assistant_measure``); :func:`plan_exposure` (``_assistant_plan``) proposes each
camera's shutter time and ISO (:class:`Exposure`, ``_assistant_exposure``) and the slide's
white level.

:func:`run_assistant` drives a rig (anything with ``capture(slide)`` returning frames with
``decode()``): shoot, measure, propose, apply on cameras that accept remote settings
(``exposure()`` and ``set_exposure(shutter_s, iso)``, returning what the camera accepted),
until both cameras are within the targets or the shot budget is spent.
:class:`SkinToneStore` (``_assistant_store``) remembers per patient the skin-tone class and
the settings that worked. This module and its parts import nothing of ``bctscan.rig``: the
rig is passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from bctscan.errors import DeviceError, InputError
from bctscan.recon._assistant_exposure import (
    ISO_STEPS,
    REFERENCE_ISO,
    REFERENCE_SHUTTER_S,
    SHUTTER_STEPS_S,
    Exposure,
    ExposureLimits,
    realise,
)
from bctscan.recon._assistant_measure import (
    CLASS_BOUNDS_EV,
    SKIN_CLASSES,
    SKIN_SHARE,
    CameraMeasure,
    measure_picture,
    skin_class,
    skin_ev,
)
from bctscan.recon._assistant_plan import (
    CameraPlan,
    ExposurePlan,
    ExposureTargets,
    plan_exposure,
    scaled_slide,
)
from bctscan.recon._assistant_store import SkinToneStore
from bctscan.recon._params import ReconstructionParams

__all__ = [
    "CLASS_BOUNDS_EV",
    "ISO_STEPS",
    "REFERENCE_ISO",
    "REFERENCE_SHUTTER_S",
    "SHUTTER_STEPS_S",
    "SKIN_CLASSES",
    "SKIN_SHARE",
    "AssistantResult",
    "CameraMeasure",
    "CameraPlan",
    "Exposure",
    "ExposureLimits",
    "ExposurePlan",
    "ExposureTargets",
    "ShotRecord",
    "SkinToneStore",
    "accepts_settings",
    "camera_exposure",
    "measure_picture",
    "plan_exposure",
    "realise",
    "run_assistant",
    "scaled_slide",
    "skin_class",
    "skin_ev",
]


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

    def as_dict(self) -> dict[str, Any]:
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

    def as_dict(self) -> dict[str, Any]:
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


#: A camera's exposure as it reports it: (shutter time s, ISO); None where it cannot tell.
_Reading = tuple[float, float] | None
#: ``(get, set)`` of one camera's exposure (``get`` None where it cannot report its own).
_Control = tuple[Callable[[], _Reading] | None, Callable[[float, float], _Reading]]


class _Frame(Protocol):
    """A delivered picture (:class:`bctscan.rig.Frame`)."""

    def decode(self, *, grey: bool = ...) -> np.ndarray: ...


class _Pair(Protocol):
    """A stereo shot (:class:`bctscan.rig.StereoShot`)."""

    @property
    def left(self) -> _Frame: ...

    @property
    def right(self) -> _Frame: ...


class _Rig(Protocol):
    """What :func:`run_assistant` shoots with (:class:`bctscan.rig.Rig` is one)."""

    def capture(self, slide: np.ndarray) -> _Pair: ...


def _control(camera: object) -> _Control | None:
    """``(get, set)`` of a camera's exposure, or None where it takes no remote settings.

    A camera offers ``exposure() -> (shutter_s, iso)`` and ``set_exposure(shutter_s, iso) ->
    (shutter_s, iso)`` (what it accepted, read back); the virtual rig's cameras do.
    """
    setter = getattr(camera, "set_exposure", None)
    if callable(setter):
        return getattr(camera, "exposure", None), setter
    return None


def camera_exposure(camera: object, fallback: Exposure) -> Exposure:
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


def accepts_settings(camera: object) -> bool:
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


def _set(camera: object, role: str, e: Exposure) -> Exposure:
    try:
        ctl = _control(camera)
        if ctl is None:
            raise TypeError("it takes no remote exposure settings")
        got = ctl[1](e.shutter_s, e.iso)
    except DeviceError:
        raise
    except Exception as exc:
        raise DeviceError(
            f"the {role} camera refused shutter {e.shutter_text} s, ISO {e.iso:g}: {exc}"
        ) from exc
    return Exposure(float(got[0]), float(got[1])) if got is not None else e


def run_assistant(
    rig: _Rig,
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
    controls: Mapping[str, object] | None = None,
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


def _black(rig: object) -> None:
    proj = getattr(rig, "projector", None)
    if proj is not None and callable(getattr(proj, "black", None)):
        proj.black()
