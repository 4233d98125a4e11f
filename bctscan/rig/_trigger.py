"""Releasing both cameras together and measuring how together they were.

Two ways: over USB (two threads released by one barrier each call ``capture()``), or by a
wired remote release (each camera is armed, then the software waits for both new files). Each
camera's trigger time (host clock when the release was sent, or when it was armed) and file
time (host clock when the camera reported the new file) are recorded; the pair's skew is the
larger of the two differences, an estimate of how far apart the exposures were: a camera
hunting for focus or waking from sleep shows as a late file, not a late trigger.

When one camera fails, the other's picture is not lost: the caller keeps it
(:func:`bctscan.rig._capture_folder.keep_incomplete`) and the error says where.
"""

from __future__ import annotations

import functools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeGuard

from bctscan.errors import BctscanError, DeviceError
from bctscan.rig._devices import Camera, Frame
from bctscan.rig._faults import CameraFault
from bctscan.rig._rig import StereoShot

#: A camera reporting this much battery or less is not triggered, %.
BATTERY_EMPTY_PERCENT = 5


@dataclass(frozen=True)
class PairTiming:
    """When each camera fired, and the verdict on the skew.

    Attributes
    ----------
    trigger_s : dict of role -> float
        Trigger (or arming) time per camera, host clock, seconds since the epoch.
    file_s : dict of role -> float
        When each camera reported its new file, host clock, s.
    trigger_skew_s, file_skew_s : float
        Differences between left and right, s.
    skew_s : float
        ``max(trigger_skew_s, file_skew_s)``, s: what is checked against ``limit_s``.
    limit_s : float
        The profile's limit, s.
    mode : str
        ``"usb"`` or ``"wired"``.
    """

    trigger_s: dict
    file_s: dict
    trigger_skew_s: float
    file_skew_s: float
    skew_s: float
    limit_s: float
    mode: str

    @property
    def ok(self) -> bool:
        """True when ``skew_s`` is within ``limit_s``.

        Returns
        -------
        bool
        """
        return self.skew_s <= self.limit_s

    @property
    def message(self) -> str:
        """One line: the verdict and, when the skew is too large, what to do.

        Returns
        -------
        str
        """
        ms = self.skew_s * 1000
        if self.ok:
            return (
                f"both cameras fired together ({ms:.0f} ms apart, "
                f"limit {self.limit_s * 1000:.0f} ms)"
            )
        return (
            f"the cameras fired {ms:.0f} ms apart (trigger {self.trigger_skew_s * 1000:.0f} ms, "
            f"file {self.file_skew_s * 1000:.0f} ms; limit {self.limit_s * 1000:.0f} ms): "
            "breathing moves the chest in that time. Set both lenses and bodies to manual focus, "
            "disable auto power off, give both cameras the same settings and their own USB port "
            "on the computer (or use the wired release), then retake"
        )

    def as_dict(self) -> dict:
        """JSON form.

        Returns
        -------
        dict
            The fields, ``ok`` and ``message``, plus per camera ``lag_s`` (file time minus
            trigger time) and ``offset_s`` (file time minus the earlier camera's), s.
        """
        first = min(self.file_s.values())
        return {
            "mode": self.mode,
            "trigger_s": self.trigger_s,
            "file_s": self.file_s,
            "lag_s": {r: self.file_s[r] - self.trigger_s[r] for r in self.file_s},
            "offset_s": {r: t - first for r, t in self.file_s.items()},
            "trigger_skew_s": self.trigger_skew_s,
            "file_skew_s": self.file_skew_s,
            "skew_s": self.skew_s,
            "limit_s": self.limit_s,
            "ok": self.ok,
            "message": self.message,
        }


class PairFailure(DeviceError):
    """One or both stereo cameras failed.

    Parameters
    ----------
    errors : dict of role -> BctscanError
        What went wrong on each failed camera (each message says what to do).
    frames : dict of role -> Frame
        The pictures that did arrive: the caller keeps them and says where.

    Attributes
    ----------
    errors : dict of role -> BctscanError
        As given.
    frames : dict of role -> Frame
        As given.
    """

    def __init__(self, errors: dict, frames: dict) -> None:
        self.errors = errors
        self.frames = frames
        super().__init__(self.describe())

    def describe(self, kept: str = "") -> str:
        """The message, with where the arrived pictures were put appended.

        Parameters
        ----------
        kept : str, optional
            Where the arrived pictures were put (in words); ``""``: nothing to add.

        Returns
        -------
        str
            The failed cameras' messages, joined by ``"; "``.
        """
        parts = [str(e) for e in self.errors.values()]
        if kept:
            parts.append(kept)
        return "; ".join(parts)


def _times(frame: Frame) -> tuple[float, float]:
    t = float(frame.timestamp)
    return t, float(frame.extra.get("file_time", t)) if isinstance(frame.extra, dict) else t


def pair_timing(left: Frame, right: Frame, limit_s: float, mode: str = "usb") -> PairTiming:
    """The :class:`PairTiming` of two frames (their ``timestamp`` and ``extra['file_time']``).

    Parameters
    ----------
    left, right : Frame
        The pair's frames.
    limit_s : float
        The profile's skew limit, s.
    mode : str, default "usb"
        ``"usb"`` or ``"wired"`` (then only the file times count: both were armed at once).

    Returns
    -------
    PairTiming
    """
    (lt, lf), (rt, rf) = _times(left), _times(right)
    ts, fs = abs(lt - rt), abs(lf - rf)
    if mode == "wired":
        ts = 0.0  # both armed by the software at once: only the files tell when they fired
    return PairTiming(
        {"left": lt, "right": rt}, {"left": lf, "right": rf}, ts, fs, max(ts, fs), limit_s, mode
    )


def bounded(role: str, fn, timeout_s: float, doing: str):
    """``fn()`` in a helper thread, given up after ``timeout_s`` (a USB call that never returns).

    Parameters
    ----------
    role : str
        The camera's role, for the message and the thread's name.
    fn : callable
        The camera call, without arguments.
    timeout_s : float
        How long to wait, s.
    doing : str
        What the call does, for the message (e.g. ``"report its battery"``).

    Returns
    -------
    object
        What ``fn`` returned.

    Raises
    ------
    CameraFault
        ``kind="timeout"`` naming the camera and what it was doing, when ``fn`` hangs;
        whatever ``fn`` raised otherwise.
    """
    box: dict = {}

    def run():
        try:
            box["value"] = fn()
        except BaseException as exc:  # noqa: BLE001  re-raised in the caller's thread
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True, name=f"{role}-{doing}")
    t.start()
    t.join(timeout_s)
    if t.is_alive():
        raise CameraFault(
            f"{role} camera did not {doing} within {timeout_s:g} s (it hangs on USB): switch it "
            "off and on, plug it straight into the computer, then try again",
            role=role,
            code=None,
            kind="timeout",
        )
    if "error" in box:
        raise box["error"]
    return box.get("value")


def check_batteries(cameras: dict[str, Camera], timeout_s: float = 30.0) -> None:
    """Refuse to trigger when a camera's battery is about to die mid-shot.

    Parameters
    ----------
    cameras : dict of role -> Camera
        The cameras to ask.
    timeout_s : float, default 30.0
        How long each camera may take to report, s.

    Raises
    ------
    CameraFault
        ``kind="battery"`` naming the camera and its charge; ``kind="disconnected"`` for a
        camera that reports itself disconnected; ``kind="timeout"`` for one that does not
        answer.
    """
    for role, cam in cameras.items():
        st = bounded(role, cam.status, timeout_s, "report its battery")
        if not st.connected:
            raise CameraFault(
                f"{role} camera is not connected ({st.message}): reconnect it and retake",
                role=role,
                code=None,
                kind="disconnected",
            )
        if st.battery_percent is not None and st.battery_percent <= BATTERY_EMPTY_PERCENT:
            raise CameraFault(
                f"{role} camera battery is nearly empty ({st.battery_percent}%): put in a "
                "charged battery (or the mains adapter) before capturing; nothing was taken",
                role=role,
                code=None,
                kind="battery",
            )


def _run_both(
    jobs: dict[str, Callable[[], Frame]], timeout_s: float, cancel: threading.Event | None = None
) -> tuple[dict[str, Frame], dict[str, BaseException]]:
    """Run ``jobs`` (role -> callable) in threads released together; (frames, errors) by role."""
    barrier = threading.Barrier(len(jobs))
    frames: dict[str, Frame] = {}
    errors: dict[str, BaseException] = {}

    def run(role: str, fn: Callable[[], Frame]) -> None:
        try:
            barrier.wait(timeout=10)
            frames[role] = fn()
        except BaseException as exc:  # noqa: BLE001  reported with the camera's name below
            errors[role] = exc
            if cancel is not None:
                cancel.set()

    threads = {
        role: threading.Thread(target=run, args=(role, fn), daemon=True, name=f"shoot-{role}")
        for role, fn in jobs.items()
    }
    for t in threads.values():
        t.start()
    deadline = time.monotonic() + timeout_s
    for t in threads.values():
        t.join(max(0.0, deadline - time.monotonic()))
    for role, t in threads.items():
        if t.is_alive() and role not in frames and role not in errors:
            errors[role] = CameraFault(
                f"{role} camera did not deliver its picture within {timeout_s:g} s (it hangs, or "
                "answers very slowly): switch it off and on, plug it straight into the computer, "
                "then retake",
                role=role,
                code=None,
                kind="timeout",
            )
    return frames, errors


def _named(role: str, exc: BaseException) -> BaseException:
    if isinstance(exc, BctscanError):
        return exc
    return DeviceError(
        f"{role} camera failed ({type(exc).__name__}: {exc}): switch it off and on, then retake"
    )


class _WiredCamera(Camera, Protocol):
    """A camera that can be armed and then released by a wired remote (gphoto2 bodies)."""

    def drain_events(self, max_s: float = 1.0) -> None: ...

    def wait_for_file(
        self, timeout_s: float, t_armed: float | None = None, cancel: threading.Event | None = None
    ) -> Frame: ...


def _releases_by_wire(cam: Camera) -> TypeGuard[_WiredCamera]:
    """True for a camera that offers the wired release (it has ``wait_for_file``)."""
    return hasattr(cam, "wait_for_file")


def trigger_pair(
    left: Camera,
    right: Camera,
    *,
    limit_s: float,
    mode: str = "usb",
    capture_timeout_s: float = 30.0,
    wired_timeout_s: float = 30.0,
    on_armed: Callable[[], object] | None = None,
) -> tuple[StereoShot, PairTiming]:
    """Release both cameras and download both pictures.

    Parameters
    ----------
    left, right : Camera
        For ``mode="wired"`` they must offer ``drain_events()`` and ``wait_for_file()``
        (:class:`bctscan.rig.GPhoto2Camera` does).
    limit_s : float
        Skew limit, s (recorded in the timing; exceeding it is the caller's QA failure).
    mode : {"usb", "wired"}
    capture_timeout_s : float
        USB mode: a camera not done this long after the trigger is failed, s.
    wired_timeout_s : float
        Wired mode: how long to wait for the release and both files, s.
    on_armed : callable, optional
        Called once both cameras are armed (wired mode), e.g. to tell the operator to press.

    Returns
    -------
    shot : StereoShot
        ``skew_s`` is the timing's ``skew_s``.
    timing : PairTiming

    Raises
    ------
    PairFailure
        If either camera failed; ``frames`` holds the pictures that did arrive.
    """
    if mode not in ("usb", "wired"):
        raise DeviceError(f"unknown trigger mode {mode!r}: use usb or wired")
    cams = {"left": left, "right": right}
    if mode == "usb":
        frames, errors = _run_both({r: c.capture for r, c in cams.items()}, capture_timeout_s)
    else:
        wired: dict[str, _WiredCamera] = {}
        for role, cam in cams.items():
            if not _releases_by_wire(cam):
                raise DeviceError(
                    f"the {role} camera ({type(cam).__name__}) cannot be released by wire: "
                    "the wired release needs gphoto2 cameras; set trigger.mode to usb"
                )
            wired[role] = cam
        for wcam in wired.values():
            wcam.drain_events()
        t_armed = time.time()
        if on_armed is not None:
            on_armed()
        cancel = threading.Event()
        frames, errors = _run_both(
            {
                r: functools.partial(c.wait_for_file, wired_timeout_s, t_armed, cancel)
                for r, c in wired.items()
            },
            wired_timeout_s + 30.0,
            cancel,
        )
    if errors:
        # a camera told to stop waiting because the other failed is not at fault itself
        errors = {
            r: e for r, e in errors.items() if getattr(e, "kind", "") != "cancelled"
        } or errors
        raise PairFailure({r: _named(r, e) for r, e in errors.items()}, dict(frames))
    timing = pair_timing(frames["left"], frames["right"], limit_s, mode)
    return StereoShot(frames["left"], frames["right"], None, timing.skew_s), timing
