"""A ``gphoto2.Camera`` wrapper that injects libgphoto2's real errors where the virtual camera cannot.

libgphoto2's virtual USB camera never gets busy, fills its card, loses its cable or times
out. :class:`FaultyCamera` wraps a real ``gphoto2.Camera`` (on the virtual camera's port) and
raises ``gphoto2.GPhoto2Error`` with libgphoto2's own result codes (``GP_ERROR_CAMERA_BUSY``,
``GP_ERROR_NO_SPACE``, ``GP_ERROR_IO_USB_FIND``, ``GP_ERROR_IO``, ``GP_ERROR_TIMEOUT``) from
the calls named, exactly as the driver would; every other call goes to the real camera. It
can also report another serial number (a second body on the one virtual port) or battery level.

Imported by the tests' subprocesses (which set ``VCAMERADIR`` before importing gphoto2).
"""

from __future__ import annotations

import time

import gphoto2 as gp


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

    def __init__(self, inner, faults=None, *, serial=None, battery=None, delay_s=0.0, delays=None) -> None:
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
        return self._inner.get_single_config(name)

    def wait_for_event(self, timeout_ms):
        """The wired release: when ``fire`` is set, the real camera takes a picture first (as a
        remote release cable would make it), so the event that follows is libgphoto2's own."""
        self._check("wait_for_event")
        if self.fire:
            self.fire = False
            self._inner.trigger_capture()
        return self._inner.wait_for_event(timeout_ms)

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            self._check(name)
            return attr(*args, **kwargs)

        return call
