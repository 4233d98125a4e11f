"""The named scenes: ``default``, ``hard``, ``ptotic`` and ``plane``.

:func:`named_scene` builds one as a :class:`~bctscan.sim.SceneConfig`; :func:`resolve_scene`
takes a name, a scene file (:func:`~bctscan.sim.load_scene`) or a config.
"""

from __future__ import annotations

from pathlib import Path

from bctscan.errors import InputError
from bctscan.rig._profile import RigProfile
from bctscan.sim._config import (
    BreastParams,
    DefectParams,
    LightParams,
    MannequinParams,
    SceneConfig,
    SkinParams,
    load_scene,
)


def _hard() -> SceneConfig:
    b = BreastParams(projection_mm=62.0, ptosis_mm=26.0)
    return SceneConfig(
        name="hard",
        mannequin=MannequinParams(
            left=b.model_copy(update={"projection_mm": 54.0, "radius_mm": 74.0, "ptosis_mm": 20.0}),
            right=b,
            defect=DefectParams(
                side="left", depth_mm=12.0, radius_mm=30.0, position_mm=(26.0, 30.0)
            ),
        ),
        skin=SkinParams(
            tone=0.9, variation=0.12, birthmarks=8, scar=True, marker_dots=5, areola_darkening=0.45
        ),
        light=LightParams(ambient=0.12, exposure=0.9),
        rig=RigProfile(
            projector=RigProfile().projector.model_copy(update={"hotspot": 0.85, "contrast": 120.0})
        ),
        pose_yaw_deg=4.0,
    )


def _ptotic() -> SceneConfig:
    b = BreastParams(
        projection_mm=80.0,
        radius_mm=92.0,
        upper_mm=105.0,
        lower_mm=70.0,
        ptosis_mm=55.0,
        fold_alpha=0.38,
    )
    return SceneConfig(
        name="ptotic",
        mannequin=MannequinParams(
            left=b,
            right=b.model_copy(update={"ptosis_mm": 60.0, "projection_mm": 84.0}),
            nipple_height_mm=385.0,
        ),
        skin=SkinParams(tone=0.45, birthmarks=4, marker_dots=3),
        rig=RigProfile(projector=RigProfile().projector.model_copy(update={"hotspot": 0.6})),
    )


def _default() -> SceneConfig:
    return SceneConfig(
        name="default",
        mannequin=MannequinParams(
            right=BreastParams(projection_mm=57.0, ptosis_mm=20.0, offset_mm=(2.0, -3.0))
        ),
        rig=RigProfile(projector=RigProfile().projector.model_copy(update={"hotspot": 0.4})),
    )


def _plane() -> SceneConfig:
    return SceneConfig(
        name="plane",
        target="plane",
        light=LightParams(ambient=0.05, exposure=1.0),
        skin=SkinParams(variation=0.0, birthmarks=0),
        rig=RigProfile(projector=RigProfile().projector.model_copy(update={"hotspot": 0.3})),
    )


SCENES = {"default": _default, "hard": _hard, "ptotic": _ptotic, "plane": _plane}


def named_scene(name: str) -> SceneConfig:
    """A built-in scene by name (``default``, ``hard``, ``ptotic``, ``plane``).

    Parameters
    ----------
    name : str
        A key of :data:`SCENES`.

    Returns
    -------
    SceneConfig

    Raises
    ------
    InputError
        If there is no scene of that name.
    """
    try:
        return SCENES[name]()
    except KeyError:
        raise InputError(
            f"unknown scene {name!r}; choose one of {', '.join(SCENES)} or pass --config FILE"
        ) from None


def resolve_scene(scene: str | Path | SceneConfig) -> SceneConfig:
    """A scene from a name, a JSON/YAML path, or a config object.

    Parameters
    ----------
    scene : str, Path or SceneConfig
        A built-in scene's name, a path ending ``.json``/``.yaml``/``.yml``, or the config
        itself (returned as it is).

    Returns
    -------
    SceneConfig
    """
    if isinstance(scene, SceneConfig):
        return scene
    if isinstance(scene, Path) or (
        isinstance(scene, str) and scene.lower().endswith((".json", ".yaml", ".yml"))
    ):
        return load_scene(scene)
    return named_scene(str(scene))
