"""Folder replay: a camera that hands out image files already on disk, in order.

Used to reprocess earlier sessions through the same capture path, and as a twin of a DSLR.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from bctscan.errors import DeviceError, InputError
from bctscan.rig._devices import CameraStatus, Frame

IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png", ".tif", ".tiff"}


class FolderCamera:
    """Replays the image files of a folder (sorted by name) as successive captures.

    Parameters
    ----------
    folder : path
    pattern : str
        Glob selecting the files, e.g. ``"left*.jpg"``.
    name : str
    loop : bool
        Start again from the first file after the last instead of raising.
    """

    def __init__(
        self, folder: str | Path, pattern: str = "*", name: str = "replay", loop: bool = False
    ):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"replay folder {self.folder} does not exist")
        self.files = sorted(
            p for p in self.folder.glob(pattern) if p.suffix.lower() in IMAGE_SUFFIXES
        )
        if not self.files:
            raise InputError(f"replay folder {self.folder} has no images matching {pattern!r}")
        self.name = name
        self.loop = loop
        self._next = 0

    def capture(self) -> Frame:
        """The next file as a frame.

        Returns
        -------
        Frame
            The file's bytes, stamped with the time it was handed out (``time.time()``; the
            file's path in ``extra["source"]``).

        Raises
        ------
        DeviceError
            If no image is left (and ``loop`` is False) or the file cannot be read.
        """
        if self._next >= len(self.files):
            if not self.loop:
                raise DeviceError(f"replay camera {self.name}: no more images in {self.folder}")
            self._next = 0
        path = self.files[self._next]
        self._next += 1
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise DeviceError(
                f"replay camera {self.name}: cannot read {path}: {exc.strerror or exc}"
            ) from None
        return Frame(
            data=data,
            suffix=path.suffix.lower(),
            timestamp=time.time(),
            serial=f"replay:{self.name}",
            extra={"source": os.fspath(path)},
        )

    def status(self) -> CameraStatus:
        """Always connected; the message says how many images are left.

        Returns
        -------
        CameraStatus
        """
        return CameraStatus(
            connected=True,
            model="folder replay",
            serial=f"replay:{self.name}",
            message=f"{len(self.files) - self._next} of {len(self.files)} images left",
        )

    def preview(self) -> np.ndarray | None:
        """No live view.

        Returns
        -------
        None
        """
        return None


class NullProjector:
    """A projector for replayed captures, where the slide was already in the photographs."""

    def __init__(self) -> None:
        self.last: np.ndarray | None = None

    def show(self, slide: np.ndarray) -> None:
        """Keep ``slide`` as ``last`` (nothing is displayed).

        Parameters
        ----------
        slide : (H, W) or (H, W, 3) uint8 ndarray
            The slide.
        """
        self.last = slide

    def black(self) -> None:
        """Forget the last slide."""
        self.last = None

    def white(self) -> None:
        """Forget the last slide."""
        self.last = None
