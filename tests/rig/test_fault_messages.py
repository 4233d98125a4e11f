"""libgphoto2's result codes as operator messages: the codes are libgphoto2's own, the message
names the camera, what failed and what to do."""

import pytest

gp = pytest.importorskip("gphoto2")

from bctscan.rig import _faults  # noqa: E402
from bctscan.rig._faults import camera_error  # noqa: E402


def test_the_codes_are_libgphoto2s():
    for name in (
        "GP_ERROR",
        "GP_ERROR_NO_MEMORY",
        "GP_ERROR_NOT_SUPPORTED",
        "GP_ERROR_IO",
        "GP_ERROR_TIMEOUT",
        "GP_ERROR_IO_READ",
        "GP_ERROR_IO_WRITE",
        "GP_ERROR_IO_USB_FIND",
        "GP_ERROR_IO_USB_CLAIM",
        "GP_ERROR_MODEL_NOT_FOUND",
        "GP_ERROR_CAMERA_BUSY",
        "GP_ERROR_CAMERA_ERROR",
        "GP_ERROR_NO_SPACE",
    ):
        assert getattr(_faults, name) == getattr(gp, name), name


@pytest.mark.parametrize(
    "code, kind, says",
    [
        ("GP_ERROR_CAMERA_BUSY", "busy", "it is busy"),
        ("GP_ERROR_NO_MEMORY", "busy", "ran out of memory"),
        ("GP_ERROR_NO_SPACE", "card_full", "memory card is full"),
        ("GP_ERROR_TIMEOUT", "timeout", "answers too slowly"),
        ("GP_ERROR_IO_USB_CLAIM", "claimed", "another program holds it"),
        ("GP_ERROR_IO_USB_FIND", "disconnected", "the connection was lost"),
        ("GP_ERROR_IO", "disconnected", "the connection was lost"),
        ("GP_ERROR_CAMERA_ERROR", "failed", "check the lens cap"),
    ],
)
def test_each_code_reads_as_what_to_do(code, kind, says):
    exc = gp.GPhoto2Error(getattr(gp, code))
    fault = camera_error(
        exc,
        role="left",
        model="Nikon DSC D70s",
        port="usb:001,004",
        doing="take a picture",
        kept="the right picture is kept in X",
    )
    msg = str(fault)
    assert msg.startswith(
        f"left camera (Nikon DSC D70s on usb:001,004) could not take a picture ({exc.string}, "
        f"gphoto2 error {exc.code}): "
    )
    assert says in msg and msg.endswith("; the right picture is kept in X")
    assert fault.kind == kind and fault.code == exc.code and fault.exit_code == 3
