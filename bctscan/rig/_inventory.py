"""What is on USB: every camera gphoto2 finds, with its serial, battery, card and settings.

This is what ``bctscan rig list`` prints and ``bctscan rig assign`` checks serials against.
Each camera is opened in its own thread with a time-out, so one camera that hangs on USB
cannot hang the listing; it is reported with what to do instead.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from bctscan.errors import BctscanError

#: A camera that has not answered the listing this long after it was asked is reported as hung, s.
OPEN_TIMEOUT_S = 20.0


@dataclass
class CameraInfo:
    """One camera on USB as the listing found it.

    Attributes
    ----------
    model, port : str
        As gphoto2 autodetects them (``"Nikon DSC D70s"``, ``"usb:001,004"``).
    serial : str or None
        The body's serial number (what the rig profile stores); None if it could not be read.
    battery_percent : int or None
        %.
    card_free_mb : float or None
        Free space on the card(s), MB.
    settings : dict of str -> str or None
        The scan settings as the camera has them now (None: this model lacks the setting).
    live_preview : bool or None
        Whether the body offers live view over USB.
    error : str
        Why the camera could not be read ("" when it could).
    """

    model: str
    port: str
    serial: str | None = None
    battery_percent: int | None = None
    card_free_mb: float | None = None
    settings: dict = field(default_factory=dict)
    live_preview: bool | None = None
    error: str = ""

    def as_dict(self) -> dict:
        """The fields as a JSON-serialisable dict.

        Returns
        -------
        dict
            Field name -> value.
        """
        return dict(self.__dict__)


def _default_opener(port: str, name: str):
    from bctscan.rig._gphoto import GPhoto2Camera

    return GPhoto2Camera(port, name=name)


def _read(model: str, port: str, opener) -> CameraInfo:
    info = CameraInfo(model, port)
    cam = None
    try:
        cam = opener(port, port)
        info.serial = cam.serial
        st = cam.status()
        info.battery_percent, info.card_free_mb = st.battery_percent, st.card_free_mb
        if not st.connected:
            info.error = st.message or "disconnected"
            return info
        rep = cam.read_settings()
        info.settings = {r.setting: r.value for r in rep.results}
        info.live_preview = bool(getattr(cam, "abilities_preview", False))
    except BctscanError as exc:
        info.error = str(exc)
    finally:
        if cam is not None and hasattr(cam, "close"):
            cam.close()
    return info


def inventory(
    *, found: list[tuple[str, str]] | None = None, opener=None, timeout_s: float = OPEN_TIMEOUT_S
) -> tuple[list[CameraInfo], list[str]]:
    """Every camera on USB, read in parallel.

    Parameters
    ----------
    found : list of (model, port), optional
        What autodetect found (default: ask gphoto2).
    opener : callable(port, name) -> camera, optional
        Opens one camera (default :class:`bctscan.rig.GPhoto2Camera`).
    timeout_s : float
        Per camera, s.

    Returns
    -------
    cameras : list of CameraInfo
        In USB order.
    notes : list of str
        Things the operator must know (no camera found, two bodies with one serial).
    """
    if found is None:
        from bctscan.rig._gphoto import list_cameras

        found = list_cameras()
    opener = opener or _default_opener
    results: dict[int, CameraInfo] = {}

    def work(i, model, port):
        results[i] = _read(model, port, opener)

    threads = [
        threading.Thread(target=work, args=(i, m, p), daemon=True) for i, (m, p) in enumerate(found)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout_s)
    cams = []
    for i, (model, port) in enumerate(found):
        cams.append(
            results.get(i)
            or CameraInfo(
                model,
                port,
                error=f"the camera on {port} did not answer within {timeout_s:g} s: "
                "switch it off and on, plug it straight into the computer",
            )
        )
    notes = []
    if not cams:
        notes.append(
            "no camera found on USB: switch the cameras on, set their USB mode to PTP (not mass "
            "storage), plug their cables into the computer and close any photo importer"
        )
    by_serial: dict[str, list[str]] = {}
    for c in cams:
        if c.serial:
            by_serial.setdefault(c.serial, []).append(c.port)
    for serial, ports in by_serial.items():
        if len(ports) > 1:
            notes.append(
                f"{len(ports)} cameras report the same serial {serial} ({', '.join(ports)}): "
                "they cannot be told apart by the rig profile"
            )
    return cams, notes
