"""libgphoto2 error codes turned into messages an operator can act on.

Every gphoto2 call the rig makes goes through :func:`camera_error` when it fails, so a busy
camera, a full card or a pulled cable reads the same wherever it happens: what went wrong,
on which camera, and what to do next.
"""

from __future__ import annotations

from bctscan.errors import DeviceError

#: libgphoto2's result codes (gphoto2-result.h, gphoto2-port-result.h); the values are part
#: of libgphoto2's ABI and equal ``gphoto2.GP_ERROR_*``.
GP_ERROR = -1
GP_ERROR_NO_MEMORY = -3
GP_ERROR_NOT_SUPPORTED = -6
GP_ERROR_IO = -7
GP_ERROR_TIMEOUT = -10
GP_ERROR_IO_READ = -34
GP_ERROR_IO_WRITE = -35
GP_ERROR_IO_USB_FIND = -52
GP_ERROR_IO_USB_CLAIM = -53
GP_ERROR_MODEL_NOT_FOUND = -105
GP_ERROR_CAMERA_BUSY = -110
GP_ERROR_CAMERA_ERROR = -113
GP_ERROR_NO_SPACE = -115

#: Codes meaning the camera is gone from the bus (cable pulled, switched off, asleep).
DISCONNECTED = {
    GP_ERROR_IO,
    GP_ERROR_IO_USB_FIND,
    GP_ERROR_IO_READ,
    GP_ERROR_IO_WRITE,
    GP_ERROR_MODEL_NOT_FOUND,
}


class CameraFault(DeviceError):
    """A camera call failed; ``code`` is libgphoto2's result code, ``role`` the camera's role.

    ``kind`` is one word for programs: ``"busy"``, ``"card_full"``, ``"timeout"``,
    ``"disconnected"``, ``"claimed"``, ``"unsupported"``, ``"battery"``, ``"failed"``.

    Parameters
    ----------
    message : str
        What failed and what to do, in plain words.
    role : str
        The camera's role (``"left"``, ``"right"``, ``"side"``).
    code : int or None
        libgphoto2's result code; None when the failure has none.
    kind : str
        One of the words above.
    """

    def __init__(self, message: str, *, role: str, code: int | None, kind: str) -> None:
        super().__init__(message)
        self.role = role
        self.code = code
        self.kind = kind


def _where(role: str, model: str, port: str | None) -> str:
    bits = [b for b in (model, f"on {port}" if port else "") if b]
    return f"{role} camera" + (f" ({' '.join(bits)})" if bits else "")


def camera_error(
    exc,
    *,
    role: str,
    model: str = "",
    port: str | None = None,
    doing: str = "answer",
    kept: str = "",
) -> CameraFault:
    """The :class:`CameraFault` for a ``gphoto2.GPhoto2Error`` raised while ``doing`` something.

    Parameters
    ----------
    exc : gphoto2.GPhoto2Error
        Carries ``code`` (libgphoto2's result code) and ``string`` (its text).
    role : str
        ``"left"``, ``"right"``, ``"side"`` or a port name.
    model, port : str
        For the message.
    doing : str
        What the call was for, as a verb phrase: ``"take a picture"``, ``"download the picture"``.
    kept : str
        Where what was already downloaded is kept (appended to the message), if anything.

    Returns
    -------
    CameraFault
        Raise it; ``str()`` is one line: what, where, what to do.
    """
    code = getattr(exc, "code", None)
    text = getattr(exc, "string", None) or str(exc)
    who = _where(role, model, port)
    if code == GP_ERROR_CAMERA_BUSY:
        kind = "busy"
        todo = (
            "it is busy (still saving the last picture, or a menu or playback is open on it): "
            "wait a few seconds, close the camera's menu, half-press its shutter button, then try "
            "again"
        )
    elif code == GP_ERROR_NO_SPACE:
        kind = "card_full"
        todo = (
            "its memory card is full: copy the pictures off and format the card, "
            "or insert an empty one"
        )
    elif code == GP_ERROR_TIMEOUT:
        kind = "timeout"
        todo = (
            "it answers too slowly (timed out): plug it straight into the computer rather than a "
            "hub, switch it off and on, and check that auto power off is disabled"
        )
    elif code == GP_ERROR_IO_USB_CLAIM:
        kind = "claimed"
        todo = (
            "another program holds it (a photo importer or file manager that opened it): close "
            "that program, unplug and replug the camera"
        )
    elif code in DISCONNECTED:
        kind = "disconnected"
        todo = (
            "the connection was lost (USB cable pulled, camera switched off or asleep): plug the "
            "cable back in, switch the camera on, press Check again and retake"
        )
    elif code == GP_ERROR_NO_MEMORY:
        kind = "busy"
        todo = (
            "it ran out of memory (its picture buffer is full): wait until it has finished "
            "writing, switch it off and on if it persists, then retake"
        )
    elif code == GP_ERROR_NOT_SUPPORTED:
        kind = "unsupported"
        todo = "this model does not offer that over USB"
    else:
        kind = "failed"
        todo = (
            "check the lens cap, that the lens is set to manual focus, the card is in and the "
            "battery charged, then try again"
        )
    msg = f"{who} could not {doing} ({text}, gphoto2 error {code}): {todo}"
    if kept:
        msg += f"; {kept}"
    return CameraFault(msg, role=role, code=code, kind=kind)


def is_busy(exc) -> bool:
    """True if ``exc`` is libgphoto2's 'camera busy' (worth a short retry).

    Parameters
    ----------
    exc : BaseException
        The error raised by a camera call.

    Returns
    -------
    bool
        Whether its ``code`` is ``GP_ERROR_CAMERA_BUSY``.
    """
    return getattr(exc, "code", None) == GP_ERROR_CAMERA_BUSY
