"""Stripe-centre correspondences (``_centres``), the mesh split at them, and the hysteresis
stripe area whose runs inherit their labels (``inherit_slots``)."""

from __future__ import annotations

import numpy as np

from bctscan.recon import ReconstructionParams, reconstruct
from bctscan.recon._centres import lagrange_weights, stripe_centres
from bctscan.recon._gabor import stripe_mask
from bctscan.recon._labels import NO_SLOT, inherit_slots, label_runs
from bctscan.recon._landmark import find_landmark
from bctscan.recon._mesh import grid_mesh
from bctscan.recon._runs import find_runs
from tests.recon.recon_synth import surface_distance
from tests.recon.test_stages import stripe_image


def test_lagrange_weights_reproduce_a_cubic_exactly():
    rng = np.random.default_rng(0)
    nodes = np.sort(rng.uniform(-5, 5, (50, 4)), axis=1) + np.arange(4) * 0.5
    at = rng.uniform(nodes[:, 1], nodes[:, 2])
    f = lambda u: 0.3 * u**3 - u**2 + 2 * u - 7  # noqa: E731
    w = lagrange_weights(nodes, np.ones_like(nodes, bool), at)
    assert np.allclose((w * f(nodes)).sum(1), f(at), atol=1e-9)
    # two valid nodes: linear interpolation
    valid = np.zeros_like(nodes, bool)
    valid[:, 1:3] = True
    w = lagrange_weights(nodes, valid, at)
    t = (at - nodes[:, 1]) / (nodes[:, 2] - nodes[:, 1])
    assert np.allclose(w[:, 1], 1 - t) and np.allclose(w[:, 2], t) and not w[:, [0, 3]].any()


def _rows(ids, x_of_u, d_of_u, n_rows=3):
    row = np.repeat(np.arange(n_rows), len(ids))
    eid = np.tile(np.asarray(ids), n_rows)
    u = eid.astype(float)
    return row, eid, x_of_u(u), d_of_u(u), np.tile(np.arange(len(ids)), n_rows)


def test_centres_follow_a_projective_row_within_0_01_px():
    # a plane seen in perspective: x and disparity are smooth (projective) in the slide coordinate
    x_of_u = lambda u: 1500 + 9.0 * u / (1 + 0.01 * u)  # noqa: E731
    d_of_u = lambda u: 400 + 0.8 * u / (1 + 0.01 * u)  # noqa: E731
    ids = [-6, -5, -4, -3, -2, -1, 2, 3, 4, 5, 6, 7]
    c = stripe_centres(*_rows(ids, x_of_u, d_of_u))
    assert len(c) == 3 * 12  # 10 regular pairs + 2 landmark quarter points, on 3 rows
    assert np.abs(c.x_left - x_of_u(c.u)).max() < 0.01
    assert np.abs(c.disparity - d_of_u(c.u)).max() < 0.01
    lm = np.isin(c.u, (-0.25, 1.25))
    assert set(c.column[lm].tolist()) == {-1, 0}
    assert set(c.u[~lm].tolist()) == {-5.5, -4.5, -3.5, -2.5, -1.5, 2.5, 3.5, 4.5, 5.5, 6.5}
    # the centre's column is its left edge's mesh column
    assert np.all(c.column[c.u == 2.5] == 1) and np.all(c.column[c.u == -1.5] == -2)


def test_no_centre_across_a_depth_jump_or_a_missing_edge():
    x_of_u = lambda u: 1000 + 9.0 * u  # noqa: E731
    d_of_u = lambda u: 400 + 0.5 * u + np.where(u >= 8, 15.0, 0.0)  # noqa: E731  # jump between 7 and 8
    ids = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 14, 15]  # 12 missing
    c = stripe_centres(*_rows(ids, x_of_u, d_of_u, n_rows=1))
    assert 7.5 not in c.u and 11.5 not in c.u and 12.5 not in c.u
    assert {2.5, 3.5, 4.5, 5.5, 9.5, 13.5, 14.5} <= set(c.u.tolist())
    assert np.abs(c.disparity - d_of_u(c.u)).max() < 1e-6


def test_mesh_splits_triangles_at_centres():
    # a flat 10 x 10 grid of edges 3 mm apart, with a centre on every horizontal grid edge
    cc, rr = np.meshgrid(np.arange(10), np.arange(10), indexing="ij")
    col, row = cc.ravel(), rr.ravel()
    pts = np.stack([3.0 * col, 1.0 * row, np.full(col.size, 1000.0)], 1)
    c_col, c_row = np.meshgrid(np.arange(9), np.arange(10), indexing="ij")
    c_col, c_row = c_col.ravel(), c_row.ravel()
    c_pts = np.stack([3.0 * c_col + 1.5, 1.0 * c_row, np.full(c_col.size, 1000.0)], 1)
    v0, f0 = grid_mesh(pts, col, row, np.zeros(col.size, np.int64), min_component=0)
    v1, f1 = grid_mesh(
        pts, col, row, np.zeros(col.size, np.int64), min_component=0, centres=(c_pts, c_col, c_row)
    )
    assert f1.shape[0] == 2 * f0.shape[0]
    assert v1.shape[0] == v0.shape[0] + c_col.size
    # same surface, same orientation: the normals agree
    n0 = np.cross(v0[f0[:, 1]] - v0[f0[:, 0]], v0[f0[:, 2]] - v0[f0[:, 0]])
    n1 = np.cross(v1[f1[:, 1]] - v1[f1[:, 0]], v1[f1[:, 2]] - v1[f1[:, 0]])
    assert np.all(np.sign(n1[:, 2]) == np.sign(n0[0, 2]))
    assert np.isclose(np.abs(n1).sum(0)[2] / 2, np.abs(n0).sum(0)[2] / 2)  # total area unchanged
    # a centre far from its side's midpoint is not used
    bad = c_pts.copy()
    bad[0, 2] += 5.0
    v2, _ = grid_mesh(
        pts, col, row, np.zeros(col.size, np.int64), min_component=0, centres=(bad, c_col, c_row)
    )
    assert v2.shape[0] == v1.shape[0] - 1


def _runs(img, valid):
    white, _ = stripe_mask(img, valid.astype(np.float32), threshold=0.5, smooth_px=1.2)
    return find_runs(white, valid, 20.0)


def test_grown_stripe_area_inherits_the_strict_labels():
    img = stripe_image(shape=(400, 900), period=20.0, landmark_at=22)
    full = np.ones(img.shape, bool)
    strict = np.zeros(img.shape, bool)
    strict[120:280, 100:800] = True
    grown = np.zeros(img.shape, bool)
    grown[60:340, 100:800] = True
    ref = _runs(img, full)
    ref_slots = label_runs(ref, find_landmark(ref).anchors)
    rs = _runs(img, strict)
    s_slots = label_runs(rs, find_landmark(rs).anchors)
    rg = _runs(img, grown)
    g_slots = inherit_slots(rs, s_slots, rg)
    lab = g_slots != NO_SLOT
    # the stripes are extended along themselves to the grown rows
    assert rg.row[lab].min() <= 62 and rg.row[lab].max() >= 337
    # and carry the labels a full count gives
    key = lambda r: r.row.astype(np.int64) * 10000 + r.start  # noqa: E731
    k_ref = dict(zip(key(ref).tolist(), ref_slots.tolist()))
    got = [(k_ref.get(k), s) for k, s in zip(key(rg)[lab].tolist(), g_slots[lab].tolist())]
    assert all(a == b for a, b in got if a is not None)
    assert sum(a is not None for a, _ in got) > 0.9 * lab.sum()


def test_a_piece_merging_two_stripes_passes_on_no_label():
    img = stripe_image(shape=(200, 600), period=20.0, landmark_at=14)
    rs = _runs(img, np.ones(img.shape, bool))
    s = label_runs(rs, find_landmark(rs).anchors)
    # strict labels that disagree within one stripe: its piece must not pass either on
    s2 = s.copy()
    one = (s == 3) & (rs.row < 100)
    s2[one] = 4
    keep = (rs.row < 50) | (rs.row >= 150)
    s2[~keep] = NO_SLOT
    g = inherit_slots(rs, s2, rs)
    mid = (rs.row >= 50) & (rs.row < 150)
    assert not np.any(g[mid & (s == 3)] != NO_SLOT)
    assert np.all(g[mid & (s == 5)] == 5)


def test_torso_centres_are_on_the_surface_and_coverage_not_worse(synth_torso):
    from scipy.spatial import cKDTree

    base = reconstruct(
        synth_torso.left,
        synth_torso.right,
        synth_torso.calib,
        params=ReconstructionParams(stripe_centres=False, modulation_grow_periods=0.0),
    )
    new = reconstruct(synth_torso.left, synth_torso.right, synth_torso.calib)
    assert new.qa["stripe_centres"] > 0.8 * base.vertices.shape[0]
    d_new = surface_distance(synth_torso.rig, synth_torso.surfaces, new.vertices)
    d_base = surface_distance(synth_torso.rig, synth_torso.surfaces, base.vertices)
    # the vertices that are centres: not within 1e-6 mm of an edge vertex of the same run
    dist, _ = cKDTree(base.vertices).query(new.vertices, k=1)
    centre = dist > 0.2
    assert centre.sum() > 0.5 * base.vertices.shape[0]
    assert np.median(d_new[centre]) < 1.5 * np.median(d_base) + 0.01
    assert np.percentile(d_new[centre], 95) < 0.35
    assert (d_new > 5).sum() == 0
    pts = synth_torso.truth["points"][::4, ::4].reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    cov = [
        np.isfinite(cKDTree(r.vertices).query(pts, distance_upper_bound=3.0)[0]).mean()
        for r in (base, new)
    ]
    assert cov[1] >= cov[0] - 0.002
