"""Opening the rig a profile describes: real DSLRs over gphoto2, or the virtual rig."""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

from bctscan.rig._rig import Rig
from bctscan.rig.devices import Projector
from bctscan.rig.profile import RigProfile


@dataclass
class RigReport:
    """How a rig was assembled, in plain words for the status bar.

    Attributes
    ----------
    rig : Rig
        Devices that could not be opened are ``None`` (see ``Rig.missing()``).
    notes : list of str
        Things the operator should know (e.g. left/right assigned by USB order).
    """

    rig: Rig
    notes: list[str] = field(default_factory=list)


def open_rig(profile: RigProfile, projector: Projector | None = None, *, scene: str = "default",
             seed: int = 0, scale: float = 1.0) -> RigReport:
    """Open the devices of ``profile``.

    Parameters
    ----------
    profile : RigProfile
        ``kind="virtual"``: the built-in virtual rig (``scene``, ``seed``, ``scale`` apply).
        ``kind="gphoto2"``: the DSLRs on USB; cameras are matched to left/right by the serial
        numbers in the profile, or by USB order when the profile gives none (with a note to
        check).
    projector : Projector, optional
        The slide display for a real rig (the desktop app passes its full-screen window).

    Returns
    -------
    RigReport
        Never raises for a missing camera: the rig comes back with that camera ``None`` so
        the app can show what is missing.
    """
    if profile.kind == "virtual":
        from bctscan.rig.virtual import virtual_rig

        return RigReport(virtual_rig(scene, seed, scale=scale), ["virtual rig: no cameras needed"])
    if profile.kind == "folder":
        return RigReport(Rig(profile, None, None, projector), ["folder replay: open a capture to reprocess"])

    if sys.platform == "win32":  # libgphoto2 has no Windows build (nor the gphoto2 wheel)
        return RigReport(Rig(profile, None, None, projector, None),
                         ["no DSLR support on this platform yet: use the virtual rig or folder replay"])
    from bctscan.errors import DeviceError
    from bctscan.rig.gphoto import GPhoto2Camera, list_cameras

    notes: list[str] = []
    found = list_cameras()
    cams = []
    for model, port in found:
        try:
            cams.append(GPhoto2Camera(port, name=port))
        except DeviceError as exc:
            notes.append(str(exc))
    by_serial = {c.serial: c for c in cams}
    left = by_serial.get(profile.left.serial) if profile.left.serial else None
    right = by_serial.get(profile.right.serial) if profile.right.serial else None
    side = by_serial.get(profile.side.serial) if profile.side and profile.side.serial else None
    if (profile.left.serial or profile.right.serial) and (left is None or right is None):
        want = [s for s, c in ((profile.left.serial, left), (profile.right.serial, right)) if s and c is None]
        notes.append(f"camera(s) with serial {', '.join(want)} not found; {len(cams)} camera(s) on USB")
    if not profile.left.serial and not profile.right.serial:
        rest = [c for c in cams if c is not side]
        if len(rest) >= 2:
            left, right = rest[0], rest[1]
            notes.append("left/right assigned by USB order; cover the left lens once to check, "
                         "then save the serials in the rig profile")
    for cam, role in ((left, "left"), (right, "right"), (side, "side")):
        if cam is not None:
            cam.name = role
    return RigReport(Rig(profile, left, right, projector, side), notes)
