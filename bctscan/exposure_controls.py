"""What sets each DSLR's shutter time and ISO for the exposure assistant.

The assistant (``bctscan.recon``'s ``run_assistant``) asks a camera for ``exposure()`` and
``set_exposure(shutter_s, iso)``. The gphoto2 DSLRs are set by profile instead
(``configure(CameraSettings)``, ``read_settings()``): :class:`SettingsControl` offers the one
over the other, and :func:`exposure_controls` gives one for each camera of a rig that needs
it. ``bctscan exposure`` and the app's exposure check both use them. They join the devices
(``bctscan.rig``: shutter text, camera settings) with the assistant (``bctscan.recon``: the
exposure's shutter text), which import neither each other nor this, so the module sits
with the other use cases above both (the import layers in ``pyproject.toml``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from bctscan.rig import CameraSettings, Rig


class SettingsControl:
    """A camera that sets and reads back its settings, seen as ``exposure()``/``set_exposure()``.

    The camera has ``configure(CameraSettings)`` and ``read_settings()`` returning a report
    with ``value(setting)`` and ``problems()``, as the gphoto2 DSLRs do; this adapter offers
    ``exposure()`` / ``set_exposure(shutter_s, iso)`` over them.

    Parameters
    ----------
    camera : object
        The camera (``configure``, ``read_settings``; ``name`` for messages).
    base : CameraSettings
        The profile's settings for this camera; only the shutter time and ISO change.
    """

    def __init__(self, camera: Any, base: CameraSettings) -> None:
        self.camera = camera
        self.base = base

    @staticmethod
    def _read(report: Any) -> tuple[float, float] | None:
        from bctscan.rig import parse_shutter

        t = parse_shutter(report.value("shutter") or "")
        try:
            iso: float | None = float(report.value("iso") or "")
        except ValueError:
            iso = None
        return (t, iso) if t and iso else None

    def exposure(self) -> tuple[float, float] | None:
        """The camera's shutter time and ISO, read back from it.

        Returns
        -------
        tuple of (float, float) or None
            ``(shutter_s, iso)``; None when the camera does not report both.
        """
        return self._read(self.camera.read_settings())

    def set_exposure(self, shutter_s: float, iso: float) -> tuple[float, float]:
        """Set the shutter time and ISO (the profile's other settings unchanged).

        Parameters
        ----------
        shutter_s : float
            Shutter time, s.
        iso : float
            ISO sensitivity.

        Returns
        -------
        tuple of (float, float)
            ``(shutter_s, iso)`` as the camera reports them afterwards.

        Raises
        ------
        DeviceError
            If the camera does not report them after setting.
        """
        from bctscan.errors import DeviceError
        from bctscan.recon._assistant import Exposure

        text = Exposure(shutter_s, iso).shutter_text
        report = self.camera.configure(
            self.base.model_copy(update={"shutter": text, "iso": int(round(iso))})
        )
        got = self._read(report)
        if got is None:
            raise DeviceError(
                f"{getattr(self.camera, 'name', 'the camera')} does not report its shutter time "
                f"and ISO after setting them; set {text} s, ISO {iso:g} on the camera by hand"
            )
        return got


def exposure_controls(rig: Rig) -> dict[str, SettingsControl]:
    """Per camera, what sets its shutter and ISO, for cameras that take settings by profile.

    Parameters
    ----------
    rig : Rig
        The rig; its profile gives each camera's other settings.

    Returns
    -------
    dict of str -> SettingsControl
        ``"left"`` / ``"right"``, for each camera that has ``configure`` and
        ``read_settings`` but no ``set_exposure`` of its own (a virtual camera has one: it
        is left out, the assistant asks it directly).
    """
    out = {}
    for role in ("left", "right"):
        cam = getattr(rig, role)
        if (
            not callable(getattr(cam, "set_exposure", None))
            and callable(getattr(cam, "configure", None))
            and callable(getattr(cam, "read_settings", None))
        ):
            out[role] = SettingsControl(cam, rig.profile.settings_for(role))
    return out
