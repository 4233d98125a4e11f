"""One stereo capture from a rig into a new capture folder, with its checks.

The order: refuse a rig that lacks a camera or has one camera in two places; set every
camera to the profile's settings and read them back (a left/right mismatch is a QA warning);
refuse a camera whose battery is nearly empty; show the slide; release both cameras (USB or
wired); black the projector; write the capture folder atomically. A camera failing half way
leaves no capture folder, and the pictures that did arrive are kept beside it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bctscan.errors import BctscanError, DeviceError
from bctscan.rig._capture_folder import CaptureFolder, keep_incomplete, write_capture
from bctscan.rig._pattern import render_slide
from bctscan.rig._rig import Rig, StereoShot
from bctscan.rig._setting_choices import wanted_text
from bctscan.rig._settings import SETTINGS, SettingsReport, compare
from bctscan.rig._trigger import PairFailure, PairTiming, bounded, check_batteries, trigger_pair

log = logging.getLogger(__name__)


@dataclass
class CaptureResult:
    """A capture folder written by :func:`capture_to_folder`, and its rig checks.

    Attributes
    ----------
    folder : CaptureFolder
    timing : PairTiming
    settings : dict of role -> SettingsReport
        What each camera accepted (empty for cameras without remote settings).
    warnings : list of str
        QA warnings (settings that differ between the cameras, settings the camera did not
        take, a side camera that failed).
    """

    folder: CaptureFolder
    timing: PairTiming
    settings: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """False when a QA check failed (the skew); warnings do not make it fail.

        Returns
        -------
        bool
        """
        return self.timing.ok

    @property
    def failures(self) -> list[str]:
        """The failed checks' messages (the skew's, or none).

        Returns
        -------
        list of str
        """
        return [] if self.timing.ok else [self.timing.message]

    def qa(self) -> dict:
        """The rig checks as stored in ``capture.json`` under ``meta.rig_qa``.

        Returns
        -------
        dict
            ``ok``, ``skew_s``, ``skew_limit_s``, ``skew_message``, ``warnings`` and
            ``failures`` (the full timing is under ``meta.trigger``).
        """
        return {
            "ok": self.ok,
            "skew_s": self.timing.skew_s,
            "skew_limit_s": self.timing.limit_s,
            "skew_message": self.timing.message,
            "warnings": list(self.warnings),
            "failures": self.failures,
        }


def same_camera_twice(rig: Rig) -> str | None:
    """A message when one physical camera holds two places in ``rig``.

    Parameters
    ----------
    rig : Rig
        The opened rig.

    Returns
    -------
    str or None
        What is wrong and what to do; None when every camera is a different one.
    """
    cams = [
        (r, c)
        for r, c in (("left", rig.left), ("right", rig.right), ("side", rig.side))
        if c is not None
    ]
    for i, (ra, a) in enumerate(cams):
        for rb, b in cams[i + 1 :]:
            same_obj = a is b
            sa, sb = getattr(a, "serial", None), getattr(b, "serial", None)
            pa, pb = getattr(a, "port", None), getattr(b, "port", None)
            if same_obj or (sa and sa == sb and pa == pb):
                return (
                    f"the {ra} and {rb} cameras are the same camera (serial "
                    f"{sa}{', port ' + pa if pa else ''}): connect a second camera and assign it "
                    "(bctscan rig assign)"
                )
            if sa and sa == sb:
                return (
                    f"the {ra} and {rb} cameras report the same serial number {sa} (ports {pa}, "
                    f"{pb}), so they cannot be told apart: this body model reports no real serial; "
                    "keep each on its own USB port and check left/right by covering one lens"
                )
    return None


def configure_rig(rig: Rig) -> tuple[dict[str, SettingsReport], list[str]]:
    """Set every camera of ``rig`` that takes remote settings to its profile settings.

    Parameters
    ----------
    rig : Rig
        The opened rig (its profile gives the settings).

    Returns
    -------
    reports : dict of role -> SettingsReport
    warnings : list of str
        Each setting a camera did not take, and each left/right mismatch.
    """
    reports: dict[str, SettingsReport] = {}
    limit = rig.profile.trigger.capture_timeout_s
    for role in ("left", "right", "side"):
        cam = getattr(rig, role)
        if cam is not None and hasattr(cam, "configure"):
            settings = rig.profile.settings_for(role)
            reports[role] = bounded(
                role, lambda c=cam, s=settings: c.configure(s), limit, "take its settings"
            )
    warnings = [p for rep in reports.values() for p in rep.problems()]
    lset, rset = rig.profile.settings_for("left"), rig.profile.settings_for("right")
    same = {s for s in SETTINGS if wanted_text(lset, s) == wanted_text(rset, s)}
    warnings += compare(reports, same)
    return reports, warnings


def _virtual_extras(rig: Rig) -> dict[str, bytes]:
    """The ground truth a virtual rig's capture carries (as the desktop app writes it)."""
    extras = getattr(rig, "capture_extras", None)  # Rig.capture_extras: rig never imports sim
    return extras() if callable(extras) else {}


def capture_to_folder(
    rig: Rig,
    dest: str | Path,
    *,
    meta: dict | None = None,
    extra_files: dict[str, bytes] | None = None,
    slide: np.ndarray | None = None,
    configure: bool = True,
    on_armed=None,
) -> CaptureResult:
    """Take one stereo shot with ``rig`` and write it as the new capture folder ``dest``.

    Parameters
    ----------
    rig : Rig
    dest : path
        Must not exist (captures are never overwritten).
    meta : dict, optional
        Stored under ``meta`` in ``capture.json`` (with ``rig_qa``, ``trigger`` and
        ``camera_settings`` added).
    extra_files : dict, optional
        More files for the capture; a virtual rig adds its ground truth itself.
    slide : (H, W) uint8 ndarray, optional
        The slide to show; the profile's stripe pattern by default.
    configure : bool
        Set the cameras to the profile's settings first (and read them back).
    on_armed : callable, optional
        Wired release: called once both cameras wait for it.

    Returns
    -------
    CaptureResult

    Raises
    ------
    DeviceError
        A camera missing, one camera in two places, a battery nearly empty, a camera failing
        (then no capture folder exists, and the message says where the pictures that did
        arrive are kept).
    """
    dest = Path(dest)
    why = missing_message(rig)
    left, right, projector = rig.left, rig.right, rig.projector
    if why or left is None or right is None:
        raise DeviceError(f"cannot capture: {why}")
    if projector is None:
        raise DeviceError(
            "cannot capture: projector not available: switch it on and choose its screen"
        )
    twice = same_camera_twice(rig)
    if twice:
        raise DeviceError(f"cannot capture: {twice}")
    if dest.exists():
        from bctscan.errors import InputError

        raise InputError(f"capture folder {dest} already exists; captures are never overwritten")
    reports, warnings = configure_rig(rig) if configure else ({}, [])
    stereo = {"left": left, "right": right}
    trig = rig.profile.trigger
    check_batteries(stereo, trig.capture_timeout_s)
    if slide is None:
        slide = render_slide(rig.profile.pattern)
    try:
        try:
            projector.show(slide)
        except BctscanError:
            raise
        except Exception as exc:
            raise DeviceError(f"projector failed to show the slide: {exc}") from exc
        if rig.settle_s:
            time.sleep(rig.settle_s)
        try:
            shot, timing = trigger_pair(
                left,
                right,
                limit_s=trig.skew_limit_s,
                mode=trig.mode,
                capture_timeout_s=trig.capture_timeout_s,
                wired_timeout_s=trig.wired_timeout_s,
                on_armed=on_armed,
            )
        except PairFailure as failure:
            kept = ""
            if failure.frames:
                roles = " and ".join(failure.frames)
                try:
                    where = keep_incomplete(
                        dest, failure.frames, [str(e) for e in failure.errors.values()]
                    )
                    kept = (
                        f"the {roles} camera's picture is kept in {where} (no capture was written: "
                        "retake the pair)"
                    )
                except OSError as exc:
                    kept = (
                        f"the {roles} camera's picture could not be kept either "
                        f"({exc.strerror or exc})"
                    )
            raise DeviceError(failure.describe(kept)) from None
        side = None
        if rig.side is not None:
            try:
                side = rig.side.capture()
            except BctscanError as exc:
                warnings.append(f"side camera: no side view ({exc})")
    finally:
        try:
            projector.black()
        except Exception as exc:  # noqa: BLE001  the pictures are taken: a projector hiccup must not lose them
            log.warning("projector did not go black: %s", exc)
    shot = StereoShot(shot.left, shot.right, side, shot.skew_s)
    result_meta = dict(meta or {})
    extras = {**_virtual_extras(rig), **(extra_files or {})}
    partial = CaptureResult(None, timing, reports, warnings)  # type: ignore[arg-type]
    result_meta.update(
        {
            "rig_qa": partial.qa(),
            "trigger": timing.as_dict(),
            "camera_settings": {r: rep.as_dict() for r, rep in reports.items()},
        }
    )
    try:
        folder = write_capture(dest, shot, rig.profile, extra_files=extras, meta=result_meta)
    except OSError as exc:  # disk full, folder not writable: keep the pictures if at all possible
        frames = {
            "left": shot.left,
            "right": shot.right,
            **({"side": side} if side is not None else {}),
        }
        try:
            where = keep_incomplete(dest, frames, [f"writing the capture failed: {exc}"])
            kept = f"the pictures are kept in {where}"
        except OSError:
            kept = "the pictures could not be kept either"
        raise DeviceError(
            f"capture folder {dest} could not be written ({exc.strerror or exc}): free disk "
            f"space or choose another folder, then retake; {kept}"
        ) from None
    partial.folder = folder
    return partial


def missing_message(rig: Rig, notes: list[str] | None = None) -> str | None:
    """Why ``rig`` cannot take a stereo shot, in one line (None when both cameras are there).

    Tells apart no camera at all, one camera (naming it), and cameras whose serials the
    profile does not list.

    Parameters
    ----------
    rig : Rig
        The opened rig.
    notes : list of str, optional
        What opening the rig noted; those about a camera not found or not answering are
        added to the message.

    Returns
    -------
    str or None
        The message; None when both cameras are there.
    """
    have = [(r, c) for r, c in (("left", rig.left), ("right", rig.right)) if c is not None]
    lacking = [r for r, c in (("left", rig.left), ("right", rig.right)) if c is None]
    if not lacking:
        return None
    notes = [n for n in (notes or []) if "not found" in n or "does not answer" in n]
    extra = f" ({'; '.join(notes)})" if notes else ""
    if not have:
        return (
            "no camera found: switch both cameras on, set their USB mode to PTP, plug their "
            "cables into the computer and close any photo importer; bctscan rig list shows what "
            "is found" + extra
        )
    role, cam = have[0]
    who = f"{getattr(cam, 'model', '') or 'camera'} serial {getattr(cam, 'serial', '?')}"
    want = getattr(getattr(rig.profile, lacking[0], None), "serial", "")
    gone = f"the {lacking[0]} camera" + (f" (serial {want} in the rig profile)" if want else "")
    return (
        f"only one camera found (the {role} camera, {who}): {gone} is missing; switch it on, plug "
        "its cable in, and check its serial in the rig profile (bctscan rig list, bctscan rig "
        f"assign)" + extra
    )
