"""The small holes a scan leaves (a dark areola): found, and their centre put back on the skin."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bctscan.assess._compare import vertex_normals
from bctscan.assess._holes import boundary_loops, small_holes


def _dome_with_hole(radius_mm: float, hole_mm: float):
    m = trimesh.creation.icosphere(subdivisions=6, radius=radius_mm)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    top = np.array([0.0, 0.0, radius_mm])
    centre = v[f].mean(axis=1)
    # the front half of the sphere (a breast's dome), with a hole round its apex
    keep = (centre[:, 2] > 0.0) & (np.linalg.norm(centre - top, axis=1) > hole_mm)
    return v, f[keep], top


def test_a_hole_s_centre_is_put_back_on_the_dome_not_left_inside_it():
    v, f, apex = _dome_with_hole(35.0, 9.0)
    holes = small_holes(v, f, vertex_normals(v, f))
    assert len(holes) == 1  # the hole, not the dome's outline
    rim = min(boundary_loops(f), key=lambda lp: np.linalg.norm(v[lp].mean(axis=0) - apex))
    rim_centroid = v[rim].mean(axis=0)
    sagitta = np.linalg.norm(rim_centroid - apex)
    assert sagitta > 1.0  # the rim's centre is inside the dome by more than 1 mm
    assert np.linalg.norm(holes[0, :3] - apex) < 0.15 * sagitta
    assert 55.0 < holes[0, 3] < 90.0  # the perimeter of a jagged ~9 mm circle


@pytest.mark.parametrize(
    "what, hole_mm",
    [("a gap of a stripe or two, 10 mm across", 5.0), ("a wound or a lost region", 30.0)],
)
def test_holes_smaller_or_larger_than_an_areola_are_not_kept(what, hole_mm):
    v, f, _ = _dome_with_hole(60.0, hole_mm)
    assert len(small_holes(v, f, vertex_normals(v, f))) == 0, what


def test_a_long_gap_along_a_stripe_is_not_an_areola():
    m = trimesh.creation.icosphere(subdivisions=6, radius=60.0)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    c = v[f].mean(axis=1)
    slot = (c[:, 2] > 50.0) & (np.abs(c[:, 1]) < 3.0) & (np.abs(c[:, 0]) < 15.0)  # 30 x 6 mm
    f = f[(c[:, 2] > 0.0) & ~slot]
    holes = [lp for lp in boundary_loops(f) if len(lp) < 200]
    assert len(holes) == 1  # the slot is a hole of the mesh ...
    assert len(small_holes(v, f, vertex_normals(v, f))) == 0  # ... but not a lost areola
