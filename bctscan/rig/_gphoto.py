"""DSLRs driven through libgphoto2 (python-gphoto2), satisfying the Camera protocol.

The python-gphoto2 wheel bundles libgphoto2 and its camera drivers, so no system package is
needed. It also ships libgphoto2's virtual USB camera: with ``VCAMERADIR`` set *before*
``gphoto2`` is first imported, a "Nikon DSC D750" appears on port ``usb:001,001`` that hands
out the JPEGs in that folder — the tests drive the real stack through it. It offers one
camera only (a second ``Camera`` on that port is the same body, same serial), no live view,
and only some of the scan settings (aperture, shutter, autofocus, capture target).

Every failing gphoto2 call becomes a :class:`bctscan.rig._faults.CameraFault` naming the
camera, what failed and what to do.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
import warnings

import numpy as np

from bctscan.errors import DeviceError
from bctscan.rig._devices import CameraStatus, Frame
from bctscan.rig._faults import (
    DISCONNECTED,
    GP_ERROR,
    GP_ERROR_NOT_SUPPORTED,
    GP_ERROR_TIMEOUT,
    CameraFault,
    camera_error,
    is_busy,
)
from bctscan.rig._profile import CameraSettings, parse_shutter
from bctscan.rig._settings import SettingsReport, apply_settings, read_settings

log = logging.getLogger(__name__)

#: A capture that answers "busy" is retried this often, this far apart (s).
BUSY_RETRIES, BUSY_WAIT_S = 3, 0.5


def _gp():
    try:
        import gphoto2 as gp  # imported lazily: loading camera drivers takes a moment
    except ImportError as exc:  # pragma: no cover - gphoto2 is a hard dependency
        raise DeviceError(f"gphoto2 is not installed ({exc}); reinstall bctscan") from None
    return gp


def list_cameras() -> list[tuple[str, str]]:
    """Connected gphoto2 cameras as ``(model, port)`` pairs.

    Returns
    -------
    list of tuple of (str, str)
        E.g. ``[("Nikon DSC D70s", "usb:001,004")]``.
    """
    gp = _gp()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # CameraList iteration
        try:
            return [(str(m), str(p)) for m, p in gp.Camera.autodetect()]
        except gp.GPhoto2Error as exc:
            log.warning("gphoto2 autodetect failed: %s", exc)
            return []


#: Kept for callers of the old name.
_parse_shutter = parse_shutter


class GPhoto2Camera:
    """One DSLR on a USB port.

    Parameters
    ----------
    port : str, optional
        gphoto2 port (``"usb:001,004"``); the first camera found if omitted.
    name : str
        Role name for messages (``"left"``, ``"right"``, ``"side"``).
    device : gphoto2.Camera, optional
        An un-initialised ``gphoto2.Camera`` (or a stand-in with its methods) to drive instead
        of a new one; tests pass a wrapper that raises libgphoto2's errors.

    Raises
    ------
    CameraFault
        If no camera answers on the port; the message says to check the cable and power.
    """

    def __init__(self, port: str | None = None, name: str = "camera", *, device=None) -> None:
        gp = _gp()
        self.name = name
        self.port = port
        self._lock = threading.Lock()
        self._camera = device if device is not None else gp.Camera()
        self._no_preview = False
        self.settings_report: SettingsReport | None = None
        try:
            if port is not None:
                ports = gp.PortInfoList()
                ports.load()
                self._camera.set_port_info(ports[ports.lookup_path(port)])
            self._camera.init()
            abilities = self._camera.get_abilities()
        except gp.GPhoto2Error as exc:
            fault = camera_error(exc, role=name, port=port, doing="be reached")
            if exc.code not in (GP_ERROR_TIMEOUT,):
                fault = CameraFault(
                    f"{name} camera{' on ' + port if port else ''} does not answer ({exc.string}, "
                    f"gphoto2 error {exc.code}); check that it is switched on, in PTP mode, and "
                    "its USB cable is plugged in",
                    role=name,
                    code=exc.code,
                    kind=fault.kind,
                )
            raise fault from None
        self.model = str(abilities.model)
        self.abilities_preview = bool(abilities.operations & gp.GP_OPERATION_CAPTURE_PREVIEW)
        self.serial = self._config_value("serialnumber") or f"{self.model}@{port or 'auto'}"

    # -- small helpers ---------------------------------------------------------------------

    def _fault(self, exc, doing: str, kept: str = "") -> CameraFault:
        return camera_error(
            exc, role=self.name, model=self.model, port=self.port, doing=doing, kept=kept
        )

    def _config_value(self, key: str) -> str | None:
        gp = _gp()
        try:
            return str(self._camera.get_single_config(key).get_value())
        except gp.GPhoto2Error as exc:
            if exc.code in DISCONNECTED or exc.code == GP_ERROR_TIMEOUT:
                raise self._fault(exc, f"report its {key}") from None
            return None

    # -- settings --------------------------------------------------------------------------

    def configure(self, settings: CameraSettings) -> SettingsReport:
        """Set the scan settings and read them back.

        See :func:`bctscan.rig._settings.apply_settings`.

        Parameters
        ----------
        settings : CameraSettings
            The settings wanted (those left None are not touched).

        Returns
        -------
        SettingsReport
            What the camera accepted, per setting; also kept as ``settings_report`` and
            recorded with every frame.
        """
        with self._lock:
            self.settings_report = apply_settings(
                self._camera,
                _gp(),
                settings,
                role=self.name,
                model=self.model,
                serial=self.serial,
                port=self.port,
            )
        return self.settings_report

    def read_settings(self) -> SettingsReport:
        """The scan settings as the camera has them now, changing nothing.

        Returns
        -------
        SettingsReport
        """
        with self._lock:
            return read_settings(
                self._camera,
                _gp(),
                role=self.name,
                model=self.model,
                serial=self.serial,
                port=self.port,
            )

    # -- capture ---------------------------------------------------------------------------

    def _trigger(self):
        """Fire the shutter (retrying while the camera is busy); the new file's camera path."""
        gp = _gp()
        for attempt in range(BUSY_RETRIES + 1):
            try:
                return self._camera.capture(gp.GP_CAPTURE_IMAGE)
            except gp.GPhoto2Error as exc:
                if is_busy(exc) and attempt < BUSY_RETRIES:
                    time.sleep(BUSY_WAIT_S)
                    continue
                raise self._fault(exc, "take a picture") from None

    def download(self, folder: str, name: str) -> tuple[bytes, dict]:
        """Download a file from the camera, exactly as it wrote it.

        Parameters
        ----------
        folder : str
            The file's folder on the camera.
        name : str
            The file's name.

        Returns
        -------
        data : bytes
        info : dict
            ``camera_file`` (its path on the camera), ``file_mtime`` (the camera's clock,
            seconds since the epoch, where it reports one), ``downloaded`` (host clock, s).

        Raises
        ------
        CameraFault
            If the download fails; the message says the picture is still on the camera
            (when it was written to the card) or has to be retaken.
        """
        gp = _gp()
        path = f"{folder.rstrip('/')}/{name}"
        try:
            cam_file = self._camera.file_get(folder, name, gp.GP_FILE_TYPE_NORMAL)
            data = bytes(memoryview(cam_file.get_data_and_size()))
        except gp.GPhoto2Error as exc:
            where = (
                f"the picture may still be on the camera as {path} (if it writes to its card); "
                "nothing was saved for this shot: retake it"
            )
            raise self._fault(exc, "download the picture", kept=where) from None
        if not data:
            raise CameraFault(
                f"{self.name} camera ({self.model}) sent an empty file for {path}: retake",
                role=self.name,
                code=None,
                kind="failed",
            )
        mtime = None
        with contextlib.suppress(gp.GPhoto2Error, AttributeError):
            mtime = int(self._camera.file_get_info(folder, name).file.mtime) or None
        return data, {"camera_file": path, "file_mtime": mtime, "downloaded": time.time()}

    def _frame(self, data: bytes, name: str, t_trigger: float, t_file: float, info: dict) -> Frame:
        suffix = "." + name.rsplit(".", 1)[-1].lower() if "." in name else ".jpg"
        rep = self.settings_report
        if rep is not None:
            shutter, iso = rep.value("shutter"), rep.value("iso")
        else:  # not configured: ask (the picture is already downloaded, so never fail here)
            try:
                shutter, iso = self._config_value("shutterspeed"), self._config_value("iso")
            except CameraFault:
                shutter = iso = None
        extra = {
            "model": self.model,
            "port": self.port,
            "role": self.name,
            "trigger_time": t_trigger,
            "file_time": t_file,
            "capture_call_s": round(t_file - t_trigger, 6),
            "download_s": round(info["downloaded"] - t_file, 6),
            **info,
        }
        if rep is not None:
            extra["settings"] = {r.setting: r.value for r in rep.results}
            extra["settings_problems"] = rep.problems()
        return Frame(
            data=data,
            suffix=".jpg" if suffix == ".jpeg" else suffix,
            timestamp=t_trigger,
            serial=self.serial,
            exposure_s=parse_shutter(shutter) if shutter else None,
            iso=int(float(iso)) if iso and str(iso).replace(".", "", 1).isdigit() else None,
            extra=extra,
        )

    def capture(self) -> Frame:
        """Trigger the shutter and download the image as the camera wrote it.

        ``Frame.timestamp`` is the trigger time; ``extra`` holds ``file_time`` (when the
        camera reported the new file, host clock), the download time and the settings the
        camera had, all in seconds since the epoch.

        Returns
        -------
        Frame
        """
        with self._lock:
            t0 = time.time()
            path = self._trigger()
            t1 = time.time()
            data, info = self.download(path.folder, path.name)
            return self._frame(data, path.name, t0, t1, info)

    def drain_events(self, max_s: float = 1.0) -> None:
        """Read and drop the camera's pending events (so an old file is not taken for a new one).

        Parameters
        ----------
        max_s : float, default 1.0
            Give up draining after this long, s.
        """
        gp = _gp()
        end = time.monotonic() + max_s
        with self._lock:
            while time.monotonic() < end:
                try:
                    kind, _ = self._camera.wait_for_event(10)
                except gp.GPhoto2Error as exc:
                    raise self._fault(exc, "be armed for the wired release") from None
                if kind == gp.GP_EVENT_TIMEOUT:
                    return

    def wait_for_file(
        self, timeout_s: float, t_armed: float | None = None, cancel: threading.Event | None = None
    ) -> Frame:
        """Wait for a new file from a release not made over USB (wired remote), and download it.

        Parameters
        ----------
        timeout_s : float
            How long to wait for the file, s.
        t_armed : float, optional
            When the camera was armed (host clock, s); recorded as the trigger time.
        cancel : threading.Event, optional
            Set to stop waiting (the other camera failed).

        Returns
        -------
        Frame
            As :meth:`capture` gives it, ``t_armed`` as the trigger time.

        Raises
        ------
        CameraFault
            ``kind="timeout"`` if no file arrives in time; the message says to check the
            release cable and the camera's release mode.
        """
        gp = _gp()
        t_armed = time.time() if t_armed is None else t_armed
        end = time.monotonic() + timeout_s
        with self._lock:
            while True:
                left_ms = int((end - time.monotonic()) * 1000)
                if cancel is not None and cancel.is_set():
                    raise CameraFault(
                        f"{self.name} camera: stopped waiting for the wired release (the other "
                        "camera failed)",
                        role=self.name,
                        code=None,
                        kind="cancelled",
                    )
                if left_ms <= 0:
                    raise CameraFault(
                        f"{self.name} camera ({self.model}) took no picture within {timeout_s:g} s "
                        "of arming: check that the wired release is plugged into it, the camera "
                        "is in single-shot release mode and awake, then press the release again",
                        role=self.name,
                        code=GP_ERROR_TIMEOUT,
                        kind="timeout",
                    )
                try:
                    kind, data = self._camera.wait_for_event(min(left_ms, 200))
                except gp.GPhoto2Error as exc:
                    raise self._fault(exc, "report the new picture") from None
                if kind == gp.GP_EVENT_FILE_ADDED:
                    t_file = time.time()
                    payload, info = self.download(data.folder, data.name)
                    return self._frame(payload, data.name, t_armed, t_file, info)

    # -- status and preview ----------------------------------------------------------------

    def status(self) -> CameraStatus:
        """Battery and free card space as the camera reports them.

        A camera gone from the bus gives ``connected=False`` with the reason in ``message``.

        Returns
        -------
        CameraStatus

        Raises
        ------
        CameraFault
            If the camera answers too slowly (time-out): the status bar shows it as not responding.
        """
        gp = _gp()
        try:
            battery = self._config_value("batterylevel")
        except CameraFault as fault:
            if fault.kind == "disconnected":
                return CameraStatus(False, model=self.model, serial=self.serial, message=str(fault))
            raise
        digits = (battery or "").strip().rstrip("%").strip()
        pct = int(float(digits)) if digits.replace(".", "", 1).isdigit() else None
        free_mb = None
        try:
            infos = self._camera.get_storageinfo()
            if infos:
                free_mb = sum(s.freekbytes for s in infos) / 1024.0
        except gp.GPhoto2Error as exc:
            if exc.code in DISCONNECTED or exc.code == GP_ERROR_TIMEOUT:
                card_fault = self._fault(exc, "report its card")
                if card_fault.kind == "disconnected":
                    return CameraStatus(
                        False, model=self.model, serial=self.serial, message=str(card_fault)
                    )
                raise card_fault from None
        return CameraStatus(
            True, model=self.model, serial=self.serial, battery_percent=pct, card_free_mb=free_mb
        )

    @property
    def has_live_preview(self) -> bool:
        """False once the camera has said it has no live view (or never offered one).

        Returns
        -------
        bool
        """
        return self.abilities_preview and not self._no_preview

    def preview_jpeg(self) -> bytes | None:
        """One live-view frame as the camera encodes it (JPEG), or None where it has no live view.

        Returns
        -------
        bytes or None
            The JPEG file's bytes.

        Raises
        ------
        CameraFault
            If the camera is gone or stops answering.
        """
        gp = _gp()
        if not self.has_live_preview:
            return None
        try:
            with self._lock:
                cam_file = self._camera.capture_preview()
                return bytes(memoryview(cam_file.get_data_and_size()))
        except gp.GPhoto2Error as exc:
            # bodies without live view answer "not supported" (some drivers a plain GP_ERROR)
            if exc.code in (GP_ERROR_NOT_SUPPORTED, GP_ERROR):
                log.info("%s camera (%s) gives no live view: %s", self.name, self.model, exc)
                self._no_preview = True
                return None
            raise self._fault(exc, "show its live view") from None

    def preview(self) -> np.ndarray | None:
        """A live-view frame.

        Returns
        -------
        (H, W, 3) uint8 ndarray or None
            RGB; None where the camera has no live view (or the frame cannot be decoded).
        """
        import cv2

        data = self.preview_jpeg()
        if data is None:
            return None
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        return None if img is None else img[:, :, ::-1].copy()

    def close(self) -> None:
        """Release the camera (a camera already gone is not an error)."""
        gp = _gp()
        with contextlib.suppress(gp.GPhoto2Error):
            self._camera.exit()
