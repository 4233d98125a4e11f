"""A ``gphoto2.Camera`` wrapper: libgphoto2's real errors where the virtual camera has none.

libgphoto2's virtual USB camera never gets busy, fills its card, loses its cable or times
out. :class:`FaultyCamera` wraps a real ``gphoto2.Camera`` (on the virtual camera's port) and
raises ``gphoto2.GPhoto2Error`` with libgphoto2's own result codes (``GP_ERROR_CAMERA_BUSY``,
``GP_ERROR_NO_SPACE``, ``GP_ERROR_IO_USB_FIND``, ``GP_ERROR_IO``, ``GP_ERROR_TIMEOUT``) from
the calls named, exactly as the driver would; every other call goes to the real camera. It
can also report another serial number (a second body on the one virtual port) or battery level.

Imported by the tests' subprocesses (which set ``VCAMERADIR`` before importing gphoto2).
"""

from __future__ import annotations

import threading
import time

import gphoto2 as gp

#: libgphoto2's virtual camera keeps state shared by every connection in one process (its
#: 26-picture limit is shared too), and two connections calling it at the same instant now and
#: then get GP_ERROR (-1, "Unspecified error"). Real bodies are separate devices; the wrapper
#: lets one call at a time into the emulator, so the tests see the rig's behaviour, not that race.
_EMULATOR = threading.Lock()


class _Value:
    """A stand-in config widget holding one text value (serial number, battery level)."""

    def __init__(self, value: str) -> None:
        self._value = value

    def get_value(self) -> str:
        return self._value


class FaultyCamera:
    """Wrap ``inner`` (an un-initialised ``gphoto2.Camera``).

    Parameters
    ----------
    inner : gphoto2.Camera
    faults : dict of method name -> list of int or None
        Per call of that method, in order, the libgphoto2 error code to raise (None: let the
        call through); the last entry repeats. ``"*"`` applies to every method but ``init``.
    serial, battery : str, optional
        Reported for ``serialnumber`` and ``batterylevel`` instead of the camera's own.
    delay_s : float
        Sleep before each faulty call (a camera that answers slowly).
    delays : dict of method name -> float, optional
        Sleep this long (s) before each call of that method, then let it through (a camera
        slow to release its shutter).
    """

    def __init__(
        self, inner, faults=None, *, serial=None, battery=None, delay_s=0.0, delays=None
    ) -> None:
        self._inner = inner
        self._faults = {k: list(v) for k, v in (faults or {}).items()}
        self._serial, self._battery = serial, battery
        self._delay_s = delay_s
        self._delays = dict(delays or {})
        self.calls: dict[str, int] = {}
        #: Set to True to fire the shutter at the next ``wait_for_event`` (a wired release).
        self.fire = False

    def _check(self, name: str) -> None:
        n = self.calls.get(name, 0)
        self.calls[name] = n + 1
        if name in self._delays:
            time.sleep(self._delays[name])
        plan = self._faults.get(name)
        if plan is None and name != "init":
            plan = self._faults.get("*")
        if not plan:
            return
        code = plan[min(n, len(plan) - 1)]
        if code is not None:
            if self._delay_s:
                time.sleep(self._delay_s)
            raise gp.GPhoto2Error(code)

    def get_single_config(self, name):
        self._check("get_single_config")
        if name == "serialnumber" and self._serial is not None:
            return _Value(self._serial)
        if name == "batterylevel" and self._battery is not None:
            return _Value(self._battery)
        with _EMULATOR:
            return self._inner.get_single_config(name)

    def wait_for_event(self, timeout_ms):
        """The wired release: when ``fire`` is set, the real camera takes a picture first (as a
        remote release cable would make it), so the event that follows is libgphoto2's own."""
        self._check("wait_for_event")
        with _EMULATOR:
            if self.fire:
                self.fire = False
                self._inner.trigger_capture()
        end = time.monotonic() + timeout_ms / 1000
        while True:  # short waits, so the other connection gets its turn
            with _EMULATOR:
                kind, data = self._inner.wait_for_event(min(20, timeout_ms))
            if kind != gp.GP_EVENT_TIMEOUT or time.monotonic() >= end:
                return kind, data

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            self._check(name)
            with _EMULATOR:
                return attr(*args, **kwargs)

        return call
