"""Scene configuration: frozen, validated, serialisable models of all the virtual rig renders.

A :class:`SceneConfig` holds the mannequin's shape (and arms), the skin, the room light and
backdrop, the camera sensor effects (shared, and per camera), the calibration-board session
and the :class:`~bctscan.rig.RigProfile` (cameras, projector, slide, geometry).
Any scene can be written to and read from JSON or YAML (:func:`load_scene`); the named
scenes (``default``, ``hard``, ``ptotic``, ``plane``) are in :mod:`bctscan.sim._scenes`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from bctscan._models import FrozenModel, load_model
from bctscan.constants import SCENE_SCHEMA_VERSION
from bctscan.errors import InputError
from bctscan.rig._profile import RigProfile


class BreastParams(FrozenModel):
    """One breast, in the mannequin's frame (mm).

    The breast is a dome on the chest wall: ``h = projection * (1 - rho^2)^alpha`` with the
    exponent ``alpha`` small at the bottom (a steep inframammary fold, a crease) and large at
    the top (a gradual upper pole); then every point is dropped by
    ``ptosis_mm * (h / projection)^1.5``, so the lower pole hangs over the fold.
    """

    projection_mm: float = Field(
        55.0, ge=0.0, le=150.0, description="forward projection of the apex"
    )
    radius_mm: float = Field(78.0, gt=20.0, le=160.0, description="half-width of the base")
    upper_mm: float = Field(95.0, gt=20.0, le=200.0, description="base extent above the apex")
    lower_mm: float = Field(
        62.0, gt=15.0, le=150.0, description="base extent below the apex (to the fold)"
    )
    ptosis_mm: float = Field(18.0, ge=0.0, le=90.0, description="drop of the apex under gravity")
    fold_alpha: float = Field(
        0.45, gt=0.2, le=1.5, description="dome exponent at the fold (<1: crease)"
    )
    offset_mm: tuple[float, float] = Field(
        (0.0, 0.0), description="(lateral, vertical) shift of the apex from its nominal place"
    )


class DefectParams(FrozenModel):
    """A lumpectomy defect: a smooth dent in one breast."""

    side: Literal["left", "right"] = "left"
    depth_mm: float = Field(8.0, ge=0.0, le=40.0)
    radius_mm: float = Field(28.0, gt=3.0, le=80.0)
    position_mm: tuple[float, float] = Field(
        (30.0, 25.0),
        description="(lateral, up) from the apex, mm; lateral is away from the midline",
    )


class ArmParams(FrozenModel):
    """Two arms, as tapered tubes with round ends, beside the torso (mm, degrees).

    Each arm is one closed surface from the shoulder to the finger tips, separate from the
    torso: the shoulder joint sits at 86 % of ``height_mm``, and the arm is moved sideways
    until its closest approach to the torso (breasts included) is ``gap_mm``. A hanging arm
    points down and out by ``abduction_deg``, forward by ``flexion_deg``, the forearm bent
    forward by ``elbow_flexion_deg`` more. With ``hand_on_hip`` that side's hand rests on
    the hip instead (closest approach 2 mm), fingers forward, wrist at 22 % of
    ``height_mm``, elbow out to the side and a little back.

    Arms are in the ray-traced scene and in the ground-truth mesh, never in the breast ROI.
    The mannequin is cut at the hips, so a hanging hand reaches below the cut (out of frame
    at the usual stand-off).
    """

    upper_arm_mm: float = Field(290.0, ge=150.0, le=450.0, description="shoulder joint to elbow")
    forearm_mm: float = Field(250.0, ge=150.0, le=400.0, description="elbow to wrist")
    hand_mm: float = Field(
        175.0, ge=80.0, le=260.0, description="wrist to the finger-tip cap's centre"
    )
    shoulder_radius_mm: float = Field(
        45.0, ge=20.0, le=90.0, description="upper arm at the shoulder"
    )
    elbow_radius_mm: float = Field(37.0, ge=15.0, le=80.0)
    wrist_radius_mm: float = Field(26.0, ge=10.0, le=60.0)
    gap_mm: float = Field(
        20.0, ge=2.0, le=200.0, description="closest approach of a hanging arm to the torso"
    )
    abduction_deg: float = Field(
        8.0, ge=0.0, le=60.0, description="hanging arm turned out from vertical"
    )
    flexion_deg: float = Field(4.0, ge=-30.0, le=45.0, description="hanging arm swung forward")
    elbow_flexion_deg: float = Field(
        10.0, ge=0.0, le=60.0, description="hanging forearm bent forward"
    )
    hand_on_hip: Literal["left", "right"] | None = Field(
        None, description="anatomical side whose hand rests on the hip (elbow out)"
    )
    n_around: int = Field(128, ge=16, le=1024, description="mesh vertices around each arm")

    @model_validator(mode="after")
    def _tapers(self) -> ArmParams:
        if not (self.shoulder_radius_mm >= self.elbow_radius_mm >= self.wrist_radius_mm):
            raise ValueError(
                "arm radii must taper from the shoulder to the wrist: "
                f"{self.shoulder_radius_mm} >= {self.elbow_radius_mm} >= {self.wrist_radius_mm} mm "
                "does not hold"
            )
        return self


class MannequinParams(FrozenModel):
    """A parametric female torso from the hips to the neck base (mm).

    Anatomical left is the mannequin's +x (it appears on the image right, facing the rig).
    """

    height_mm: float = Field(640.0, ge=400.0, le=900.0, description="hips to neck base")
    neck_mm: float = Field(45.0, ge=1.0, le=150.0, description="neck stump above the neck base")
    hip_half_width_mm: float = Field(165.0, gt=80.0, le=260.0)
    waist_half_width_mm: float = Field(120.0, gt=70.0, le=220.0)
    chest_half_width_mm: float = Field(142.0, gt=80.0, le=240.0)
    shoulder_half_width_mm: float = Field(160.0, gt=80.0, le=260.0)
    chest_depth_mm: float = Field(
        95.0, gt=50.0, le=200.0, description="front half-depth at the bust"
    )
    back_depth_mm: float = Field(92.0, gt=50.0, le=200.0)
    nipple_spacing_mm: float = Field(172.0, gt=100.0, le=320.0)
    nipple_height_mm: float = Field(
        368.0, gt=150.0, le=700.0, description="apex height before ptosis"
    )
    left: BreastParams = BreastParams()
    right: BreastParams = BreastParams()
    defect: DefectParams | None = None
    nipple_mm: float = Field(4.0, ge=0.0, le=12.0, description="nipple height above the areola")
    n_around: int = Field(680, ge=64, le=4000, description="mesh columns around the torso")
    n_rows: int = Field(380, ge=32, le=4000, description="mesh rows, hips to neck")
    arms: ArmParams | None = Field(None, description="arms beside the torso; None: a torso only")


class SkinParams(FrozenModel):
    """Skin appearance: albedo colour and the marks on it."""

    tone: float = Field(0.15, ge=0.0, le=1.0, description="0 = very light, 1 = very dark")
    variation: float = Field(
        0.08, ge=0.0, le=0.5, description="low-frequency albedo variation (rel.)"
    )
    birthmarks: int = Field(3, ge=0, le=40)
    scar: bool = False
    marker_dots: int = Field(0, ge=0, le=12, description="radiotherapy tattoo dots")
    areola_darkening: float = Field(0.35, ge=0.0, le=0.9)


class LightParams(FrozenModel):
    """Room light, exposure and the backdrop (linear units, 1.0 = sensor saturation).

    The backdrop is a plane square to the rig's axis behind the subject, lit by the
    projector (stripes and the subject's cast shadow fall on it) and the room. The default
    is black cloth; a painted wall is ``backdrop_albedo ~ 0.5``, ``backdrop_grain ~ 0.03``.

    Attributes
    ----------
    backdrop_distance_mm : float
        Distance of the backdrop behind the mannequin's vertical axis (not its back), along
        the rig's z axis, mm. The default torso's back is about 90-105 mm behind its axis.
    backdrop_gap_mm : float or None
        If set, place the backdrop this far behind the rearmost point of the subject (the
        back, or the plane target), along the rig's z axis, mm; overrides
        ``backdrop_distance_mm``.
    backdrop_grain : float
        Relative per-pixel albedo texture of the backdrop (cloth weave), standard deviation.
    """

    projector_power: float = Field(
        1.0, gt=0.0, le=10.0, description="white-stripe irradiance at the standoff"
    )
    ambient: float = Field(
        0.08, ge=0.0, le=1.0, description="diffuse room light, relative to the projector"
    )
    exposure: float = Field(1.0, gt=0.0, le=20.0)
    backdrop_albedo: float = Field(
        0.008, ge=0.0, le=1.0, description="black cloth behind the subject"
    )
    backdrop_distance_mm: float = Field(
        900.0, gt=100.0, description="behind the mannequin's axis, mm"
    )
    backdrop_gap_mm: float | None = Field(
        None, ge=0.0, le=5000.0, description="behind the subject's back, mm"
    )
    backdrop_grain: float = Field(
        0.15, ge=0.0, le=0.5, description="per-pixel albedo texture (std, relative)"
    )


class SensorOverride(FrozenModel):
    """What one camera of the stereo pair does differently from the shared :class:`SensorParams`.

    Attributes
    ----------
    exposure_stops : float
        Exposure relative to the scene's ``LightParams.exposure``, stops (+1: twice the light
        on the sensor).
    white_balance : (r, g, b) float
        Gains the camera applies per channel to the raw signal (after the noise, before the
        tone curve); values above 1 can clip.
    blur_px : float or None
        Lens blur sigma, px, instead of ``SensorParams.blur_px``.
    gamma : float or None
        Tone-curve exponent instead of ``SensorParams.gamma``.
    jpeg_quality : int or None
        Instead of ``SensorParams.jpeg_quality`` (JPEG output and calibration views).
    """

    exposure_stops: float = Field(0.0, ge=-4.0, le=4.0, description="relative exposure, stops")
    white_balance: tuple[float, float, float] = Field((1.0, 1.0, 1.0), description="R, G, B gains")
    blur_px: float | None = Field(None, ge=0.0, le=5.0, description="lens blur sigma, px")
    gamma: float | None = Field(None, gt=0.5, le=4.0)
    jpeg_quality: int | None = Field(None, ge=50, le=100)

    @model_validator(mode="after")
    def _gains(self) -> SensorOverride:
        if not all(0.2 <= g <= 5.0 for g in self.white_balance):
            raise ValueError(f"white_balance gains {self.white_balance} must each lie in [0.2, 5]")
        return self


class SensorParams(FrozenModel):
    """What the camera does to the light: blur, noise, tone curve, file format.

    Attributes
    ----------
    left, right : SensorOverride or None
        Per-camera differences of the stereo pair (the side camera uses the shared values).
    output : {"jpeg", "png16", "tiff12"}
        File the stereo cameras deliver: 8-bit JPEG (``left.jpg``), 16-bit PNG with the
        full 0-65535 range (``left.png``), or 12-bit values 0-4095 in a 16-bit TIFF
        (``left.tif``). All go through the tone curve (``gamma``; 1.0 keeps them linear,
        as a raw converter's output). The side camera and the calibration views stay JPEG.
    """

    blur_px: float = Field(0.6, ge=0.0, le=5.0, description="lens blur sigma, px")
    full_well_e: float = Field(9000.0, gt=10.0, description="electrons at saturation (shot noise)")
    read_noise_e: float = Field(8.0, ge=0.0)
    gamma: float = Field(2.2, gt=0.5, le=4.0)
    vignetting: float = Field(0.15, ge=0.0, le=0.9, description="brightness loss at the corner")
    jpeg_quality: int = Field(93, ge=50, le=100)
    edge_samples: bool = Field(True, description="anti-alias silhouettes with 2x2 sub-pixel rays")
    left: SensorOverride | None = None
    right: SensorOverride | None = None
    output: Literal["jpeg", "png16", "tiff12"] = "jpeg"

    def override(self, role: str) -> SensorOverride | None:
        """The per-camera override of ``role`` (``"left"``, ``"right"``; None for others).

        Parameters
        ----------
        role : str
            Camera role: ``"left"``, ``"right"`` or ``"side"``.

        Returns
        -------
        SensorOverride or None
            None where the camera has no override (it uses these settings).
        """
        return self.left if role == "left" else self.right if role == "right" else None


class CalibViewParams(FrozenModel):
    """The chessboard session rendered for calibration."""

    views: int = Field(15, ge=0, le=60)
    cols: int = Field(9, ge=3, le=30, description="inner corners across")
    rows: int = Field(6, ge=3, le=30, description="inner corners down")
    square_mm: float = Field(30.0, gt=2.0, le=200.0)
    border_mm: float = Field(30.0, ge=5.0, description="white margin beyond the outer squares")
    max_tilt_deg: float = Field(35.0, ge=0.0, le=70.0)


class PlaneParams(FrozenModel):
    """A flat white target instead of the mannequin (for geometry tests)."""

    depth_mm: float = Field(1300.0, gt=200.0, description="distance along the left camera's axis")
    half_size_mm: float = Field(700.0, gt=10.0)
    albedo: float = Field(0.7, gt=0.0, le=1.0)


class SceneConfig(FrozenModel):
    """Everything the virtual rig needs to render a capture."""

    schema_version: int = SCENE_SCHEMA_VERSION
    name: str = "custom"
    target: Literal["mannequin", "plane"] = "mannequin"
    mannequin: MannequinParams = MannequinParams()
    plane: PlaneParams = PlaneParams()
    pose_yaw_deg: float = Field(
        0.0, ge=-45.0, le=45.0, description="mannequin turned about its vertical axis"
    )
    pose_offset_mm: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="mannequin shift in the rig frame (x right, y down, z forward)"
    )
    aim_height_mm: float = Field(
        395.0, description="mannequin height on the rig's optical centre line"
    )
    skin: SkinParams = SkinParams()
    light: LightParams = LightParams()
    sensor: SensorParams = SensorParams()
    calibration: CalibViewParams = CalibViewParams()
    rig: RigProfile = RigProfile()

    @classmethod
    def load(cls, path: str | Path) -> SceneConfig:
        """Read a scene from JSON or YAML (:func:`load_scene`).

        Parameters
        ----------
        path : str or Path
            A ``.json``, ``.yaml`` or ``.yml`` file.

        Returns
        -------
        SceneConfig
        """
        return load_scene(path)

    def save(self, path: str | Path) -> None:
        """Write the scene as YAML (``.yaml``, ``.yml``) or else as JSON.

        Parameters
        ----------
        path : str or Path
            File to write (replaced if it exists).
        """
        import yaml

        path = Path(path)
        if path.suffix.lower() in {".yaml", ".yml"}:
            path.write_text(yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False))
        else:
            path.write_text(self.model_dump_json(indent=2))


def load_scene(path: str | Path) -> SceneConfig:
    """Read a scene from JSON or YAML.

    Parameters
    ----------
    path : str or Path
        A ``.json``, ``.yaml`` or ``.yml`` file.

    Returns
    -------
    SceneConfig
        The validated scene.

    Raises
    ------
    InputError
        If the file is missing, malformed or fails validation (the message names the field).
    """
    return load_model(SceneConfig, path, what="scene config")


def scaled_profile(profile: RigProfile, scale: float) -> RigProfile:
    """The rig profile with every camera's image size and focal length (px) scaled by ``scale``.

    The field of view is unchanged: the pixel pitch grows by ``1 / scale``.

    Parameters
    ----------
    profile : RigProfile
        The full-size profile.
    scale : float
        Image size factor, 0.05 to 4 (0.5: half the width and height).

    Returns
    -------
    RigProfile
        ``profile`` itself for scale 1, else a copy.

    Raises
    ------
    InputError
        If ``scale`` is out of range.
    """
    if not (0.05 <= scale <= 4.0):
        raise InputError(f"scale {scale} is out of range; use 0.05 to 4")
    if scale == 1.0:
        return profile

    def cam(c):
        if c is None:
            return None
        return c.model_copy(
            update={
                "width": int(round(c.width * scale)),
                "height": int(round(c.height * scale)),
                "pixel_pitch_um": c.pixel_pitch_um / scale,
                "principal_offset_px": (
                    c.principal_offset_px[0] * scale,
                    c.principal_offset_px[1] * scale,
                ),
            }
        )

    return profile.model_copy(
        update={"left": cam(profile.left), "right": cam(profile.right), "side": cam(profile.side)}
    )
