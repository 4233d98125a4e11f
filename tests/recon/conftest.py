"""Fixtures for the reconstruction tests: analytic stereo renders (see ``recon_synth``)."""

from __future__ import annotations

import pytest

from tests.recon.recon_synth import Scene
from tests.recon.recon_synth import make_scene as _make


@pytest.fixture(scope="session")
def synth_torso() -> Scene:
    """1200x800 analytic torso (chest plane + two spheres), period ~12 px, slight distortion."""
    return _make("torso", focal_px=2600.0, distortion=(-0.05, 0.02, 0.0, 0.0, 0.0))


@pytest.fixture(scope="session")
def synth_plane() -> Scene:
    """1200x800 analytic tilted plane; the slide ends inside the picture (physical stripe ends)."""
    return _make("plane", focal_px=2600.0, projector_fov_deg=26.0)
