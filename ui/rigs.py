"""Which rig the app drives: real cameras when connected, otherwise the virtual rig.

Qt-free except for the projector it is handed; the rules are the library's
(:func:`bctscan.rig.open_rig`). Heavy modules (the virtual rig's renderer, gphoto2) are
imported only when a rig is opened, never at start-up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass
class RigHandle:
    """The rig in use and what the status bar should say about it.

    Attributes
    ----------
    rig : bctscan.rig.Rig or None
        None when no rig could be opened at all.
    kind : str
        ``"virtual"``, ``"gphoto2"`` or ``"folder"``.
    note : str
        One plain sentence (e.g. why the virtual rig is in use).
    problems : list of str
        What is missing, with what to do; empty when the rig is ready.
    """

    rig: object | None
    kind: str
    note: str = ""
    problems: list[str] = field(default_factory=list)

    @property
    def ready(self) -> bool:
        return self.rig is not None and not self.problems


def open_rig(
    profile_path: str = "",
    scene: str = "default",
    scale: float = 0.5,
    projector=None,
    seed: int = 0,
) -> RigHandle:
    """Open the rig described by ``profile_path``, falling back to the virtual rig.

    With no profile, or a real-camera profile and no camera on USB, the virtual rig is used
    (the note says so); a real-camera profile with one camera missing gives a rig with that
    camera ``None`` and a problem saying what to do (the red state). The rules are
    :func:`bctscan.rig.open_rig`'s (``fallback="virtual"``); this only words them for the
    status bar.

    Parameters
    ----------
    profile_path : str
        A rig profile file; empty for none.
    scene : str
        The virtual rig's scene.
    scale : float
        The virtual rig's image size factor.
    projector : Projector, optional
        The app's slide window.
    seed : int
        The virtual rig's random seed.

    Returns
    -------
    RigHandle
    """
    from bctscan.errors import DeviceError
    from bctscan.rig import RigProfile
    from bctscan.rig import open_rig as open_devices

    profile = RigProfile.load(profile_path) if profile_path else None
    try:
        report = open_devices(
            profile, projector, scene=scene, seed=seed, scale=scale, fallback="virtual"
        )
    except DeviceError as exc:
        kind = profile.kind if profile is not None else "virtual"
        return RigHandle(None, kind, problems=[str(exc)])
    return RigHandle(
        report.rig, report.kind, note="; ".join(report.notes), problems=report.problems
    )


def capture_extras(rig) -> dict[str, bytes]:
    """Extra files a capture from this rig carries (see :meth:`bctscan.rig.Rig.capture_extras`).

    Parameters
    ----------
    rig : bctscan.rig.Rig or None

    Returns
    -------
    dict of str to bytes
        Empty for real cameras and for test doubles without the method.
    """
    extras = getattr(rig, "capture_extras", None)
    return extras() if callable(extras) else {}


def virtual_calibration_pairs(rig, progress=None) -> list[tuple[Any, Any, str]]:
    """The virtual rig's chessboard views as (left, right, name) arrays
    (:func:`bctscan.sim.calibration_pairs`)."""
    from bctscan.sim import calibration_pairs

    return calibration_pairs(rig, progress)


def virtual_board(rig) -> dict | None:
    """The virtual rig's chessboard (``cols``, ``rows``, ``square_mm``), None for a real rig
    (:func:`bctscan.sim.calibration_board`)."""
    from bctscan.sim import calibration_board

    return calibration_board(rig)
