"""The stereo rig: two cameras, a projector and an optional side camera, triggered together."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bctscan.errors import BctscanError, DeviceError
from bctscan.rig._devices import Camera, Frame, Projector
from bctscan.rig._pattern import render_slide
from bctscan.rig._profile import RigProfile


@dataclass(frozen=True)
class StereoShot:
    """The frames of one stereo exposure.

    Attributes
    ----------
    left, right : Frame
    side : Frame or None
        Side view for contour validation, taken right after the pair.
    skew_s : float
        ``|left.timestamp - right.timestamp|``, seconds.
    """

    left: Frame
    right: Frame
    side: Frame | None
    skew_s: float


class Rig:
    """Two cameras and a projector, driven as one scanner.

    Parameters
    ----------
    profile : RigProfile
    left, right : Camera
    projector : Projector
    side : Camera, optional
    settle_s : float
        Time for the projector to show the slide before the shutters open, s.
    capture_timeout_s : float
        A camera that has not delivered its frame this long after the trigger is reported
        as failed (a hung USB camera must not freeze the scanner), s.
    """

    def __init__(
        self,
        profile: RigProfile,
        left: Camera | None,
        right: Camera | None,
        projector: Projector | None,
        side: Camera | None = None,
        settle_s: float = 0.0,
        capture_timeout_s: float = 60.0,
    ) -> None:
        self.profile = profile
        self.left = left
        self.right = right
        self.projector = projector
        self.side = side
        self.settle_s = settle_s
        self.capture_timeout_s = capture_timeout_s
        #: Called by :meth:`capture_extras`; set by rigs whose captures carry more files
        #: (the virtual rig's ground truth). ``None`` for real cameras.
        self.extras_source: Callable[[], dict[str, bytes]] | None = None

    def capture_extras(self) -> dict[str, bytes]:
        """Extra files a capture from this rig carries, beside the images.

        Returns
        -------
        dict of str to bytes
            Archive-relative name -> file content (e.g. the virtual rig's ``truth/truth.npz``
            and ``truth/mesh.ply``, so its results can be compared with the true surface);
            empty for real cameras.
        """
        return dict(self.extras_source()) if self.extras_source is not None else {}

    def missing(self) -> list[str]:
        """Plain-words list of what the rig lacks to take a stereo shot.

        Returns
        -------
        list of str
            Empty when both cameras and the projector are there.
        """
        out = []
        if self.left is None:
            out.append("left camera not connected")
        if self.right is None:
            out.append("right camera not connected")
        if self.projector is None:
            out.append("projector not available")
        return out

    def capture(self, slide: np.ndarray | None = None) -> StereoShot:
        """Show the slide, trigger both cameras at the same instant, then the side camera.

        The two triggers are released by one barrier from two threads, so the skew is the
        cameras' own latency difference; it is measured and returned, not assumed.

        Parameters
        ----------
        slide : (H, W) or (H, W, 3) uint8 ndarray, optional
            The slide to show; None renders the profile's stripe pattern.

        Returns
        -------
        StereoShot
            Both frames (and the side camera's, if the rig has one) and the measured skew.

        Raises
        ------
        DeviceError
            If a device is missing or a camera fails; the message names which.
        """
        missing = self.missing()
        projector = self.projector
        if missing or projector is None:
            raise DeviceError("cannot capture: " + "; ".join(missing))
        if slide is None:
            slide = render_slide(self.profile.pattern)
        try:
            projector.show(slide)
        except BctscanError:
            raise
        except Exception as exc:
            raise DeviceError(f"projector failed to show the slide: {exc}") from exc
        if self.settle_s:
            time.sleep(self.settle_s)
        barrier = threading.Barrier(2)
        results: dict[str, Frame | BaseException] = {}

        def shoot(which: str, cam: Camera) -> None:
            try:
                barrier.wait(timeout=10)
                results[which] = cam.capture()
            except BaseException as exc:  # noqa: BLE001  reported below with the camera's name
                results[which] = exc

        threads = [
            threading.Thread(target=shoot, args=("left", self.left), daemon=True),
            threading.Thread(target=shoot, args=("right", self.right), daemon=True),
        ]
        for t in threads:
            t.start()
        deadline = time.monotonic() + self.capture_timeout_s
        for t in threads:
            t.join(max(0.0, deadline - time.monotonic()))
        for which, t in zip(("left", "right"), threads):
            if t.is_alive() and which not in results:
                raise DeviceError(
                    f"{which} camera did not deliver a frame within {self.capture_timeout_s:g} s; "
                    f"check its cable and power, then try again"
                )
        frames: dict[str, Frame] = {}
        for which in ("left", "right"):
            res = results.get(which)
            if isinstance(res, BaseException) or res is None:
                raise DeviceError(f"{which} camera failed to capture: {res}") from (
                    res if isinstance(res, BaseException) else None
                )
            frames[which] = res
        side = None
        if self.side is not None:
            try:
                side = self.side.capture()
            except Exception as exc:
                raise DeviceError(f"side camera failed to capture: {exc}") from exc
        left, right = frames["left"], frames["right"]
        return StereoShot(left, right, side, abs(left.timestamp - right.timestamp))
