"""Fixtures for the reconstruction tests: analytic stereo renders (see ``recon_synth``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from recon_synth import SynthRig, calibration_for, plane_scene, render, torso_scene  # noqa: E402


class Scene:
    def __init__(self, rig, surfaces, left, right, truth, calib):
        self.rig, self.surfaces, self.left, self.right, self.truth, self.calib = rig, surfaces, left, right, truth, calib


def _make(kind: str, **rig_kw) -> Scene:
    rig = SynthRig(**rig_kw)
    surfaces = torso_scene(rig) if kind == "torso" else plane_scene(rig)
    left, right, truth = render(rig, surfaces)
    return Scene(rig, surfaces, left, right, truth, calibration_for(rig))


@pytest.fixture(scope="session")
def synth_torso() -> Scene:
    """1200x800 analytic torso (chest plane + two spheres), period ~12 px, slight distortion."""
    return _make("torso", focal_px=2600.0, distortion=(-0.05, 0.02, 0.0, 0.0, 0.0))


@pytest.fixture(scope="session")
def synth_plane() -> Scene:
    """1200x800 analytic tilted plane; the slide ends inside the picture (physical stripe ends)."""
    return _make("plane", focal_px=2600.0, projector_fov_deg=26.0)
