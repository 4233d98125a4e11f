"""Camera exposure settings for the exposure assistant.

The shutter times and ISO values a DSLR offers in 1/3-stop steps, one camera's
:class:`Exposure`, the :class:`ExposureLimits` the assistant keeps within, and
:func:`realise`, which rounds a wanted exposure to the settings a camera can take.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from bctscan.errors import InputError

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

    def as_dict(self) -> dict[str, Any]:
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
