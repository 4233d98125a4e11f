"""Which of a camera's choices means the profile's wish for a setting.

Cameras word the same setting differently (``"0.0100s"`` or ``"1/100"``, ``"Daylight"`` or
``"Fine Weather"``, ``"JPEG Fine"`` or ``"Large Fine JPEG"``): :func:`wanted_text` says the
profile's wish as text, :func:`choose` finds the camera's choice that means it, and
:func:`same_value` tells whether two values read back mean the same.
"""

from __future__ import annotations

import re

from bctscan.rig._profile import CameraSettings, parse_shutter

#: Words cameras use for each white-balance preset (compared lower-case, spaces removed).
_WB_WORDS = {
    "daylight": ("daylight", "sunny", "fineweather", "directsunlight", "sunlight"),
    "cloudy": ("cloudy", "cloud", "overcast"),
    "shade": ("shade", "shadow"),
    "tungsten": ("tungsten", "incandescent", "tungstenlight"),
    "fluorescent": ("fluorescent", "whitefluorescent", "fluorescentlamp"),
    "flash": ("flash", "speedlight"),
}

_RAW_WORDS = ("raw", "nef", "cr2", "cr3", "arw", "orf", "raf", "pef", "dng")
_OFF_WORDS = ("off", "disable", "disabled", "never", "none", "0")


def _number(text: str) -> float | None:
    m = re.search(r"\d+(?:\.\d+)?", str(text))
    return float(m.group()) if m else None


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9+]", "", str(text).lower())


def wanted_text(settings: CameraSettings, setting: str) -> str | None:
    """The profile's wish for a setting, as text.

    Parameters
    ----------
    settings : CameraSettings
        The profile's settings for one camera.
    setting : str
        Key of :data:`WIDGETS`.

    Returns
    -------
    str or None
        E.g. ``"f/8"`` for the aperture; None to keep the camera's value.
    """
    v = {
        "image_format": settings.image_format,
        "iso": settings.iso,
        "shutter": settings.shutter,
        "aperture": settings.aperture,
        "white_balance": settings.white_balance,
        "focus": settings.focus,
        "auto_power_off": settings.auto_power_off,
        "image_review": settings.image_review,
        "capture_target": settings.capture_target,
    }[setting]
    if v is None or v == "keep":
        return None
    if setting == "aperture":
        return f"f/{v:g}"
    return str(v)


def choose(setting: str, wanted: str, choices: list[str]) -> str | None:
    """The camera's choice that means ``wanted`` for ``setting``.

    Parameters
    ----------
    setting : str
        Key of :data:`WIDGETS`.
    wanted : str
        The profile's wish, as :func:`wanted_text` gives it.
    choices : list of str
        The camera's choices for the setting.

    Returns
    -------
    str or None
        The matching choice; None if none does.

    Examples
    --------
    >>> choose("shutter", "1/100", ["0.0200s", "0.0100s", "0.0050s"])
    '0.0100s'
    >>> choose("aperture", "f/8", ["f/5.6", "f/8", "f/11"])
    'f/8'
    """
    if setting == "iso":
        return next((c for c in choices if _norm(c).lstrip("iso") == str(int(float(wanted)))), None)
    if setting == "shutter":
        want = parse_shutter(wanted)
        if want is None:
            return None
        best = [(abs(s / want - 1), c) for c in choices if (s := parse_shutter(c))]
        best = [b for b in best if b[0] < 0.04]
        return min(best)[1] if best else None
    if setting == "aperture":
        want = _number(wanted)
        if want is None:
            return None
        best = [(abs(n / want - 1), c) for c in choices if (n := _number(c))]
        best = [b for b in best if b[0] < 0.03]
        return min(best)[1] if best else None
    if setting == "white_balance":
        words = _WB_WORDS.get(_norm(wanted), (_norm(wanted),))
        exact = [c for c in choices if _norm(c) in words]
        return (
            exact[0]
            if exact
            else next((c for c in choices if any(w in _norm(c) for w in words)), None)
        )
    if setting == "image_format":
        low = [(c, c.lower()) for c in choices]
        raw = [c for c, lc in low if any(w in lc for w in _RAW_WORDS)]
        if wanted == "jpeg-fine":
            fine = [c for c, lc in low if "fine" in lc and c not in raw]
            large = [
                c for c in fine if not re.search(r"\b(medium|small|m|s|s1|s2|m1|m2)\b", c.lower())
            ]
            return next(iter(large or fine), None)
        if wanted == "raw":
            only = [
                c
                for c in raw
                if not any(w in c.lower() for w in ("+", "jpeg", "fine", "basic", "normal"))
            ]
            return next(iter(only), None)
        both = [c for c in raw if "+" in c or "fine" in c.lower()]
        fine = [c for c in both if "fine" in c.lower()]
        return next(iter(fine or both), None)
    if setting == "focus":
        return next(
            (c for c in choices if _norm(c) in ("manual", "mf", "off", "manualfocus")), None
        )
    if setting in ("auto_power_off", "image_review"):
        return next((c for c in choices if _norm(c) in _OFF_WORDS), None)
    if setting == "capture_target":
        key = "ram" if wanted == "ram" else "card"
        return next((c for c in choices if key in c.lower()), None)
    raise KeyError(setting)


def same_value(setting: str, a: object, b: object) -> bool:
    """Whether two values of a setting mean the same (a shutter time or f-number within 4 / 3 %).

    Parameters
    ----------
    setting : str
        Key of :data:`bctscan.rig._settings.WIDGETS`.
    a, b : object
        Values as a camera gives or takes them (text or number); None is never the same.

    Returns
    -------
    bool
    """
    if a is None or b is None:
        return False
    if setting == "shutter":
        sa, sb = parse_shutter(str(a)), parse_shutter(str(b))
        return sa is not None and sb is not None and abs(sa / sb - 1) < 0.04
    if setting in ("aperture", "iso"):
        na, nb = _number(str(a)), _number(str(b))
        return na is not None and nb is not None and abs(na - nb) <= 0.03 * max(nb, 1e-9)
    return str(a) == str(b)
