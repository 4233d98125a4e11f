"""Rig profiles: the validated, serialisable description of a scanner's hardware.

For the virtual rig the profile *is* the truth the renderer uses. For a real rig it holds the
nominal set-up (which camera is left, which screen the projector is on, the slide); the
stereo calibration, not the profile, is what the reconstruction trusts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import Field, model_validator

from bctscan.constants import DSLR_PIXEL_PITCH_UM, DSLR_SIZE, SCHEMA_VERSION, STANDOFF_MM
from bctscan._models import FrozenModel, load_model


class StripePattern(FrozenModel):
    """The projector slide: vertical black/white stripes with one wide black landmark.

    Column ``c`` of the slide is black when ``(c - phase_px) mod period_px < period_px / 2``,
    except that ``landmark_width_periods * period_px`` columns starting at the black stripe
    nearest ``landmark_center`` are all black (the widest black stripe, used to index the
    others).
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
    """A video projector modelled as an inverse pinhole camera."""

    width: int = Field(1920, ge=64)
    height: int = Field(1080, ge=64)
    horizontal_fov_deg: float = Field(40.0, gt=5.0, lt=120.0)
    hotspot: float = Field(0.6, ge=0.0, le=0.95, description="brightness fall-off at the edge")
    defocus_px: float = Field(0.8, ge=0.0, le=10.0, description="blur sigma, projector px")
    contrast: float = Field(300.0, ge=2.0, description="white / black luminance ratio")
    screen: int | None = Field(None, description="Qt screen index of a real projector")


class RigGeometry(FrozenModel):
    """Where the devices stand, in mm, in a frame centred between the two cameras."""

    baseline_mm: float = Field(400.0, gt=20.0, lt=3000.0)
    toe_in_deg: float | None = Field(
        None, ge=0.0, lt=30.0, description="per-camera inward rotation; None = converge at standoff"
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
