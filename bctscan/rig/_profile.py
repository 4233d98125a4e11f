"""Rig profiles: the validated, serialisable description of a scanner's hardware.

For the virtual rig the profile *is* the truth the renderer uses. For a real rig it holds the
nominal set-up (which camera is left, which screen the projector is on, the slide); the
stereo calibration, not the profile, is what the reconstruction trusts.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import Field, field_validator, model_validator

from bctscan._models import FrozenModel, load_model
from bctscan.constants import (
    DSLR_PIXEL_PITCH_UM,
    DSLR_SIZE,
    MAX_TRIGGER_SKEW_S,
    RIG_PROFILE_SCHEMA_VERSION,
    STANDOFF_MM,
)


class StripePattern(FrozenModel):
    """The projector slide: vertical black/white stripes with one wide black landmark.

    Each period of ``period_px`` columns starts with a black stripe of
    ``black_px = ceil((1 - white_fraction) * period_px - 1/2)`` whole columns (the columns
    whose centres fall in the black part), then white: column ``c`` is black when
    ``(c - phase_px) mod period_px < black_px``. A run of about
    ``landmark_width_periods * period_px`` columns starting at the black stripe nearest
    ``landmark_center`` is all black, ending where a regular black stripe ends
    (:func:`bctscan.rig.landmark_columns`): the widest black stripe, used to index the others.

    Attributes
    ----------
    white_fraction : float
        Share of each period that is white (the duty cycle), 0.2 to 0.8; 0.5 gives equal
        black and white stripes. Slides made by other tools often use 0.4 or 0.6.
    white_level : float
        The slide white level alpha, (0, 1]: the white stripes are shown at this share of the
        projector's full white light (:func:`bctscan.recon._assistant.scaled_slide`, as the
        exposure assistant proposes it). 1.0, the default, is full white; profiles written
        without it load as 1.0.
    """

    width: int = Field(1920, ge=64, le=16384, description="slide width, projector px")
    height: int = Field(1080, ge=64, le=16384, description="slide height, projector px")
    period_px: int = Field(12, ge=4, le=512, description="one black + one white stripe, px")
    landmark_width_periods: float = Field(
        1.5, ge=1.0, le=4.0, description="landmark width in stripe periods (>= 1)"
    )
    landmark_center: float = Field(
        0.5, gt=0.1, lt=0.9, description="landmark position as a fraction of the width"
    )
    phase_px: int = Field(0, ge=0, description="shift of the stripe grid, px")
    white_fraction: float = Field(
        0.5, ge=0.2, le=0.8, description="white share of each period (duty cycle)"
    )
    white_level: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="slide white level alpha: the share of the projector's full white light the "
        "white stripes are shown at (the exposure assistant's proposal; 1 = full white)",
    )

    @property
    def black_px(self) -> int:
        """Width of a regular black stripe.

        Returns
        -------
        int
            ``ceil((1 - white_fraction) * period_px - 1/2)``, whole slide px, clipped to at
            least 1 and less than a period.
        """
        b = int(np.ceil(round((1.0 - self.white_fraction) * self.period_px - 0.5, 9)))
        return min(max(b, 1), self.period_px - 1)

    @model_validator(mode="after")
    def _fits(self) -> StripePattern:
        if self.period_px * 8 > self.width:
            raise ValueError(
                f"stripe period {self.period_px} px leaves fewer than 8 stripes on a "
                f"{self.width} px wide slide; use a smaller period_px"
            )
        return self


def parse_shutter(text: str) -> float | None:
    """Read a shutter time as cameras write it (``"1/125"``, ``"0.0100s"``, ``"2"``, ``"1/60 s"``).

    Parameters
    ----------
    text : str
        The shutter setting; case, surrounding space and a ``s``/``sec`` unit are ignored.

    Returns
    -------
    float or None
        The time in seconds, or None for text that is not a time (``"Bulb"``, ``"Time"``).
    """
    t = str(text).strip().lower().replace("sec", "").rstrip("s").strip()
    try:
        if "/" in t:
            num, den = t.split("/", 1)
            return float(num) / float(den)
        return float(t)
    except (ValueError, ZeroDivisionError):
        return None


class CameraSettings(FrozenModel):
    """The camera settings a scan depends on, set on each camera before it shoots.

    ``None`` (or ``"keep"``) leaves a setting as the camera has it; it is still read back and
    reported. Both stereo cameras get the profile's ``camera_settings`` unless a camera's own
    :attr:`CameraSpec.settings` says otherwise.

    Attributes
    ----------
    image_format : {"jpeg-fine", "raw", "raw+jpeg"}
        What the camera writes. RAW needs the ``bctscan[raw]`` extra to be read back.
    iso : int or None
        Sensor sensitivity, ISO.
    shutter : str or None
        Shutter time as a fraction or decimal, seconds (``"1/60"``, ``"0.0166"``).
    aperture : float or None
        f-number (8.0 for f/8).
    white_balance : str or None
        A fixed preset (``"daylight"``, ``"cloudy"``, ``"fluorescent"``, ``"tungsten"``,
        ``"flash"``, ``"shade"``); never automatic, so both cameras render skin alike.
    focus : {"manual", "keep"}
        ``"manual"`` switches the body to manual focus where it can be set over USB (a lens
        switch still has to be on M); autofocus hunting before the release adds skew.
    auto_power_off : {"disable", "keep"}
        ``"disable"`` keeps the camera awake for the session (or sets the longest delay).
    image_review : {"off", "keep"}
        ``"off"``: no picture on the camera's screen after each shot (saves battery and time).
    capture_target : {"ram", "card", "keep"}
        ``"ram"``: the picture goes straight to the computer, not the card, where the model
        allows; ``"card"`` keeps a copy on the card as well.
    """

    image_format: Literal["jpeg-fine", "raw", "raw+jpeg"] = "jpeg-fine"
    iso: int | None = Field(200, ge=25, le=409600)
    shutter: str | None = "1/60"
    aperture: float | None = Field(8.0, ge=0.7, le=64.0)
    white_balance: str | None = "daylight"
    focus: Literal["manual", "keep"] = "manual"
    auto_power_off: Literal["disable", "keep"] = "disable"
    image_review: Literal["off", "keep"] = "off"
    capture_target: Literal["ram", "card", "keep"] = "ram"

    @field_validator("shutter")
    @classmethod
    def _shutter_is_a_time(cls, v: str | None) -> str | None:
        if v is None:
            return v
        s = parse_shutter(v)
        if s is None or not 1e-5 < s < 60:
            raise ValueError(
                f"shutter {v!r} is not a time between 1/100000 and 60 s (write e.g. '1/60')"
            )
        return v

    @field_validator("white_balance")
    @classmethod
    def _fixed_white_balance(cls, v: str | None) -> str | None:
        if v is not None and v.strip().lower() in {"auto", "awb", "automatic"}:
            raise ValueError(
                "white balance must be a fixed preset (e.g. 'daylight'), not automatic"
            )
        return v

    @property
    def shutter_s(self) -> float | None:
        """The shutter time.

        Returns
        -------
        float or None
            ``shutter`` in seconds, or None to keep the camera's.
        """
        return None if self.shutter is None else parse_shutter(self.shutter)


class TriggerSpec(FrozenModel):
    """How the stereo pair is released.

    Attributes
    ----------
    mode : {"usb", "wired"}
        ``"usb"``: both cameras triggered over USB at the same instant from two threads.
        ``"wired"``: a wired remote release fires both; the software arms the cameras and waits
        for both new files.
    skew_limit_s : float
        Largest accepted difference between the two cameras' trigger or file times, s
        (breathing moves the chest by ~1 mm in 50 ms).
    wired_timeout_s : float
        How long to wait for the wired release and both files, s.
    capture_timeout_s : float
        A camera that has not delivered its picture this long after the trigger is failed, s.
    """

    mode: Literal["usb", "wired"] = "usb"
    skew_limit_s: float = Field(MAX_TRIGGER_SKEW_S, gt=0.0, le=5.0)
    wired_timeout_s: float = Field(30.0, gt=0.0, le=600.0)
    capture_timeout_s: float = Field(30.0, gt=0.0, le=600.0)


class CameraSpec(FrozenModel):
    """A pinhole camera with Brown–Conrady distortion (OpenCV's k1, k2, p1, p2, k3).

    ``serial`` is the body's serial number as gphoto2 reads it (``bctscan rig list``);
    ``settings``, when given, replaces the profile's ``camera_settings`` for this camera.
    """

    width: int = Field(DSLR_SIZE[0], ge=64)
    height: int = Field(DSLR_SIZE[1], ge=64)
    focal_mm: float = Field(35.0, gt=1.0, lt=1000.0)
    pixel_pitch_um: float = Field(DSLR_PIXEL_PITCH_UM, gt=0.5, lt=50.0)
    distortion: tuple[float, float, float, float, float] = (-0.08, 0.06, 0.0004, -0.0003, 0.0)
    principal_offset_px: tuple[float, float] = (6.0, -4.0)
    serial: str = ""
    settings: CameraSettings | None = None

    @property
    def focal_px(self) -> float:
        """Focal length in pixels.

        Returns
        -------
        float
            ``focal_mm / pixel_pitch_um``, converted to px.
        """
        return self.focal_mm * 1000.0 / self.pixel_pitch_um


class ProjectorSpec(FrozenModel):
    """A video projector modelled as an inverse pinhole camera.

    Slide pixel ``(s, r)`` (column, row; pixel ``c`` covers ``[c, c + 1)``) has normalised
    coordinates ``x = (s - width / 2) / f``, ``y = (r - height / 2) / f`` with the focal
    length ``f = (width / 2) / tan(horizontal_fov_deg / 2)`` in slide px.

    Attributes
    ----------
    roll_deg : float
        Rotation of the projector about its optical axis, degrees, -45 to 45. Positive turns
        the slide clockwise as seen from behind the projector (looking along the beam, x
        right, y down): the vertical stripes lean like ``/`` on a wall facing it.
    distortion_k1 : float
        Radial distortion of the projector lens in normalised slide coordinates: the ray
        with undistorted normalised coordinates ``(x, y)`` leaves the slide at
        ``(x, y) * (1 + distortion_k1 * (x^2 + y^2))`` (OpenCV's camera convention, the
        slide taking the sensor's place). At 40 degrees field of view the slide corner
        has ``x^2 + y^2 ~ 0.17``, so ``k1 = 0.05`` moves it by ~0.8 %, ~9 slide px.
    """

    width: int = Field(1920, ge=64)
    height: int = Field(1080, ge=64)
    horizontal_fov_deg: float = Field(40.0, gt=5.0, lt=120.0)
    hotspot: float = Field(0.6, ge=0.0, le=0.95, description="brightness fall-off at the edge")
    defocus_px: float = Field(0.8, ge=0.0, le=10.0, description="blur sigma, projector px")
    contrast: float = Field(300.0, ge=2.0, description="white / black luminance ratio")
    screen: int | None = Field(None, description="Qt screen index of a real projector")
    roll_deg: float = Field(
        0.0, ge=-45.0, le=45.0, description="rotation about the optical axis, degrees"
    )
    distortion_k1: float = Field(
        0.0, ge=-0.5, le=0.5, description="radial lens distortion, normalised slide coordinates"
    )


class RigGeometry(FrozenModel):
    """Where the devices stand, in mm, in a frame centred between the two cameras.

    The rig frame has x right, y down, z forward (towards the subject). The cameras stand
    at ``x = -+baseline_mm / 2``; the virtual rig puts the subject's front at about
    ``standoff_mm`` along z and aims the projector at ``(0, 0, standoff_mm)``.

    Attributes
    ----------
    toe_in_deg : float or None
        Inward rotation of each camera, degrees. None turns them to converge at
        ``(0, 0, standoff_mm)``, i.e. ``atan(baseline_mm / 2 / standoff_mm)`` (8.7 degrees
        for the defaults). A given angle is absolute: the optical axes then cross at
        ``baseline_mm / 2 / tan(toe_in_deg)`` whatever the standoff (for the subject to sit
        on both axes at 30 degrees and 1.3 m, the baseline must be 1.5 m).
    projector_offset_mm : (x, y, z), mm
        Projector centre in the rig frame (default 60 mm above the cameras' centre).
    """

    baseline_mm: float = Field(400.0, gt=20.0, lt=3000.0)
    toe_in_deg: float | None = Field(
        None,
        ge=0.0,
        le=30.0,
        description="per-camera inward rotation, degrees; None = converge at standoff",
    )
    standoff_mm: float = Field(STANDOFF_MM, gt=200.0, lt=10000.0)
    projector_offset_mm: tuple[float, float, float] = (0.0, -60.0, 0.0)
    side_camera_distance_mm: float = Field(1500.0, gt=200.0)


class RigProfile(FrozenModel):
    """Everything that describes one scanner; saved with every capture."""

    schema_version: int = RIG_PROFILE_SCHEMA_VERSION
    name: str = "virtual"
    kind: Literal["virtual", "gphoto2", "folder"] = "virtual"
    left: CameraSpec = CameraSpec(serial="VIRTUAL-L")
    right: CameraSpec = CameraSpec(serial="VIRTUAL-R")
    side: CameraSpec | None = CameraSpec(
        serial="VIRTUAL-S", focal_mm=50.0, distortion=(0, 0, 0, 0, 0)
    )
    projector: ProjectorSpec = ProjectorSpec()
    geometry: RigGeometry = RigGeometry()
    pattern: StripePattern = StripePattern()
    camera_settings: CameraSettings = CameraSettings()
    trigger: TriggerSpec = TriggerSpec()

    @model_validator(mode="after")
    def _distinct_cameras(self) -> RigProfile:
        roles = [("left", self.left), ("right", self.right)] + (
            [("side", self.side)] if self.side else []
        )
        seen: dict[str, str] = {}
        for role, spec in roles:
            if spec.serial and spec.serial in seen:
                raise ValueError(
                    f"the {seen[spec.serial]} and {role} cameras have the same serial "
                    f"{spec.serial!r}: one camera cannot take two places"
                )
            if spec.serial:
                seen[spec.serial] = role
        return self

    def settings_for(self, role: str) -> CameraSettings:
        """Give the settings the ``role`` camera is to be set to.

        Parameters
        ----------
        role : {"left", "right", "side"}
            The camera.

        Returns
        -------
        CameraSettings
            The camera's own ``settings`` when it has them, else the profile's
            ``camera_settings`` (also for a role the profile has no camera for).
        """
        spec = getattr(self, role, None)
        return (
            spec.settings
            if spec is not None and spec.settings is not None
            else self.camera_settings
        )

    def to_json(self) -> str:
        """Serialise to indented JSON.

        Returns
        -------
        str
            The profile as JSON, indented by 2.
        """
        return self.model_dump_json(indent=2)

    def save(self, path: str | Path) -> None:
        """Write as JSON (``.json``) or YAML (``.yaml``/``.yml``), atomically.

        A reader sees the old profile or the new one, never half of one.

        Parameters
        ----------
        path : str or Path
            The file; its folder is created if missing. A suffix other than ``.yaml``/``.yml``
            gets JSON.

        Raises
        ------
        OSError
            If the file cannot be written; an existing profile is then left as it was.
        """
        path = Path(path)
        if path.suffix.lower() in {".yaml", ".yml"}:
            text = yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)
        else:
            text = self.to_json()
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @classmethod
    def load(cls, path: str | Path) -> RigProfile:
        """Read a profile from JSON or YAML, with a message naming the file on any error.

        Parameters
        ----------
        path : str or Path
            The file; ``.yaml``/``.yml`` is read as YAML, anything else as JSON.

        Returns
        -------
        RigProfile
            The validated profile.

        Raises
        ------
        bctscan.errors.InputError
            If the file is missing, unreadable, not JSON/YAML, or fails validation.
        """
        return load_model(cls, path, what="rig profile")


def default_profile_path() -> Path:
    r"""Give the rig profile used when none is named.

    Returns
    -------
    pathlib.Path
        ``$BCTSCAN_RIG``, else ``rig.json`` in the user configuration folder
        (``$XDG_CONFIG_HOME/bctscan``, ``~/.config/bctscan``; macOS
        ``~/Library/Application Support/bctscan``; Windows ``%APPDATA%\bctscan``). The file
        need not exist.
    """
    env = os.environ.get("BCTSCAN_RIG")
    if env:
        return Path(env)
    if sys.platform == "win32":  # pragma: no cover
        base = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    elif sys.platform == "darwin":  # pragma: no cover
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config")
    return base / "bctscan" / "rig.json"
