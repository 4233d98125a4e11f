"""Is the rig ready? The checks behind the app's status bar and ``bctscan rig check``.

Each device gets a light (``ok`` green, ``warn`` amber, ``bad`` red) with a short text, and
every light that is not green adds one line saying what to do. The rig is ready when no light
is red. Qt-free: the app draws the lights, the command line prints them.
"""

from __future__ import annotations

import datetime as _dt
import sys
from dataclasses import asdict, dataclass, field

OK, WARN, BAD = "ok", "warn", "bad"

#: A calibration older than this gets an amber light (days).
CALIBRATION_STALE_DAYS = 30
#: A calibration whose RMS is above this gets an amber light (px).
CALIBRATION_RMS_WARN_PX = 1.0
#: A battery at or below this gets an amber light, %.
BATTERY_LOW_PERCENT = 20
#: A card with less free space than this gets an amber light, MB.
CARD_LOW_MB = 200


@dataclass
class Item:
    """One light.

    ``key`` (left, right, side, projector, calib, rig, settings), ``level``, ``text`` (shown),
    ``detail`` (tooltip).
    """

    key: str
    level: str
    text: str
    detail: str = ""


@dataclass
class RigState:
    """What the status bar shows: the lights and what to do."""

    items: list[Item] = field(default_factory=list)
    todo: list[str] = field(default_factory=list)

    @property
    def level(self) -> str:
        """The worst level of the lights (``OK`` when there are none).

        Returns
        -------
        str
        """
        levels = {i.level for i in self.items}
        return BAD if BAD in levels else WARN if WARN in levels else OK

    @property
    def ready(self) -> bool:
        """True unless a light is red (amber lights still allow a capture).

        Returns
        -------
        bool
        """
        return self.level != BAD

    def as_dict(self) -> dict:
        """JSON-ready form.

        Returns
        -------
        dict
            ``ready``, ``level``, ``items`` (each light's fields) and ``todo``.
        """
        return {
            "ready": self.ready,
            "level": self.level,
            "items": [asdict(i) for i in self.items],
            "todo": list(self.todo),
        }


def camera_item(key: str, label: str, cam) -> tuple[Item, str | None]:
    """The light for one camera and what to do, if anything.

    Parameters
    ----------
    key : str
        The light's key (``"left"``, ``"right"``, ``"side"``).
    label : str
        The camera in words, for the texts (e.g. ``"Left camera"``).
    cam : Camera or None
        The camera; None: not found.

    Returns
    -------
    tuple of (Item, str or None)
        The light, and what to do (None when nothing needs doing).
    """
    from bctscan.rig._trigger import BATTERY_EMPTY_PERCENT

    if cam is None:
        return (
            Item(key, BAD, f"{label}: not found"),
            f"{label} not found: switch it on and check its USB cable, then press Check again.",
        )
    try:
        st = cam.status()
    except Exception as exc:  # noqa: BLE001  a camera that cannot even report is as good as absent
        return (
            Item(key, BAD, f"{label}: not responding"),
            f"{label} is not responding ({exc}): switch it off and on again.",
        )
    if not st.connected:
        return (
            Item(key, BAD, f"{label}: disconnected"),
            f"{label} is disconnected{': ' + st.message if st.message else ''}; reconnect it.",
        )
    bits = []
    level, todo = OK, None
    if st.battery_percent is not None:
        bits.append(f"battery {st.battery_percent}%")
        if st.battery_percent <= BATTERY_EMPTY_PERCENT:
            level, todo = (
                BAD,
                (
                    f"{label} battery is nearly empty ({st.battery_percent}%): put in a charged "
                    "battery before capturing."
                ),
            )
        elif st.battery_percent < BATTERY_LOW_PERCENT:
            level, todo = WARN, f"{label} battery is low ({st.battery_percent}%): change it soon."
    if st.card_free_mb is not None:
        gb = st.card_free_mb / 1024
        bits.append(f"card {gb:.0f} GB free" if gb >= 10 else f"card {gb:.1f} GB free")
        if st.card_free_mb < CARD_LOW_MB and level != BAD:
            level, todo = WARN, f"{label} card is almost full: empty it or insert another."
    detail = f"{st.model or 'camera'} {st.serial}".strip()
    text = f"{label}: " + (", ".join(bits) if bits else "ready")
    return Item(key, level, text, detail), todo


def calibration_item(
    path: str, rig=None, now: _dt.datetime | None = None
) -> tuple[Item, str | None, object]:
    """Status of the calibration file in force.

    Parameters
    ----------
    path : str
        The calibration file; ``""``: none loaded.
    rig : Rig, optional
        When given, the calibration's image size is checked against the rig's cameras.
    now : datetime, optional
        The time its age is measured at (default: now, UTC).

    Returns
    -------
    tuple of (Item, str or None, StereoCalibration or None)
        The light, what to do (None when nothing needs doing), and the calibration if it
        could be read.
    """
    from bctscan.calib import StereoCalibration
    from bctscan.errors import BctscanError

    if not path:
        return (
            Item("calib", BAD, "Calibration: none loaded"),
            "No calibration: run Tools > Calibrate, or choose a calibration file in Settings.",
            None,
        )
    try:
        cal = StereoCalibration.load(path)
    except BctscanError as exc:
        return Item("calib", BAD, "Calibration: cannot be read"), f"{exc}", None
    now = now or _dt.datetime.now(_dt.UTC)
    age_txt, level, todo = "age unknown", OK, None
    try:
        created = _dt.datetime.fromisoformat(cal.created)
        if created.tzinfo is None:
            created = created.replace(tzinfo=_dt.UTC)
        days = (now - created).total_seconds() / 86400
        age_txt = "today" if days < 1 else f"{int(days)} day{'s' if int(days) != 1 else ''} old"
        if days > CALIBRATION_STALE_DAYS:
            level, todo = (
                WARN,
                f"The calibration is {int(days)} days old: recalibrate (Tools > Calibrate).",
            )
    except (TypeError, ValueError):
        pass
    if cal.rms_px > CALIBRATION_RMS_WARN_PX:
        level, todo = (
            WARN,
            f"The calibration error is high ({cal.rms_px:.2f} px): "
            "recalibrate (Tools > Calibrate).",
        )
    if rig is not None:
        spec = rig.profile.left
        if (spec.width, spec.height) != tuple(cal.image_size):
            return (
                Item(
                    "calib", BAD, f"Calibration: for {cal.image_size[0]}x{cal.image_size[1]} images"
                ),
                f"The calibration is for {cal.image_size[0]}x{cal.image_size[1]} images but the "
                f"cameras give {spec.width}x{spec.height}: calibrate this rig (Tools > Calibrate).",
                cal,
            )
    return Item("calib", level, f"Calibration: {age_txt}, error {cal.rms_px:.2f} px"), todo, cal


def _note(handle) -> str:
    note = getattr(handle, "note", None)
    if note is None:
        note = "; ".join(getattr(handle, "notes", []) or [])
    return note


def collect_state(
    handle, calibration_path: str, projector_note: str, *, settings: bool = False
) -> RigState:
    """Ask every device for its status (may block on USB: call it off the GUI thread).

    Parameters
    ----------
    handle : object
        The rig in use: ``rig`` (a :class:`bctscan.rig.Rig` or None), ``kind``
        (``"virtual"``, ``"gphoto2"``, ``"folder"``), ``note`` or ``notes``, and ``problems``
        (what is missing, with what to do) — the app's rig handle or a
        :class:`bctscan.rig.RigReport`.
    calibration_path : str
        The calibration file in force ("" for none).
    projector_note : str
        How the slide is shown (``"only one screen ..."`` when there is no second screen).
    settings : bool
        Also read each camera's scan settings (changing nothing) and warn where the cameras
        differ from each other; more USB calls, so the app leaves it off.

    Returns
    -------
    RigState
    """
    from bctscan.rig._capture import same_camera_twice

    state = RigState()
    rig = handle.rig if handle is not None else None
    kind = getattr(handle, "kind", "") if handle is not None else ""
    if handle is not None and kind == "virtual" and rig is not None:
        # libgphoto2 has no Windows build: there the virtual rig is all there is, not a fallback
        note = (
            f"no DSLR support on this platform yet ({_note(handle)})"
            if sys.platform == "win32"
            else _note(handle)
        )
        state.items.append(Item("rig", OK, "Virtual rig", note))
    for key, label in (("left", "Left camera"), ("right", "Right camera")):
        item, todo = camera_item(key, label, getattr(rig, key, None) if rig is not None else None)
        state.items.append(item)
        if todo:
            state.todo.append(todo)
    if rig is not None and getattr(rig, "side", None) is not None:
        item, todo = camera_item("side", "Side camera", rig.side)
        if item.level == BAD:  # the side view is optional: never blocks a capture
            item.level = WARN
        item.text = item.text.replace("Side camera", "Side")
        state.items.append(item)
        if todo:
            state.todo.append(todo)
    if rig is not None:
        twice = same_camera_twice(rig)
        if twice:
            state.items.append(Item("cameras", BAD, "Cameras: the same camera twice", twice))
            state.todo.append(twice[0].upper() + twice[1:] + ".")
    if settings and rig is not None and rig.left is not None and rig.right is not None:
        _settings_item(state, rig)
    virtual = kind == "virtual"
    if rig is not None and rig.projector is None:
        state.items.append(Item("projector", BAD, "Projector: not available"))
        state.todo.append(
            "The projector is not available: switch it on and choose its screen in Settings."
        )
    elif projector_note.startswith("only one screen"):
        if virtual:
            state.items.append(
                Item("projector", OK, "Projector: virtual", "the slide is also shown in a window")
            )
        else:
            state.items.append(Item("projector", WARN, "Projector: no second screen"))
            state.todo.append(
                "Only one screen is connected, so the slide is shown in a window: connect "
                "the projector and choose its screen in Settings."
            )
    else:
        state.items.append(Item("projector", OK, "Projector: " + projector_note))
    item, todo, _ = calibration_item(calibration_path, rig)
    state.items.append(item)
    if todo:
        state.todo.append(todo)
    if handle is not None:
        for p in getattr(handle, "problems", []) or []:
            head = p.split(":")[0].lower()
            if not any(
                head in t.lower() or " ".join(head.split()[:2]) in t.lower() for t in state.todo
            ):
                state.todo.append(p[0].upper() + p[1:] + ".")
    return state


def _settings_item(state: RigState, rig) -> None:
    """Read both cameras' settings; amber where they differ from each other or the profile."""
    from bctscan.errors import BctscanError
    from bctscan.rig._setting_choices import wanted_text
    from bctscan.rig._settings import SETTINGS, compare

    reports = {}
    for role in ("left", "right"):
        cam = getattr(rig, role)
        if not hasattr(cam, "read_settings"):
            return
        try:
            reports[role] = cam.read_settings()
        except BctscanError as exc:
            state.items.append(Item("settings", WARN, "Settings: cannot be read", str(exc)))
            state.todo.append(f"{exc}.")
            return
    lset, rset = rig.profile.settings_for("left"), rig.profile.settings_for("right")
    same = {s for s in SETTINGS if wanted_text(lset, s) == wanted_text(rset, s)}
    differ = compare(reports, same)
    if differ:
        state.items.append(
            Item("settings", WARN, "Settings: the cameras differ", "; ".join(differ))
        )
        state.todo.extend(
            d[0].upper() + d[1:] + " (bctscan capture sets them from the profile)." for d in differ
        )
    else:
        state.items.append(Item("settings", OK, "Settings: both cameras alike"))
