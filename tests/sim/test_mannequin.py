"""The parametric torso: clean mesh, controls that do what they say, realistic dimensions."""

from __future__ import annotations

import numpy as np
import pytest

from bctscan.sim import BreastParams, DefectParams, MannequinParams, make_mannequin, named_scene


def test_default_mesh_is_clean_and_fine():
    m = make_mannequin(named_scene("default").mannequin)
    tm = m.trimesh()
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert 300_000 <= len(m.faces) <= 600_000
    # facets: median edge ~ 1-2 mm; no degenerate faces
    assert np.median(tm.edges_unique_length) < 2.5
    assert (tm.area_faces > 1e-6).all()
    assert m.face_roi.sum() > 0.2 * len(m.faces)


def test_controls():
    small = MannequinParams(n_around=256, n_rows=160)
    base = make_mannequin(small)
    big = make_mannequin(small.model_copy(update={"left": BreastParams(projection_mm=80.0)}))
    assert big.landmarks["nipple_left"][2] > base.landmarks["nipple_left"][2] + 15
    assert abs(big.landmarks["nipple_right"][2] - base.landmarks["nipple_right"][2]) < 1e-9
    sag = make_mannequin(small.model_copy(update={"right": BreastParams(ptosis_mm=50.0)}))
    assert sag.landmarks["nipple_right"][1] < base.landmarks["nipple_right"][1] - 25
    dent = make_mannequin(
        small.model_copy(update={"defect": DefectParams(side="right", depth_mm=10.0)})
    )
    d = np.linalg.norm(dent.vertices - base.vertices, axis=1)
    assert 9.0 < d.max() < 10.5
    assert (dent.vertices[d > 1, 0] < 0).all()  # right breast is at -x
    assert make_mannequin(small).trimesh().is_watertight


def test_ptosis_makes_an_overhanging_fold():
    m = make_mannequin(named_scene("ptotic").mannequin)
    tm = m.trimesh()
    # some front faces look downward (the underside of the breast hangs over the fold)
    front = tm.triangles_center[:, 2] > 60
    assert (tm.face_normals[front, 1] < -0.7).sum() > 500
    assert tm.is_watertight


def _slice_width(v, y, tol=6.0):
    s = v[np.abs(v[:, 1] - y) < tol]
    return s[:, 0].max() - s[:, 0].min(), s[:, 2].max() - s[:, 2].min()


def test_dimensions_match_makehuman_torsos(shared_data):
    import trimesh

    paths = sorted((shared_data / "mannequin").glob("*.ply"))
    if not paths:
        pytest.skip("no MakeHuman torsos in ../shared/data/mannequin")
    ours = make_mannequin(named_scene("default").mannequin)
    v = ours.vertices
    ours_bust = _slice_width(v, ours.landmarks["nipple_left"][1])
    ours_waist = min(_slice_width(v, y)[0] for y in np.arange(150, 260, 10))
    for p in paths:
        mh = trimesh.load(p, process=False)
        w = mh.vertices
        top = w[:, 1].max()
        # MakeHuman torso: y up, z forward; bust = widest front projection in the chest band
        ys = np.arange(w[:, 1].min() + 0.3 * np.ptp(w[:, 1]), top - 0.2 * np.ptp(w[:, 1]), 5.0)
        zf = [w[np.abs(w[:, 1] - y) < 4, 2].max() for y in ys]
        yb = ys[int(np.argmax(zf))]
        mh_bust = _slice_width(w, yb)
        mh_waist = min(_slice_width(w, y)[0] for y in ys[ys < yb - 40])
        assert 0.8 < ours_bust[0] / mh_bust[0] < 1.25, (p.name, ours_bust, mh_bust)
        assert 0.8 < ours_bust[1] / mh_bust[1] < 1.3, (p.name, ours_bust, mh_bust)
        assert 0.8 < ours_waist / mh_waist < 1.25, (p.name, ours_waist, mh_waist)


def test_faceting_is_far_below_a_twentieth_of_a_millimetre():
    """Chordal error of the mesh: the true surface at each quad's parametric centre vs the mesh."""
    m = make_mannequin(named_scene("default").mannequin)
    rows, cols = m.grid_shape
    surf = m.surface
    from bctscan.sim._mannequin import _density_grid

    p = m.params
    yb = p.nipple_height_mm
    lower = max(p.left.lower_mm, p.right.lower_mm) + max(p.left.ptosis_mm, p.right.ptosis_mm)
    ys = _density_grid(p.n_rows, 0.0, surf.top, [(yb - lower - 45.0, yb + 60.0, 2.6)])
    phis = _density_grid(p.n_around + 1, -np.pi, np.pi, [(-1.25, 1.25, 2.4)])[:-1]
    V = m.vertices[: rows * cols].reshape(rows, cols, 3)
    assert np.allclose(V[:, :, 1][:, 0] + 0.0, surf.points(phis[:1].repeat(rows), ys)[:, 1])
    # quad centres in (phi, y); the mesh passes through the midpoint of each quad's diagonal
    pm = 0.5 * (phis[:-1] + phis[1:])
    ym = 0.5 * (ys[:-1] + ys[1:])
    PM, YM = np.meshgrid(pm, ym)
    true_mid = surf.points(PM.ravel(), YM.ravel()).reshape(rows - 1, cols - 1, 3)
    diag_mid = 0.5 * (V[:-1, 1:] + V[1:, :-1])
    # distance along the quad's normal (the parametric centre is not exactly the geometric
    # one, so only the normal component is faceting)
    n = np.cross(V[1:, 1:] - V[:-1, :-1], V[:-1, 1:] - V[1:, :-1])
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    err = np.abs(np.einsum("ijk,ijk->ij", true_mid - diag_mid, n))
    roi_quads = m.face_roi[: (rows - 1) * cols].reshape(rows - 1, cols)[:, :-1]
    assert np.percentile(err[roi_quads], 99) < 0.05, np.percentile(err[roi_quads], 99)
    assert np.median(err) < 0.02
