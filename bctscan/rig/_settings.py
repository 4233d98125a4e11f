"""Setting and reading back the camera settings a scan depends on, through gphoto2 widgets.

libgphoto2 names a setting differently on Nikon, Canon and Sony bodies (``imagequality`` vs
``imageformat``, ``f-number`` vs ``aperture``); :data:`WIDGETS` lists, per setting, the names
tried in order. A body offering none of them is reported as lacking the setting, never
silently skipped. After setting, every value is read back from the camera: the report says
what the camera actually accepted, which is what the capture records.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from bctscan.rig._faults import DISCONNECTED, GP_ERROR_TIMEOUT, camera_error, is_busy
from bctscan.rig._profile import CameraSettings
from bctscan.rig._setting_choices import choose, same_value, wanted_text

#: Candidate gphoto2 config names per setting, tried in order (Nikon, Canon, Sony and the
#: generic PTP driver use these). Extend a tuple when a body reports another name.
WIDGETS: dict[str, tuple[str, ...]] = {
    "image_format": ("imagequality", "imageformat", "imagequality2", "imageformatsd"),
    "iso": ("iso", "isospeed", "iso2"),
    "shutter": ("shutterspeed", "shutterspeed2", "eosshutterspeed"),
    "aperture": ("f-number", "aperture", "fnumber"),
    "white_balance": ("whitebalance", "whitebalance2"),
    "focus": ("focusmode", "focusmode2", "afmode", "autofocus"),
    "auto_power_off": ("autopoweroff", "autoofftime", "autoofftimer", "autopoweroffdelay"),
    "image_review": ("imagereview", "reviewtime", "autoreview", "imagereviewtime"),
    "capture_target": ("capturetarget",),
}

#: Order in reports.
SETTINGS = tuple(WIDGETS)

#: How each setting is named to the operator.
LABELS = {
    "image_format": "image format",
    "iso": "ISO",
    "shutter": "shutter time",
    "aperture": "aperture",
    "white_balance": "white balance",
    "focus": "focus mode",
    "auto_power_off": "auto power off",
    "image_review": "image review",
    "capture_target": "capture target",
}

#: How each wish is said to the operator (where it differs from the profile's word).
_SAY = {
    "jpeg-fine": "JPEG fine",
    "disable": "off",
    "ram": "the computer (internal RAM)",
    "card": "the memory card",
}

#: A ``set`` that answers "busy" is retried this often, this far apart (s).
BUSY_RETRIES, BUSY_WAIT_S = 3, 0.3


@dataclass(frozen=True)
class SettingResult:
    """What happened to one setting on one camera.

    Attributes
    ----------
    setting : str
        Key of :data:`WIDGETS` (``"iso"``, ``"shutter"``, ...).
    wanted : str or None
        What the profile asked for, as text; None to keep the camera's value.
    widget : str or None
        The gphoto2 config name used; None when the model has none of the candidates.
    value : str or None
        The value read back from the camera after setting (what it accepted).
    status : str
        ``"set"`` (accepted and read back equal), ``"kept"`` (left as it was), ``"missing"``
        (this model lacks the setting), ``"read-only"``, ``"no-match"`` (no choice on the
        camera matches), ``"refused"`` (the camera rejected the change), ``"differs"`` (set,
        but it reads back another value).
    note : str
        One plain sentence for the operator where the status is not ``set``/``kept``.
    """

    setting: str
    wanted: str | None
    widget: str | None
    value: str | None
    status: str
    note: str = ""

    @property
    def ok(self) -> bool:
        """True for ``set``, ``kept`` and ``missing`` (a lacking setting is not a problem).

        Returns
        -------
        bool
        """
        return self.status in ("set", "kept", "missing")


@dataclass
class SettingsReport:
    """The scan settings of one camera after :func:`apply_settings` (or as read)."""

    role: str
    model: str
    serial: str
    results: list[SettingResult] = field(default_factory=list)

    def value(self, setting: str) -> str | None:
        """The value the camera reports for a setting.

        Parameters
        ----------
        setting : str
            Key of :data:`WIDGETS`.

        Returns
        -------
        str or None
            None if the camera lacks it.
        """
        r = next((r for r in self.results if r.setting == setting), None)
        return r.value if r else None

    def problems(self) -> list[str]:
        """One line per setting the camera did not take as asked.

        Returns
        -------
        list of str
            Each naming the camera's role and saying what happened.
        """
        return [f"{self.role} camera: {r.note}" for r in self.results if not r.ok]

    def lacking(self) -> list[str]:
        """Settings this model does not expose over USB.

        Returns
        -------
        list of str
            Keys of :data:`WIDGETS`.
        """
        return [r.setting for r in self.results if r.status == "missing"]

    def as_dict(self) -> dict:
        """JSON form (recorded with every frame).

        Returns
        -------
        dict
            ``role``, ``model``, ``serial`` and ``settings``: setting -> its result's fields.
        """
        return {
            "role": self.role,
            "model": self.model,
            "serial": self.serial,
            "settings": {
                r.setting: {k: v for k, v in asdict(r).items() if k != "setting"}
                for r in self.results
            },
        }


class _Gp:
    """The few widget constants used here, from the gphoto2 module."""

    def __init__(self, gp) -> None:
        self.gp = gp
        self.choice_types = (gp.GP_WIDGET_RADIO, gp.GP_WIDGET_MENU)
        self.toggle, self.range = gp.GP_WIDGET_TOGGLE, gp.GP_WIDGET_RANGE


def _find(gp, config, names):
    for name in names:
        try:
            return name, config.get_child_by_name(name)
        except gp.GPhoto2Error:  # GP_ERROR_BAD_PARAMETERS: not on this model
            continue
    return None, None


def _target_value(g: _Gp, setting: str, wanted: str, widget):
    """What to write into ``widget`` for ``wanted`` (None: nothing matches)."""
    t = widget.get_type()
    if t in g.choice_types:
        choices = [widget.get_choice(i) for i in range(widget.count_choices())]
        return choose(setting, wanted, choices), choices
    if t == g.toggle and setting in ("auto_power_off", "image_review", "focus"):
        return 0, [0, 1]  # off: no auto power off, no review, no autofocus
    if t == g.range and setting == "auto_power_off":
        lo, hi, _ = widget.get_range()
        return hi, [lo, hi]  # the longest delay the body allows
    if t == g.range and setting in ("iso", "aperture"):
        return float(wanted.lstrip("f/")), list(widget.get_range()[:2])
    return None, []


def _fatal(exc) -> bool:
    code = getattr(exc, "code", None)
    return code in DISCONNECTED or code == GP_ERROR_TIMEOUT


def read_settings(
    camera, gp, *, role: str, model: str = "", serial: str = "", port=None
) -> SettingsReport:
    """The current value of each scan setting on ``camera`` (a ``gphoto2.Camera``), unchanged.

    Parameters
    ----------
    camera : gphoto2.Camera
        An initialised camera.
    gp : module
        The ``gphoto2`` module.
    role, model, serial, port : str
        For the report and the messages.

    Returns
    -------
    SettingsReport
        One :class:`SettingResult` per entry of :data:`SETTINGS`.

    Raises
    ------
    CameraFault
        If the camera stops answering (disconnected, time-out).
    """
    return apply_settings(camera, gp, None, role=role, model=model, serial=serial, port=port)


def apply_settings(
    camera,
    gp,
    settings: CameraSettings | None,
    *,
    role: str,
    model: str = "",
    serial: str = "",
    port=None,
) -> SettingsReport:
    """Set each scan setting on ``camera`` and read it back.

    Parameters
    ----------
    camera : gphoto2.Camera
        An initialised camera (or anything with ``get_config``, ``set_single_config``,
        ``get_single_config``).
    gp : module
        The ``gphoto2`` module.
    settings : CameraSettings or None
        What to set; None only reads.
    role, model, serial, port : str
        For the report and the messages.

    Returns
    -------
    SettingsReport
        One :class:`SettingResult` per entry of :data:`SETTINGS`.

    Raises
    ------
    CameraFault
        If the camera stops answering (disconnected, time-out): the settings are then unknown.
    MissingExtraError
        If RAW is asked for and the ``bctscan[raw]`` extra (rawpy) is not installed.
    """
    if settings is not None and settings.image_format != "jpeg-fine":
        try:
            import rawpy  # noqa: F401
        except ImportError:
            from bctscan.errors import MissingExtraError

            raise MissingExtraError(
                "raw",
                f"RAW capture (the profile asks the {role} camera for {settings.image_format!r})",
            ) from None
    g = _Gp(gp)
    try:
        config = camera.get_config()
    except gp.GPhoto2Error as exc:
        raise camera_error(
            exc, role=role, model=model, port=port, doing="report its settings"
        ) from None
    report = SettingsReport(role, model, serial)
    for setting in SETTINGS:
        name, widget = _find(gp, config, WIDGETS[setting])
        wanted = wanted_text(settings, setting) if settings is not None else None
        if widget is None:
            report.results.append(
                SettingResult(
                    setting,
                    wanted,
                    None,
                    None,
                    "missing",
                    f"this model ({model or 'camera'}) has no {LABELS[setting]} setting over USB"
                    + (
                        f"; set it to {_SAY.get(wanted, wanted)} on the camera itself"
                        if wanted
                        else ""
                    ),
                )
            )
            continue
        try:
            current = widget.get_value()
        except gp.GPhoto2Error:
            current = None
        if wanted is None:
            report.results.append(SettingResult(setting, None, name, _text(current), "kept"))
            continue
        if widget.get_readonly():
            ok = same_value(setting, current, choose_or(setting, wanted, widget, g))
            report.results.append(
                SettingResult(
                    setting,
                    wanted,
                    name,
                    _text(current),
                    "set" if ok else "read-only",
                    ""
                    if ok
                    else f"{LABELS[setting]} cannot be changed over USB on this model "
                    f"(it is {current}); set it to {wanted} on the camera",
                )
            )
            continue
        target, choices = _target_value(g, setting, wanted, widget)
        if target is None:
            shown = ", ".join(map(str, choices[:12])) + (" ..." if len(choices) > 12 else "")
            report.results.append(
                SettingResult(
                    setting,
                    wanted,
                    name,
                    _text(current),
                    "no-match",
                    f"{LABELS[setting]} {wanted} is not offered (the camera offers: {shown}); "
                    f"keeping {current}",
                )
            )
            continue
        report.results.append(
            _set_and_read(
                camera,
                gp,
                setting,
                wanted,
                name,
                widget,
                target,
                current,
                role=role,
                model=model,
                port=port,
            )
        )
    return report


def choose_or(setting, wanted, widget, g):
    """The choice meaning ``wanted`` on a read-only widget (to tell if it already is so).

    Parameters
    ----------
    setting : str
        Key of :data:`WIDGETS`.
    wanted : str
        The profile's wish, as text.
    widget : gphoto2.CameraWidget
        The camera's config widget.
    g : _Gp
        The gphoto2 widget types.

    Returns
    -------
    object
        The widget value meaning ``wanted``; None if none does.
    """
    target, _ = _target_value(g, setting, wanted, widget)
    return target


def _text(v) -> str | None:
    return None if v is None else str(v)


def _set_and_read(camera, gp, setting, wanted, name, widget, target, current, *, role, model, port):
    label = LABELS[setting]
    for attempt in range(BUSY_RETRIES + 1):
        try:
            widget.set_value(target)
            camera.set_single_config(name, widget)
            break
        except gp.GPhoto2Error as exc:
            if is_busy(exc) and attempt < BUSY_RETRIES:
                time.sleep(BUSY_WAIT_S)
                continue
            if _fatal(exc):
                raise camera_error(
                    exc, role=role, model=model, port=port, doing=f"set its {label}"
                ) from None
            return SettingResult(
                setting,
                wanted,
                name,
                _text(current),
                "refused",
                f"{label} {target} was refused ({exc.string}); check that the mode "
                "dial is on M (manual) and the lens switch on M",
            )
    try:
        back = camera.get_single_config(name).get_value()
    except gp.GPhoto2Error as exc:
        if _fatal(exc):
            raise camera_error(
                exc, role=role, model=model, port=port, doing=f"read back its {label}"
            ) from None
        back = None
    if same_value(setting, back, target):
        return SettingResult(setting, wanted, name, _text(back), "set")
    return SettingResult(
        setting,
        wanted,
        name,
        _text(back),
        "differs",
        f"{label} was set to {target} but the camera reports {back}; check the mode dial "
        "(M) and the lens switch (M)",
    )


def compare(reports: dict[str, SettingsReport], same: set[str] | None = None) -> list[str]:
    """QA warnings where the left and right cameras read back different values.

    Parameters
    ----------
    reports : dict of role -> SettingsReport
        At least ``"left"`` and ``"right"``.
    same : set of str, optional
        The settings the profile wants identical (default: all of :data:`SETTINGS`).

    Returns
    -------
    list of str
        One line per setting whose read-back values differ, empty when alike.
    """
    left, right = reports.get("left"), reports.get("right")
    if left is None or right is None:
        return []
    out = []
    for setting in SETTINGS:
        if same is not None and setting not in same:
            continue
        a, b = left.value(setting), right.value(setting)
        if a is None and b is None:
            continue
        if not same_value(setting, a, b):
            a, b = (v if v is not None else "not readable over USB" for v in (a, b))
            out.append(
                f"the left and right cameras differ in {LABELS[setting]} "
                f"({a} vs {b}): set both alike, or write the difference into the rig profile"
            )
    return out
