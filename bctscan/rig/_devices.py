"""Device protocols: what any camera or projector must offer.

gphoto2 DSLRs, folder replay and the virtual rig all satisfy these, so the capture code,
the CLI and the GUI never know which one they drive.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import cv2
import numpy as np

from bctscan.errors import InputError


@dataclass(frozen=True)
class Frame:
    """One exposure as the camera delivered it.

    Attributes
    ----------
    data : bytes
        The encoded file exactly as the camera wrote it (JPEG for a DSLR). This, not a
        re-encoding, is what the archive keeps.
    suffix : str
        File suffix matching ``data`` (``".jpg"``, ``".png"``, ``".tif"``).
    timestamp : float
        Trigger time, seconds since the epoch (``time.time()`` clock).
    exposure_s : float or None
        Shutter time, seconds, where known.
    iso : int or None
    serial : str
        Camera serial number (or a stable name for simulated cameras).
    """

    data: bytes
    suffix: str
    timestamp: float
    serial: str
    exposure_s: float | None = None
    iso: int | None = None
    extra: dict = field(default_factory=dict)

    def decode(self, *, grey: bool = True) -> np.ndarray:
        """Decode to an array.

        Parameters
        ----------
        grey : bool, default True
            Decode as one channel.

        Returns
        -------
        ndarray
            (H, W) uint8/uint16 if ``grey``, else (H, W, 3) BGR.

        Raises
        ------
        InputError
            If the data is not a decodable image.
        """
        flag = cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR
        img = cv2.imdecode(np.frombuffer(self.data, np.uint8), flag | cv2.IMREAD_ANYDEPTH)
        if img is None:
            raise InputError(f"frame from camera {self.serial or '?'} is not a decodable image")
        return img


@dataclass(frozen=True)
class CameraStatus:
    """What a camera reports about itself; ``None`` where it cannot tell."""

    connected: bool
    model: str = ""
    serial: str = ""
    battery_percent: int | None = None
    card_free_mb: float | None = None
    message: str = ""


@runtime_checkable
class Camera(Protocol):
    """A still camera that can be triggered by software."""

    name: str

    def capture(self) -> Frame:
        """Expose once and return the frame (blocking until the file is downloaded)."""
        ...

    def status(self) -> CameraStatus:
        """Connection, battery and card state."""
        ...

    def preview(self) -> np.ndarray | None:
        """A low-resolution live-view image (H, W, 3) uint8 RGB, or None if unsupported."""
        ...


@runtime_checkable
class Projector(Protocol):
    """Something that shows a full-screen slide."""

    def show(self, slide: np.ndarray) -> None:
        """Show a slide until told otherwise.

        Parameters
        ----------
        slide : (H, W) or (H, W, 3) uint8 ndarray
            The slide, at the projector's resolution.
        """
        ...

    def black(self) -> None:
        """Show an all-black slide."""
        ...

    def white(self) -> None:
        """Show an all-white slide."""
        ...
