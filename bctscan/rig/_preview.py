"""Live view: a low-resolution picture of what a camera sees now, for positioning."""

from __future__ import annotations

import numpy as np

from bctscan.errors import DeviceError


class NoLivePreview(DeviceError):
    """The camera offers no live view over USB (``model`` says which).

    Parameters
    ----------
    message : str
        What to tell the operator.
    model : str, optional
        The camera model.
    """

    def __init__(self, message: str, *, model: str = "") -> None:
        super().__init__(message)
        self.model = model


def live_preview(camera) -> np.ndarray:
    """One live-view frame from ``camera``.

    Parameters
    ----------
    camera : Camera
        Any :class:`bctscan.rig.Camera` (a gphoto2 DSLR, a virtual camera).

    Returns
    -------
    (H, W, 3) uint8 ndarray
        RGB, the camera's live-view size (a few hundred px wide).

    Raises
    ------
    NoLivePreview
        If this model has no live view over USB; the message says to position through the
        viewfinder instead.
    DeviceError
        If the camera is gone or stops answering.
    """
    img = camera.preview()
    model = getattr(camera, "model", "") or type(camera).__name__
    role = getattr(camera, "name", "camera")
    if img is None:
        raise NoLivePreview(
            f"this model has no live preview: the {role} camera ({model}) gives no live view over "
            "USB; position the patient through its viewfinder, using the guide marks on the floor",
            model=model,
        )
    img = np.asarray(img)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise DeviceError(
            f"the {role} camera ({model}) sent a live-view frame of shape {img.shape} "
            f"{img.dtype}, not (H, W, 3) uint8"
        )
    return img
