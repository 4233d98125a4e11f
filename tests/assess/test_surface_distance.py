"""Distances along the skin (tape measure) against exact arc lengths (mm)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bctscan.assess._measures import surface_distance


def _on_sphere(r, theta, phi):
    return r * np.array([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)])


@pytest.mark.parametrize("angle_deg", [20.0, 60.0, 100.0])
def test_great_circle_arc_on_a_sphere(angle_deg):
    r = 100.0
    m = trimesh.creation.icosphere(subdivisions=6, radius=r)
    a = _on_sphere(r, np.radians(90.0 - angle_deg / 2), 0.0)
    b = _on_sphere(r, np.radians(90.0 + angle_deg / 2), 0.0)
    got = surface_distance(m.vertices, m.faces, a, b, anterior=[0.0, 0.0, 1.0])
    want = r * np.radians(angle_deg)  # the arc, not the chord 2 r sin(angle / 2)
    assert got == pytest.approx(want, rel=0.003)
    chord = np.linalg.norm(b - a)
    assert got - chord > 0.8 * (want - chord)  # most of the gap between chord and arc


def _sheet(xs, ys, z=0.0):
    """A flat grid in the plane at height ``z``: (vertices, faces)."""
    X, Y = np.meshgrid(xs, ys)
    v = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    idx = np.arange(X.size).reshape(X.shape)
    a_, b_, c_, d_ = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    return v, np.concatenate([np.stack([a_, b_, c_], 1), np.stack([b_, d_, c_], 1)])


def test_a_hole_under_the_tape_is_spanned_straight():
    # a flat sheet with a 20 mm square hole: the tape crosses it straight (distance unchanged)
    xs = np.arange(-50.0, 50.5, 2.0)
    v, f = _sheet(xs, xs)
    centre = v[f].mean(axis=1)
    f = f[~((np.abs(centre[:, 0]) < 10) & (np.abs(centre[:, 1]) < 10))]
    got = surface_distance(v, f, [-40.0, 0.5, 0.0], [40.0, 0.5, 0.0], anterior=[0.0, 0.0, 1.0])
    assert got == pytest.approx(80.0, abs=1e-6)


def test_end_points_coincide():
    m = trimesh.creation.icosphere(subdivisions=3, radius=50.0)
    p = m.vertices[0]
    assert surface_distance(m.vertices, m.faces, p, p, anterior=[0, 0, 1]) == 0.0


def test_skin_elsewhere_in_the_tape_s_plane_is_not_laid_over():
    # The skin from a to b is flat; another patch of skin stands 30 mm in front of it, in the
    # tape's plane and between a and b along, but not joined to it (on a torso: the upper
    # chest, cut by the plane of a steep nipple-to-fold line). The tape stays on its skin.
    v1, f1 = _sheet(np.arange(-10.0, 10.5, 2.0), np.arange(-10.0, 110.5, 2.0))
    v2, f2 = _sheet(np.arange(-10.0, 10.5, 2.0), np.arange(40.0, 60.5, 2.0), z=30.0)
    v, f = np.vstack([v1, v2]), np.vstack([f1, f2 + len(v1)])
    got = surface_distance(v, f, [0.5, 0.0, 0.0], [0.5, 100.0, 0.0], anterior=[0.0, 0.0, 1.0])
    assert got == pytest.approx(100.0, abs=1e-6)
