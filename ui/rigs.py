"""Which rig the app drives: real cameras when connected, otherwise the virtual rig.

Qt-free except for the projector it is handed. Heavy modules (the virtual rig's renderer,
gphoto2) are imported only when a rig is opened, never at start-up.
"""

from __future__ import annotations

import importlib
import inspect
import logging
from dataclasses import dataclass, field

log = logging.getLogger("bctscan_ui.rigs")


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


class _Mirror:
    """A projector that forwards to two (the virtual scene's, and the on-screen window)."""

    def __init__(self, inner, screen) -> None:
        self.inner, self.screen = inner, screen

    def show(self, slide) -> None:
        self.screen.show(slide)
        self.inner.show(slide)

    def black(self) -> None:
        self.screen.black()
        self.inner.black()

    def white(self) -> None:
        self.screen.white()
        self.inner.white()


def _call_with_supported(fn, **kwargs):
    params = inspect.signature(fn).parameters
    if any(p.kind is p.VAR_KEYWORD for p in params.values()):
        return fn(**kwargs)
    return fn(**{k: v for k, v in kwargs.items() if k in params})


def virtual_available() -> str | None:
    """None if the virtual rig can be imported, else a plain reason."""
    try:
        mod = importlib.import_module("bctscan.rig.virtual")
    except ImportError as exc:
        return f"the virtual rig is not installed ({exc})"
    if not hasattr(mod, "virtual_rig"):
        return "the virtual rig module has no virtual_rig()"
    return None


def open_virtual(scene: str, seed: int = 0, scale: float = 0.5, projector=None) -> RigHandle:
    why = virtual_available()
    if why:
        return RigHandle(None, "virtual", problems=[why + "; reinstall bctscan"])
    mod = importlib.import_module("bctscan.rig.virtual")
    rig = _call_with_supported(mod.virtual_rig, scene=scene, seed=seed, scale=scale)
    if projector is not None and rig.projector is not None:
        rig.projector = _Mirror(rig.projector, projector)
    return RigHandle(rig, "virtual", note=f"virtual rig, scene '{scene}'")


def detect_cameras() -> list[tuple[str, str]]:
    """Real cameras on USB as (model, port) pairs (empty when none, or gphoto2 fails)."""
    try:
        from bctscan.rig.gphoto import list_cameras

        return list(list_cameras())
    except Exception:  # a misbehaving USB stack must not stop the app
        log.exception("camera detection failed")
        return []


def open_rig(profile_path: str = "", scene: str = "default", scale: float = 0.5,
             projector=None, seed: int = 0) -> RigHandle:
    """Open the rig described by ``profile_path``.

    With no profile, or a real-camera profile and no camera on USB, the virtual rig is used
    (the note says so); a real-camera profile with one camera missing gives a rig with that
    camera ``None`` and a problem saying what to do (the red state).
    """
    from bctscan.rig import CameraSpec, RigProfile

    profile = RigProfile.load(profile_path) if profile_path else None
    if profile is not None and profile.kind == "virtual":
        return open_virtual(scene, seed, scale, projector)
    found = detect_cameras()
    if profile is None:
        if not found:
            h = open_virtual(scene, seed, scale, projector)
            h.note = f"no cameras connected: using the virtual rig (scene '{scene}')"
            return h
        # no serials: cameras are assigned by USB order (open_rig notes that it did)
        profile = RigProfile(name="detected", kind="gphoto2", left=CameraSpec(), right=CameraSpec(), side=None)
    if profile.kind == "gphoto2" and not found:
        h = open_virtual(scene, seed, scale, projector)
        h.note = (f"no cameras connected: using the virtual rig (scene '{scene}') instead of "
                  f"'{profile.name}'")
        return h
    from bctscan.rig import open_rig as open_devices

    report = open_devices(profile, projector)
    problems = [m + ": switch it on and check its USB cable" for m in report.rig.missing()
                if "camera" in m]
    note = "; ".join([f"{len(found)} camera(s) on USB", *report.notes])
    return RigHandle(report.rig, profile.kind, note=note, problems=problems)


def capture_extras(rig) -> dict[str, bytes]:
    """Extra files a capture from this rig carries: the virtual rig's ground truth
    (``truth/truth.npz``, ``truth/mesh.ply``), so its results can be compared with the true
    surface. Empty for real cameras."""
    world = getattr(rig, "world", None)
    if world is None:
        return {}
    from bctscan.sim import ground_truth
    from bctscan.sim._truth import TRUTH_NPZ, TRUTH_PLY, npz_bytes, ply_bytes

    truth = ground_truth(world)
    return {TRUTH_NPZ: npz_bytes(truth.arrays()), TRUTH_PLY: ply_bytes(truth.vertices, truth.faces)}


def virtual_calibration_pairs(rig, progress=None) -> list[tuple[object, object, str]]:
    """The virtual rig's chessboard views as (left, right, name) arrays, and its board."""
    import cv2
    import numpy as np

    from bctscan.sim import render_calibration_views

    files = render_calibration_views(rig.world, progress)
    pairs = []
    for name in sorted(k for k in files if k.startswith("calib/left_")):
        rname = name.replace("calib/left_", "calib/right_")
        if rname not in files:
            continue
        dec = [cv2.imdecode(np.frombuffer(files[n], np.uint8), cv2.IMREAD_GRAYSCALE) for n in (name, rname)]
        pairs.append((dec[0], dec[1], name.split("/")[-1].replace("left_", "view").rsplit(".", 1)[0]))
    return pairs


def virtual_board(rig) -> dict | None:
    world = getattr(rig, "world", None)
    if world is None:
        return None
    import json

    from bctscan.sim._calibration import board_json

    return json.loads(board_json(world.config.calibration))
