"""Opening the rig a profile describes.

Real DSLRs over gphoto2, folder replay, or a kind registered by a package above ``rig`` (the
virtual rig, from :mod:`bctscan.sim`).
"""

from __future__ import annotations

import logging
import sys
from dataclasses import dataclass, field

from bctscan.errors import DeviceError
from bctscan.rig._devices import Projector
from bctscan.rig._profile import CameraSpec, RigProfile
from bctscan.rig._registry import PROVIDERS, rig_opener
from bctscan.rig._rig import Rig

log = logging.getLogger(__name__)


@dataclass
class RigReport:
    """How a rig was assembled, in plain words for the status bar.

    Attributes
    ----------
    rig : Rig
        Devices that could not be opened are ``None`` (see ``Rig.missing()``).
    notes : list of str
        Things the operator should know (e.g. left/right assigned by USB order, or why the
        virtual rig is in use instead of the profile's cameras).
    kind : str
        The kind of rig actually opened (``"virtual"``, ``"gphoto2"``, ``"folder"``); differs
        from the profile's when a fallback was used.
    """

    rig: Rig
    notes: list[str] = field(default_factory=list)
    kind: str = ""

    @property
    def problems(self) -> list[str]:
        """Missing cameras, each with what to do; empty when both stereo cameras are there.

        Returns
        -------
        list of str
        """
        return [
            m + ": switch it on and check its USB cable"
            for m in self.rig.missing()
            if "camera" in m
        ]


def _detect_cameras() -> list[tuple[str, str]]:
    """Cameras on USB as (model, port) pairs; empty if none, or if gphoto2 is missing or fails."""
    if sys.platform == "win32":  # libgphoto2 has no Windows build (nor the gphoto2 wheel)
        return []
    try:
        from bctscan.rig._gphoto import list_cameras

        return list(list_cameras())
    except Exception:  # a misbehaving USB stack must not stop the scanner from opening
        log.exception("camera detection failed")
        return []


def open_rig(
    profile: RigProfile | None = None,
    projector: Projector | None = None,
    *,
    scene: str = "default",
    seed: int = 0,
    scale: float = 1.0,
    fallback: str | None = None,
) -> RigReport:
    """Open the devices of ``profile``.

    Parameters
    ----------
    profile : RigProfile, optional
        ``kind="virtual"``: the built-in virtual rig (``scene``, ``seed``, ``scale`` apply;
        provided by :mod:`bctscan.sim`, found through the rig-kind registry).
        ``kind="gphoto2"``: the DSLRs on USB; cameras are matched to left/right by the serial
        numbers in the profile, or by USB order when the profile gives none (with a note to
        check). None: the DSLRs on USB, by USB order.
    projector : Projector, optional
        The slide display for a real rig (the desktop app passes its full-screen window); the
        virtual rig mirrors its slides to it.
    scene : str
        Scene name or file for the virtual rig.
    seed : int
        Random seed for the virtual rig.
    scale : float
        Image size factor for the virtual rig.
    fallback : str, optional
        A registered kind (``"virtual"``) to open instead when the profile is None or asks for
        DSLRs and no camera is on USB; the notes say so.

    Returns
    -------
    RigReport
        Never raises for a missing camera: the rig comes back with that camera ``None`` so
        the app can show what is missing.

    Raises
    ------
    DeviceError
        If the profile's kind (or the fallback) is provided by a package that is not installed.
    """
    if profile is not None and profile.kind == "folder":
        return RigReport(
            Rig(profile, None, None, projector),
            ["folder replay: open a capture to reprocess"],
            "folder",
        )
    if profile is not None and profile.kind != "gphoto2":
        opener = rig_opener(profile.kind)
        if opener is None:
            raise DeviceError(
                f"unknown rig kind {profile.kind!r} in profile {profile.name!r}; "
                f"use gphoto2, folder or {', '.join(sorted(PROVIDERS))}"
            )
        rig = opener(profile, projector, scene=scene, seed=seed, scale=scale)
        note = (
            f"virtual rig, scene '{scene}': no cameras needed"
            if profile.kind == "virtual"
            else f"{profile.kind} rig"
        )
        return RigReport(rig, [note], profile.kind)

    found = _detect_cameras() if fallback is not None else None
    if fallback is not None and not found:
        return _open_fallback(fallback, profile, projector, scene=scene, seed=seed, scale=scale)
    if profile is None:
        # no serials: cameras are assigned by USB order (noted below)
        profile = RigProfile(
            name="detected", kind="gphoto2", left=CameraSpec(), right=CameraSpec(), side=None
        )

    if sys.platform == "win32":
        return RigReport(
            Rig(profile, None, None, projector, None),
            ["no DSLR support on this platform yet: use the virtual rig or folder replay"],
            "gphoto2",
        )
    from bctscan.rig._gphoto import GPhoto2Camera, list_cameras

    notes: list[str] = []
    if found is None:
        found = list_cameras()
    else:
        notes.append(f"{len(found)} camera(s) on USB")
    cams = []
    for _model, port in found:
        try:
            cams.append(GPhoto2Camera(port, name=port))
        except DeviceError as exc:
            notes.append(str(exc))
    by_serial = {c.serial: c for c in cams}
    left = by_serial.get(profile.left.serial) if profile.left.serial else None
    right = by_serial.get(profile.right.serial) if profile.right.serial else None
    side = by_serial.get(profile.side.serial) if profile.side and profile.side.serial else None
    if (profile.left.serial or profile.right.serial) and (left is None or right is None):
        want = [
            s
            for s, c in ((profile.left.serial, left), (profile.right.serial, right))
            if s and c is None
        ]
        notes.append(
            f"camera(s) with serial {', '.join(want)} not found; {len(cams)} camera(s) on USB"
        )
    if not profile.left.serial and not profile.right.serial:
        rest = [c for c in cams if c is not side]
        if len(rest) >= 2:
            left, right = rest[0], rest[1]
            notes.append(
                "left/right assigned by USB order; cover the left lens once to check, "
                "then save the serials in the rig profile"
            )
    for cam, role in ((left, "left"), (right, "right"), (side, "side")):
        if cam is not None:
            cam.name = role
    return RigReport(Rig(profile, left, right, projector, side), notes, "gphoto2")


def _open_fallback(
    kind: str,
    profile: RigProfile | None,
    projector: Projector | None,
    *,
    scene: str,
    seed: int,
    scale: float,
) -> RigReport:
    """Open the fallback ``kind`` because no camera is on USB; the note names what it replaces."""
    opener = rig_opener(kind)
    if opener is None:
        raise DeviceError(
            f"cannot fall back to a {kind!r} rig: use one of {', '.join(sorted(PROVIDERS))}"
        )
    rig = opener(profile or RigProfile(kind=kind), projector, scene=scene, seed=seed, scale=scale)
    what = f"the {kind} rig" + (f" (scene '{scene}')" if kind == "virtual" else "")
    note = f"no cameras connected: using {what}"
    if profile is not None:
        note += f" instead of '{profile.name}'"
    return RigReport(rig, [note], kind)
