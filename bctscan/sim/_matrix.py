"""A matrix of virtual scenes: the rooms, rigs, slides, sensors and subjects of clinics.

The rooms, rigs, slides, sensors and subjects the reconstruction meets in clinics, each a
change of ONE thing from the ``default`` scene (light skin, black backdrop, 400 mm baseline
converging at 1.3 m, 12 px stripes), except ``ptotic``.

:func:`matrix_cases` gives them by short name; :data:`MATRIX_NOTES` says what each changes.
"""

from __future__ import annotations

from bctscan.sim._config import ArmParams, SceneConfig, SensorOverride
from bctscan.sim._scenes import named_scene

#: What each case of :func:`matrix_cases` changes from the default scene.
MATRIX_NOTES: dict[str, str] = {
    "black-backdrop": "the default scene: black cloth 900 mm behind the torso's axis",
    "wall-250": (
        "painted wall (albedo 0.5) 250 mm behind the back: stripes and the torso's shadow on it"
    ),
    "wall-600": "painted wall (albedo 0.5) 600 mm behind the back",
    "wall-1000": "painted wall (albedo 0.5) 1000 mm behind the back",
    "arms": "arms hanging at the sides, 20 mm from the torso",
    "hand-on-hip": "arms; the left hand on the hip, elbow out",
    "baseline-250": "250 mm baseline, converging at 1.3 m",
    "baseline-500": "500 mm baseline, converging at 1.3 m",
    "toe-in-5": "cameras toed in 5 degrees: axes cross at 2.3 m, behind the subject",
    "toe-in-15": (
        "500 mm baseline, cameras toed in 15 degrees (30 degrees between the axes, crossing at "
        "0.93 m)"
    ),
    "toe-in-30": "cameras toed in 30 degrees on a 1.5 m baseline: axes cross at the subject, 1.3 m",
    "distance-0.9": "subject at 0.9 m; 24 mm lenses to keep the torso in frame",
    "distance-1.6": "subject at 1.6 m, same 35 mm lenses (smaller in the image)",
    "proj-offset": "projector 150 mm right, 200 mm above, 50 mm behind the cameras' centre",
    "proj-roll+10": "projector rolled 10 degrees clockwise (seen from behind it)",
    "proj-roll-10": "projector rolled 10 degrees anticlockwise",
    "proj-k1+0.05": "projector lens with radial distortion k1 = +0.05",
    "proj-k1-0.05": "projector lens with radial distortion k1 = -0.05",
    "period-8": "stripe period 8 projector px",
    "period-24": "stripe period 24 projector px",
    # the landmark is always a whole number of periods plus one black stripe wide, so
    # 1.0 and 1.5 make the same slide (1.5 periods, the default), 2.0-3.0 one of 2.5
    # periods, 3.5 one of 3.5, 4.0 one of 4.5 (see bctscan.rig.landmark_columns)
    **{
        f"landmark-{w:.1f}": f"landmark_width_periods {w:.1f}"
        for w in (1.0, 2.0, 2.5, 3.0, 3.5, 4.0)
    },
    "landmark-1.5": "landmark_width_periods 1.5: the default scene, completing the series",
    "duty-0.4": "slide with 40 % white per period (period 10 px: 6 black, 4 white)",
    "duty-0.6": "slide with 60 % white per period (period 10 px: 4 black, 6 white)",
    "exposure+1": "right camera exposed 1 stop more than the left (skin highlights clip)",
    "exposure-1": "right camera exposed 1 stop less than the left",
    "white-balance": "left camera warm (R 1.15, B 0.85), right camera cool (R 0.85, B 1.2)",
    "blur": "right camera's lens blur sigma 1.8 px (left 0.6 px)",
    "blur-both-2.5": (
        "both cameras' lens blur sigma 2.5 px (focus missed: a quarter of the stripe period at "
        "full size, half of it at half size)"
    ),
    "jpeg-70": "right camera's JPEG quality 70 (left 93)",
    "tiff12": "both cameras deliver 12-bit TIFF (tone curve gamma 2.2)",
    "tiff12-linear": "both cameras deliver linear 12-bit TIFF (gamma 1, as raw data)",
    "png16": "both cameras deliver 16-bit PNG (gamma 2.2)",
    "dark-skin": "very dark skin (tone 0.9)",
    "ptotic": "the built-in ptotic scene (large, low breasts; medium skin; strong hot spot)",
}


def _with(cfg: SceneConfig, name: str, **parts) -> SceneConfig:
    """``cfg`` renamed, with sub-models updated: ``light={"ambient": 0.1}``, ``rig={...}``."""
    update = {"name": name}
    for key, fields in parts.items():
        update[key] = getattr(cfg, key).model_copy(update=fields)
    return SceneConfig.model_validate(cfg.model_copy(update=update).model_dump())


def _rig(cfg: SceneConfig, name: str, **parts) -> SceneConfig:
    """``cfg`` with parts of its rig profile updated: ``geometry={...}``, ``projector={...}``."""
    rig = cfg.rig
    update = {key: getattr(rig, key).model_copy(update=fields) for key, fields in parts.items()}
    return _with(cfg, name, rig=update)


def matrix_cases() -> dict[str, SceneConfig]:
    """The scene matrix, by case name (see :data:`MATRIX_NOTES`).

    Returns
    -------
    dict of str -> SceneConfig
        Each config named after its case, validated; render any with
        :func:`bctscan.sim.simulate`.
    """
    base = named_scene("default")
    out: dict[str, SceneConfig] = {"black-backdrop": _with(base, "black-backdrop")}
    for gap in (250, 600, 1000):
        out[f"wall-{gap}"] = _with(
            base,
            f"wall-{gap}",
            light={"backdrop_albedo": 0.5, "backdrop_gap_mm": float(gap), "backdrop_grain": 0.03},
        )
    out["arms"] = _with(base, "arms", mannequin={"arms": ArmParams()})
    out["hand-on-hip"] = _with(
        base, "hand-on-hip", mannequin={"arms": ArmParams(hand_on_hip="left")}
    )

    for b in (250, 500):
        out[f"baseline-{b}"] = _rig(base, f"baseline-{b}", geometry={"baseline_mm": float(b)})
    out["toe-in-5"] = _rig(base, "toe-in-5", geometry={"toe_in_deg": 5.0})
    out["toe-in-15"] = _rig(base, "toe-in-15", geometry={"toe_in_deg": 15.0, "baseline_mm": 500.0})
    out["toe-in-30"] = _rig(base, "toe-in-30", geometry={"toe_in_deg": 30.0, "baseline_mm": 1500.0})
    lenses = {"focal_mm": 24.0}
    out["distance-0.9"] = _rig(
        base, "distance-0.9", geometry={"standoff_mm": 900.0}, left=lenses, right=lenses
    )
    out["distance-1.6"] = _rig(base, "distance-1.6", geometry={"standoff_mm": 1600.0})
    out["proj-offset"] = _rig(
        base, "proj-offset", geometry={"projector_offset_mm": (150.0, -200.0, -50.0)}
    )
    for roll in (10, -10):
        out[f"proj-roll{roll:+d}"] = _rig(
            base, f"proj-roll{roll:+d}", projector={"roll_deg": float(roll)}
        )
    for k1 in (0.05, -0.05):
        out[f"proj-k1{k1:+.2f}"] = _rig(base, f"proj-k1{k1:+.2f}", projector={"distortion_k1": k1})

    for period in (8, 24):
        out[f"period-{period}"] = _rig(base, f"period-{period}", pattern={"period_px": period})
    for i in range(7):
        w = 1.0 + 0.5 * i
        out[f"landmark-{w:.1f}"] = _rig(
            base, f"landmark-{w:.1f}", pattern={"landmark_width_periods": w}
        )
    for duty in (0.4, 0.6):
        out[f"duty-{duty}"] = _rig(
            base, f"duty-{duty}", pattern={"period_px": 10, "white_fraction": duty}
        )

    for stops in (1, -1):
        out[f"exposure{stops:+d}"] = _with(
            base,
            f"exposure{stops:+d}",
            sensor={"right": SensorOverride(exposure_stops=float(stops))},
        )
    out["white-balance"] = _with(
        base,
        "white-balance",
        sensor={
            "left": SensorOverride(white_balance=(1.15, 1.0, 0.85)),
            "right": SensorOverride(white_balance=(0.85, 1.0, 1.2)),
        },
    )
    out["blur"] = _with(base, "blur", sensor={"right": SensorOverride(blur_px=1.8)})
    out["blur-both-2.5"] = _with(base, "blur-both-2.5", sensor={"blur_px": 2.5})
    out["jpeg-70"] = _with(base, "jpeg-70", sensor={"right": SensorOverride(jpeg_quality=70)})
    out["tiff12"] = _with(base, "tiff12", sensor={"output": "tiff12"})
    out["tiff12-linear"] = _with(base, "tiff12-linear", sensor={"output": "tiff12", "gamma": 1.0})
    out["png16"] = _with(base, "png16", sensor={"output": "png16"})

    out["dark-skin"] = _with(base, "dark-skin", skin={"tone": 0.9})
    out["ptotic"] = _with(named_scene("ptotic"), "ptotic")
    assert set(out) == set(MATRIX_NOTES), set(out) ^ set(MATRIX_NOTES)
    return out
