"""Rig profiles: the validated, serialisable description of a scanner's hardware.

For the virtual rig the profile *is* the truth the renderer uses. For a real rig it holds the
nominal set-up (which camera is left, which screen the projector is on, the slide); the
stereo calibration, not the profile, is what the reconstruction trusts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from pydantic import Field, model_validator

from bctscan.constants import DSLR_PIXEL_PITCH_UM, DSLR_SIZE, SCHEMA_VERSION, STANDOFF_MM
from bctscan._models import FrozenModel, load_model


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

    @property
    def black_px(self) -> int:
        """Width of a regular black stripe, whole slide px (at least 1, less than a period)."""
        b = int(np.ceil(round((1.0 - self.white_fraction) * self.period_px - 0.5, 9)))
        return min(max(b, 1), self.period_px - 1)

    @model_validator(mode="after")
    def _fits(self) -> "StripePattern":
        if self.period_px * 8 > self.width:
            raise ValueError(
                f"stripe period {self.period_px} px leaves fewer than 8 stripes on a "
                f"{self.width} px wide slide; use a smaller period_px"
            )
        return self


class CameraSpec(FrozenModel):
    """A pinhole camera with Brown–Conrady distortion (OpenCV's k1, k2, p1, p2, k3)."""

    width: int = Field(DSLR_SIZE[0], ge=64)
    height: int = Field(DSLR_SIZE[1], ge=64)
    focal_mm: float = Field(35.0, gt=1.0, lt=1000.0)
    pixel_pitch_um: float = Field(DSLR_PIXEL_PITCH_UM, gt=0.5, lt=50.0)
    distortion: tuple[float, float, float, float, float] = (-0.08, 0.06, 0.0004, -0.0003, 0.0)
    principal_offset_px: tuple[float, float] = (6.0, -4.0)
    serial: str = ""

    @property
    def focal_px(self) -> float:
        """Focal length in pixels."""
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
    roll_deg: float = Field(0.0, ge=-45.0, le=45.0, description="rotation about the optical axis, degrees")
    distortion_k1: float = Field(0.0, ge=-0.5, le=0.5, description="radial lens distortion, normalised slide coordinates")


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
        None, ge=0.0, le=30.0, description="per-camera inward rotation, degrees; None = converge at standoff"
    )
    standoff_mm: float = Field(STANDOFF_MM, gt=200.0, lt=10000.0)
    projector_offset_mm: tuple[float, float, float] = (0.0, -60.0, 0.0)
    side_camera_distance_mm: float = Field(1500.0, gt=200.0)


class RigProfile(FrozenModel):
    """Everything that describes one scanner; saved with every capture."""

    schema_version: int = SCHEMA_VERSION
    name: str = "virtual"
    kind: Literal["virtual", "gphoto2", "folder"] = "virtual"
    left: CameraSpec = CameraSpec(serial="VIRTUAL-L")
    right: CameraSpec = CameraSpec(serial="VIRTUAL-R")
    side: CameraSpec | None = CameraSpec(serial="VIRTUAL-S", focal_mm=50.0, distortion=(0, 0, 0, 0, 0))
    projector: ProjectorSpec = ProjectorSpec()
    geometry: RigGeometry = RigGeometry()
    pattern: StripePattern = StripePattern()

    def to_json(self) -> str:
        """Serialise to indented JSON."""
        return self.model_dump_json(indent=2)

    def save(self, path: str | Path) -> None:
        """Write as JSON (``.json``) or YAML (``.yaml``/``.yml``)."""
        path = Path(path)
        if path.suffix.lower() in {".yaml", ".yml"}:
            path.write_text(yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False))
        else:
            path.write_text(self.to_json())

    @classmethod
    def load(cls, path: str | Path) -> "RigProfile":
        """Read a profile from JSON or YAML, with a message naming the file on any error."""
        return load_model(cls, path, what="rig profile")
