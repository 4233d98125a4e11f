"""Mesh distances, ICP, volume and asymmetry on shapes with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bctscan.assess import (
    Plane,
    align_icp,
    asymmetry,
    mesh_distance,
    surface_change,
    volume,
)
from bctscan.errors import InputError
from tests.fixtures_assess import plane_mesh, torso_mesh


def _rot(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    th = np.deg2rad(deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def test_signed_distance_plane():
    v, f = plane_mesh(200.0, 21, 1000.0)  # normals towards the cameras (-z)
    pts = np.array([[0, 0, 999.0], [10, 5, 1002.5], [300.0, 0, 1000.0]])
    d = mesh_distance(pts, None, v, f)
    np.testing.assert_allclose(d.signed, [1.0, -2.5, 200.0], atol=1e-9)
    np.testing.assert_allclose(d.unsigned, [1.0, 2.5, 200.0], atol=1e-9)
    assert d.max == pytest.approx(200.0)


def test_area_weighted_mean():
    v, f = plane_mesh(100.0, 11, 1000.0)
    d = mesh_distance(v + [0, 0, -1.0], f, v, f)
    assert d.mean == pytest.approx(1.0) and d.mean_signed == pytest.approx(1.0)
    assert set(d.as_dict()) >= {"mean", "rms", "p95", "max"}


def test_icp_recovers_a_known_motion():
    v, f, _ = torso_mesh(121, 120, front_only=True)
    R = _rot([0.3, 1.0, 0.2], 1.5)
    t = np.array([1.0, -0.5, 0.7]) * 3
    c = v.mean(axis=0)
    moved = (v - c) @ R.T + c + t  # the patient moved
    res = align_icp(moved, v, f)
    back = res.apply(moved)
    assert np.abs(back - v).max() < 0.1
    assert res.converged and res.rms < 0.05


def test_icp_point_to_point_without_faces():
    v, f, _ = torso_mesh(121, 120, front_only=True)
    moved = v + [0.8, 0.0, -0.6]
    res = align_icp(moved, v, None, trim=1.0, max_iter=100)
    assert np.abs(res.apply(moved) - v).max() < 0.1


def test_icp_needs_overlap():
    v, f = plane_mesh(100.0, 11, 1000.0)
    with pytest.raises(InputError, match="overlapping"):
        align_icp(v + [0, 0, 500.0], v, f, reject_mm=5.0)


@pytest.mark.parametrize("d_plane", [0.0, 40.0, -30.0])
def test_sphere_cap_volume_closed_mesh(d_plane):
    r = 100.0
    m = trimesh.creation.icosphere(subdivisions=5, radius=r)
    h = r - d_plane
    exact = np.pi * h * h * (3 * r - h) / 3
    res = volume(m.vertices, m.faces, plane=Plane.make([0, 0, d_plane], [0, 0, 1]))
    assert res.mm3 == pytest.approx(exact, rel=0.01)
    assert res.ml == pytest.approx(res.mm3 / 1000)


def test_breast_like_open_cap_with_fitted_chest_plane():
    """An open spherical cap (a breast) on its own: the plane is fitted through its rim."""
    r, d = 100.0, 40.0
    m = trimesh.creation.icosphere(subdivisions=6, radius=r)
    keep = m.triangles_center[:, 2] > d
    exact = np.pi * (r - d) ** 2 * (3 * r - (r - d)) / 3
    # tilt and move it into the camera frame
    R = _rot([1, 0.4, 0], 30)
    v = m.vertices @ R.T + [0, 0, 1300.0]
    res = volume(v, m.faces, face_mask=keep)
    assert res.mm3 == pytest.approx(exact, rel=0.01)
    assert np.dot(res.plane.normal, R @ [0, 0, 1]) > 0.999


def test_volume_bad_input():
    v, f = plane_mesh(100.0, 11, 1000.0)
    with pytest.raises(InputError, match="selects no faces"):
        volume(v, f, face_mask=np.zeros(len(f), bool))
    m = trimesh.creation.icosphere(subdivisions=2)
    with pytest.raises(InputError, match="closed"):
        volume(m.vertices, m.faces)


def test_asymmetry_index():
    v, f, _ = torso_mesh(121, 120, front_only=True)
    sym = asymmetry(v, f)
    assert sym.index_mm < 0.05
    v2, f2, _ = torso_mesh(121, 120, front_only=True, breast_mm=(38.0, 30.0))
    asym = asymmetry(v2, f2)
    assert asym.index_mm > 0.5
    assert set(asym.as_dict()) >= {"index_mm", "plane_normal"}


def test_surface_change_after_patient_moved():
    prev, f, _ = torso_mesh(121, 120, front_only=True)
    cur, _, _ = torso_mesh(121, 120, front_only=True, breast_mm=(38.0, 33.0))  # one breast shrank
    cur_moved = cur + [2.0, 1.0, -1.5]
    change, icp = surface_change(cur_moved, f, prev, f)
    assert icp is not None
    right = (cur[:, 0] > 60) & (np.abs(cur[:, 1] - 60) < 30)
    left = (cur[:, 0] < -60) & (np.abs(cur[:, 1] - 60) < 30)
    assert np.median(change.signed[right]) < -1.5  # the shrunken breast is behind the old surface
    assert np.abs(np.median(change.signed[left])) < 0.5
