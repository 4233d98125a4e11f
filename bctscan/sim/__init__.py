"""The virtual rig's world: mannequin, projector, DSLRs, chessboards and exact ground truth.

A parametric mannequin, a ray-traced stripe projector and two DSLRs, calibration chessboards,
and exact ground truth.

Main entry points: :func:`simulate` writes a capture folder (images, rig profile, calibration
views, ground truth); :func:`load_truth` reads its :class:`GroundTruth`;
:func:`true_calibration` gives its exact stereo calibration; :func:`matrix_cases` the scenes
of the test matrix (rooms, rigs, slides, sensors, subjects);
:func:`virtual_rig` gives the same world as a :class:`~bctscan.rig.Rig` (importing this package
registers it as the ``"virtual"`` kind that :func:`bctscan.rig.open_rig` opens).

Rendering needs the ray tracer of the ``[sim]`` extra; reading a capture's ground truth, its
true calibration or the matrix's scene definitions does not, so the rendering names
(:class:`World`, :func:`ground_truth`, :func:`simulate`, :func:`render_calibration_views`) are
loaded when first used, and a missing extra is then named in one line.
"""

from bctscan.sim._camera import (
    PinholeCamera,
    ProjectorModel,
    RigGeometryTruth,
    build_rig,
    distort_normalized,
    undistort_normalized,
)
from bctscan.sim._config import (
    ArmParams,
    BreastParams,
    CalibViewParams,
    DefectParams,
    LightParams,
    MannequinParams,
    PlaneParams,
    SceneConfig,
    SensorOverride,
    SensorParams,
    SkinParams,
    load_scene,
    scaled_profile,
)
from bctscan.sim._mannequin import Mannequin, TorsoSurface, make_mannequin
from bctscan.sim._matrix import MATRIX_NOTES, matrix_cases
from bctscan.sim._scenes import SCENES, named_scene, resolve_scene
from bctscan.sim._stripes import slide_value, white_intervals
from bctscan.sim._true_calib import true_calibration
from bctscan.sim._truth import GroundTruth, load_truth
from bctscan.sim._virtual_calib import calibration_board, calibration_pairs
from bctscan.sim._virtual_rig import MirrorProjector, VirtualCamera, VirtualProjector, virtual_rig

__all__ = [
    "MATRIX_NOTES",
    "SCENES",
    "ArmParams",
    "BreastParams",
    "CalibViewParams",
    "DefectParams",
    "GroundTruth",
    "LightParams",
    "Mannequin",
    "MannequinParams",
    "MirrorProjector",
    "PinholeCamera",
    "PlaneParams",
    "ProjectorModel",
    "RigGeometryTruth",
    "SceneConfig",
    "SensorOverride",
    "SensorParams",
    "SkinParams",
    "TorsoSurface",
    "World",
    "build_rig",
    "calibration_board",
    "calibration_pairs",
    "distort_normalized",
    "ground_truth",
    "load_scene",
    "load_truth",
    "make_mannequin",
    "matrix_cases",
    "named_scene",
    "render_calibration_views",
    "resolve_scene",
    "scaled_profile",
    "simulate",
    "slide_value",
    "true_calibration",
    "undistort_normalized",
    "virtual_rig",
    "VirtualCamera",
    "VirtualProjector",
    "white_intervals",
]


_RENDERING = {
    "World": "_render",
    "ground_truth": "_ground_truth",
    "simulate": "_simulate",
    "render_calibration_views": "_simulate",
}


def __getattr__(name: str):
    if name in _RENDERING:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_RENDERING[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
