"""surface_accuracy and the exact closest-point search it stands on."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from bctscan import constants
from bctscan.assess import (
    HARD_SCENE_TARGETS,
    LIGHT_SKIN_TARGETS,
    MeshQuery,
    closest_on_triangles,
    surface_accuracy,
    vertex_normals,
)
from bctscan.errors import InputError
from tests.fixtures_assess import SynthTruth, plane_mesh, torso_mesh


def plane_truth(n=41, size=200.0, z=1000.0, roi_half=None):
    v, f = plane_mesh(size, n, z)
    cen = v[f].mean(axis=1)
    roi = np.zeros(len(f), bool) if roi_half is None else (cen[:, 0] < 0)
    h = w = 50
    x = np.linspace(-size / 2 + 1, size / 2 - 1, w)
    X, Y = np.meshgrid(x, x)
    pts = np.stack([X, Y, np.full_like(X, z)], -1).astype(np.float32)
    eye = np.eye(3)
    return SynthTruth(v, f, roi, np.ones((h, w), bool), pts, eye, eye, np.zeros(3))


def test_plane_offset_one_mm_is_exactly_one():
    t = plane_truth(n=81)  # 2.5 mm grid: every coverage sample within 3 mm of a vertex
    v = t.vertices + [0, 0, -1.0]
    r = surface_accuracy(v, t)
    assert r.mean == pytest.approx(1.0, abs=1e-9)
    assert r.median == pytest.approx(1.0, abs=1e-9) and r.max == pytest.approx(1.0, abs=1e-9)
    assert r.rms == pytest.approx(1.0, abs=1e-9) and r.p95 == pytest.approx(1.0, abs=1e-9)
    assert r.n_gross == 0 and r.coverage == 1.0


def test_sphere_offset_along_normals_is_exactly_one():
    m = trimesh.creation.icosphere(subdivisions=4, radius=150.0)
    v = m.vertices + [0, 0, 1300.0]
    t = SynthTruth(
        v,
        m.faces,
        np.zeros(len(m.faces), bool),
        np.zeros((4, 4), bool),
        np.full((4, 4, 3), np.nan, np.float32),
        np.eye(3),
        np.eye(3),
        np.zeros(3),
    )
    outward = (v - [0, 0, 1300.0]) / 150.0
    r = surface_accuracy(v + outward, t, roi=False)
    assert r.mean == pytest.approx(1.0, abs=1e-9)
    assert r.max == pytest.approx(1.0, abs=1e-9)
    assert np.isnan(r.coverage) and np.isnan(r.max_roi)


def test_point_to_triangle_not_vertex_to_vertex():
    """Points above face centres 0.5 mm off: vertex-to-vertex would say ~3.5 mm."""
    t = plane_truth(n=21)  # 10 mm cells
    cen = t.vertices[t.faces].mean(axis=1) + [0, 0, 0.5]
    r = surface_accuracy(cen, t)
    assert r.mean == pytest.approx(0.5, abs=1e-9)


def test_gross_errors_roi_and_json():
    t = plane_truth(roi_half=True)
    v = t.vertices + [0, 0, -0.5]
    left = v[:, 0] < -1.0
    v[left, 2] -= 1.5  # 2.0 mm in the ROI half
    v[:3, 2] -= 10.0  # three gross outliers (they are on the left edge, ROI)
    r = surface_accuracy(v, t)
    assert r.n_gross == 3
    assert r.max_roi == pytest.approx(12.0, abs=1e-9)
    assert np.median(r.errors[r.in_roi]) == pytest.approx(2.0, abs=1e-9)
    assert r.mean_roi == pytest.approx(r.errors[r.in_roi].mean())
    d = json.loads(r.to_json())
    assert d["n_gross"] == 3 and d["n_vertices"] == len(v) and "errors" not in d
    text = r.format()
    assert "ROI" in text and "12.000" in text


def test_coverage_counts_visible_truth_within_radius():
    t = plane_truth()
    v, f = plane_mesh(200.0, 201, 1000.0)  # 1 mm grid
    keep = v[:, 0] < 0.0  # reconstruct only the left half (+ 3 mm reach)
    r = surface_accuracy(v[keep], t)
    xs = np.linspace(-99, 99, 50)[::4]
    expected = np.mean(xs < constants.COVERAGE_RADIUS_MM)
    assert r.coverage == pytest.approx(expected)
    assert r.n_coverage_samples == 13 * 13


def test_roi_coverage_uses_roi_faces(synth_truth):
    v, f, _ = torso_mesh(241, 200, front_only=True)
    full = surface_accuracy(v, synth_truth)
    assert full.coverage > 0.99 and full.coverage_roi > 0.99
    # drop the recon below the ROI (y > 200 mm): ROI coverage stays, total coverage falls
    part = surface_accuracy(v[v[:, 1] < 200.0], synth_truth)
    assert part.coverage_roi == pytest.approx(full.coverage_roi)
    assert part.coverage < full.coverage - 0.1


def test_targets(synth_truth):
    v, f, _ = torso_mesh(241, 200, front_only=True)
    vn = vertex_normals(v, f)
    good = surface_accuracy(v + 0.1 * vn, synth_truth)
    assert good.meets(LIGHT_SKIN_TARGETS) and good.meets(HARD_SCENE_TARGETS), good.failures(
        LIGHT_SKIN_TARGETS
    )
    bad = surface_accuracy(v + 0.3 * vn, synth_truth)
    assert not bad.meets(LIGHT_SKIN_TARGETS) and bad.meets(HARD_SCENE_TARGETS)
    assert any(x.startswith("mean error 0.3") for x in bad.failures(LIGHT_SKIN_TARGETS))


def test_subsample_is_deterministic_and_reported():
    t = plane_truth()
    v = t.vertices + [0, 0, -1.0]
    r = surface_accuracy(v, t, max_vertices=500)
    assert r.subsample_step == int(np.ceil(len(v) / 500)) and r.n_evaluated == len(
        v[:: r.subsample_step]
    )
    assert "every" in r.format()


def test_bad_input():
    t = plane_truth()
    with pytest.raises(InputError, match="NaN"):
        surface_accuracy(np.array([[0, 0, np.nan]]), t)
    with pytest.raises(InputError, match="no vertices"):
        surface_accuracy(np.zeros((0, 3)), t)
    with pytest.raises(InputError, match="lacks"):
        surface_accuracy(np.zeros((3, 3)), object())
    with pytest.raises(InputError, match="shape"):
        surface_accuracy(np.zeros((3, 2)), t)


# -- the closest-point kernel ----------------------------------------------------------------

coord = st.floats(-50, 50, allow_nan=False)
vec = st.tuples(coord, coord, coord)


@settings(max_examples=200, deadline=None)
@given(a=vec, b=vec, c=vec, p=vec)
def test_closest_on_triangle_matches_trimesh(a, b, c, p):
    tri = np.array([[a, b, c]], dtype=np.float64)
    q, bary = closest_on_triangles(np.array([p], float), tri[:, 0], tri[:, 1], tri[:, 2])
    area = np.linalg.norm(np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0]))
    d = np.linalg.norm(q[0] - p)
    if area > 1e-6:
        ref = trimesh.triangles.closest_point(tri, np.array([p], float))
        assert d == pytest.approx(np.linalg.norm(ref[0] - p), abs=1e-6)
    # q lies on the triangle and no corner is closer (on a sliver of under 1e-6 mm^2 the
    # region test divides by its near-zero area: 1e-6 mm is the resolution left there)
    tol = 1e-9 if area > 1e-6 else 1e-6
    assert np.all(bary >= -1e-9) and bary.sum() == pytest.approx(1.0)
    assert d <= min(np.linalg.norm(tri[0] - np.array(p), axis=1)) + tol


def test_mesh_query_is_exact_on_irregular_meshes():
    """Huge and tiny triangles together (the split-face path) and far-away points."""
    rng = np.random.default_rng(1)
    m = trimesh.creation.icosphere(subdivisions=3, radius=100.0)
    v = np.vstack([m.vertices, [[0, 0, 400.0], [600, 0, 400], [0, 600, 400]]])
    f = np.vstack([m.faces, [[len(m.vertices), len(m.vertices) + 1, len(m.vertices) + 2]]])
    mesh = trimesh.Trimesh(v, f, process=False)
    p = rng.uniform(-300, 700, size=(3000, 3))
    q = MeshQuery(v, f)
    res = q.closest(p, exact=True)
    _, d_ref, _ = trimesh.proximity.closest_point(mesh, p)
    np.testing.assert_allclose(res.distance, d_ref, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(res.points - p, axis=1), res.distance, atol=1e-9)
    # the fast default never under-estimates, and points near the surface are exact
    fast = q.closest(p)
    assert np.all(fast.distance >= res.distance - 1e-9)
    near = rng.normal(size=(3000, 3))
    near = 100.0 * near / np.linalg.norm(near, axis=1)[:, None] + rng.normal(
        scale=0.5, size=(3000, 3)
    )
    np.testing.assert_allclose(
        q.closest(near).distance, q.closest(near, exact=True).distance, atol=1e-6
    )
