"""DSLRs driven through libgphoto2 (python-gphoto2), satisfying the Camera protocol.

The python-gphoto2 wheel bundles libgphoto2 and its camera drivers, so no system package is
needed. It also ships libgphoto2's virtual USB camera: with ``VCAMERADIR`` set *before*
``gphoto2`` is first imported, a "Nikon DSC D750" appears that hands out the JPEGs in that
folder — the tests drive the real stack through it.
"""

from __future__ import annotations

import logging
import threading
import time
import warnings

import numpy as np

from bctscan.errors import DeviceError
from bctscan.rig.devices import CameraStatus, Frame

log = logging.getLogger(__name__)


def _gp():
    try:
        import gphoto2 as gp  # imported lazily: loading camera drivers takes a moment
    except ImportError as exc:  # pragma: no cover - gphoto2 is a hard dependency
        raise DeviceError(f"gphoto2 is not installed ({exc}); reinstall bctscan") from None
    return gp


def list_cameras() -> list[tuple[str, str]]:
    """Connected gphoto2 cameras as ``(model, port)`` pairs, e.g. ``("Nikon DSC D70s", "usb:001,004")``."""
    gp = _gp()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # CameraList iteration
        try:
            return [(str(m), str(p)) for m, p in gp.Camera.autodetect()]
        except gp.GPhoto2Error as exc:
            log.warning("gphoto2 autodetect failed: %s", exc)
            return []


def _parse_shutter(text: str) -> float | None:
    """'1/125', '0.0100s', '2' -> seconds."""
    t = text.strip().rstrip("s")
    try:
        if "/" in t:
            num, den = t.split("/", 1)
            return float(num) / float(den)
        return float(t)
    except ValueError:
        return None


class GPhoto2Camera:
    """One DSLR on a USB port.

    Parameters
    ----------
    port : str, optional
        gphoto2 port (``"usb:001,004"``); the first camera found if omitted.
    name : str
        Role name for messages (``"left"``, ``"right"``, ``"side"``).

    Raises
    ------
    DeviceError
        If no camera answers on the port; the message says to check the cable and power.
    """

    def __init__(self, port: str | None = None, name: str = "camera") -> None:
        gp = _gp()
        self.name = name
        self.port = port
        self._lock = threading.Lock()
        self._camera = gp.Camera()
        try:
            if port is not None:
                ports = gp.PortInfoList()
                ports.load()
                self._camera.set_port_info(ports[ports.lookup_path(port)])
            self._camera.init()
        except gp.GPhoto2Error as exc:
            raise DeviceError(
                f"{name} camera{' on ' + port if port else ''} does not answer ({exc.string}); "
                "check that it is switched on, in PTP mode, and its USB cable is plugged in"
            ) from None
        self.model = self._camera.get_abilities().model
        self.serial = self._config_value("serialnumber") or f"{self.model}@{port or 'auto'}"

    def _config_value(self, key: str) -> str | None:
        gp = _gp()
        try:
            return str(self._camera.get_single_config(key).get_value())
        except gp.GPhoto2Error:
            return None

    def capture(self) -> Frame:
        """Trigger the shutter and download the image as the camera wrote it."""
        gp = _gp()
        with self._lock:
            t0 = time.time()
            try:
                path = self._camera.capture(gp.GP_CAPTURE_IMAGE)
                t1 = time.time()
                cam_file = self._camera.file_get(path.folder, path.name, gp.GP_FILE_TYPE_NORMAL)
                data = bytes(memoryview(cam_file.get_data_and_size()))
            except gp.GPhoto2Error as exc:
                raise DeviceError(
                    f"{self.name} camera ({self.model}) failed to take a picture ({exc.string}); "
                    "check the lens cap, focus mode (manual) and memory card"
                ) from None
            shutter = self._config_value("shutterspeed")
            iso = self._config_value("iso")
        suffix = "." + path.name.rsplit(".", 1)[-1].lower() if "." in path.name else ".jpg"
        return Frame(
            data=data, suffix=".jpg" if suffix == ".jpeg" else suffix, timestamp=t0,
            serial=self.serial, exposure_s=_parse_shutter(shutter) if shutter else None,
            iso=int(iso) if iso and iso.isdigit() else None,
            extra={"model": self.model, "port": self.port, "camera_file": f"{path.folder}/{path.name}",
                   "capture_call_s": t1 - t0},
        )

    def status(self) -> CameraStatus:
        """Battery and free card space as the camera reports them."""
        gp = _gp()
        battery = self._config_value("batterylevel")
        pct = int(battery.rstrip("%")) if battery and battery.rstrip("%").isdigit() else None
        free_mb = None
        try:
            infos = self._camera.get_storageinfo()
            if infos:
                free_mb = sum(s.freekbytes for s in infos) / 1024.0
        except gp.GPhoto2Error:
            pass
        return CameraStatus(True, model=self.model, serial=self.serial,
                            battery_percent=pct, card_free_mb=free_mb)

    def preview(self) -> np.ndarray | None:
        """Live-view frame (H, W, 3) uint8 RGB, or None where the camera has no live view."""
        gp = _gp()
        import cv2

        try:
            with self._lock:
                cam_file = self._camera.capture_preview()
                data = bytes(memoryview(cam_file.get_data_and_size()))
        except gp.GPhoto2Error:
            return None
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        return None if img is None else img[:, :, ::-1].copy()

    def close(self) -> None:
        gp = _gp()
        try:
            self._camera.exit()
        except gp.GPhoto2Error:
            pass
