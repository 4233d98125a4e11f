"""Projection geometry of the virtual rig: cameras, undistortion, stripe edges on a plane."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bctscan._cvcompat import undistort_points
from bctscan.rig._profile import CameraSpec, RigProfile
from bctscan.sim import World, build_rig, named_scene, undistort_normalized, white_intervals
from bctscan.sim._camera import distort_normalized

D_DSLR = np.array(CameraSpec().distortion)


def _cams(distortion):
    spec = CameraSpec(distortion=tuple(distortion))
    return build_rig(RigProfile(left=spec, right=spec))


@pytest.mark.parametrize("distortion", [D_DSLR, np.zeros(5)], ids=["distorted", "pinhole"])
def test_projection_matches_opencv(distortion):
    """Known 3-D points land on the pixels OpenCV predicts (< 0.01 px), both cameras."""
    rig = _cams(distortion)
    rng = np.random.default_rng(1)
    X = rng.uniform([-450, -300, 1000], [450, 300, 1600], size=(500, 3))
    for cam in (rig.left, rig.right):
        col, row, z = cam.project(X)
        rvec, _ = cv2.Rodrigues(cam.R)
        ref, _ = cv2.projectPoints(X, rvec, cam.t, cam.K, cam.D)
        ref = ref.reshape(-1, 2)
        inside = (
            (ref[:, 0] > 0) & (ref[:, 0] < cam.width) & (ref[:, 1] > 0) & (ref[:, 1] < cam.height)
        )
        assert inside.sum() > 200
        err = np.hypot(col - ref[:, 0], row - ref[:, 1])[inside]
        assert err.max() < 0.01, err.max()


@pytest.mark.parametrize("distortion", [D_DSLR, np.zeros(5)], ids=["distorted", "pinhole"])
def test_pixel_rays_round_trip(distortion):
    """Pixel -> ray (exact undistortion) -> point at any depth -> pixel: < 0.01 px, corners too."""
    rig = _cams(distortion)
    cam = rig.left
    cols = np.array([0, cam.width - 1, 0, cam.width - 1, cam.width / 2, 123.25, 2999.5])
    rows = np.array([0, 0, cam.height - 1, cam.height - 1, cam.height / 2, 1777.75, 3.5])
    d = cam.pixel_rays(cols, rows)
    for depth in (500.0, 1300.0, 4000.0):
        X = cam.C + d * depth
        c2, r2, _ = cam.project(X)
        assert np.abs(c2 - cols).max() < 0.01 and np.abs(r2 - rows).max() < 0.01
    # and against OpenCV's own iterative undistortion
    pts = np.stack([cols, rows], axis=1)[:, None, :].astype(np.float64)
    ref = undistort_points(
        pts, cam.K, cam.D, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ).reshape(-1, 2)
    dc = d @ cam.R.T
    assert np.abs(dc[:, :2] / dc[:, 2:] - ref).max() * cam.K[0, 0] < 0.01


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.55, 0.55), st.floats(-0.4, 0.4))
def test_undistortion_inverts_distortion(x, y):
    xd, yd = distort_normalized(np.array([x]), np.array([y]), D_DSLR)
    xu, yu = undistort_normalized(xd, yd, D_DSLR)
    assert abs(xu[0] - x) < 1e-10 and abs(yu[0] - y) < 1e-10


def test_truth_points_project_to_their_pixels(sim_small):
    """The truth's per-pixel points re-project through K1/D1 onto their own pixel centres."""
    from bctscan.sim import load_truth

    t = load_truth(sim_small)
    rows, cols = np.nonzero(np.isfinite(t.points[..., 0]))
    sel = np.random.default_rng(0).choice(len(rows), 4000, replace=False)
    X = t.points[rows[sel], cols[sel]].astype(np.float64)
    img, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), t.K1, t.D1)
    img = img.reshape(-1, 2)
    # float32 storage of ~1300 mm coordinates limits this to ~1e-4 mm ~ 4e-4 px
    assert np.abs(img[:, 0] - cols[sel]).max() < 0.01
    assert np.abs(img[:, 1] - rows[sel]).max() < 0.01


def _predicted_edges(world, cam, depth, row, edges):
    """Columns on image ``row`` where the plane at ``depth`` (left frame) shows slide ``edges``.

    Uses OpenCV's undistortion, not the renderer's, to trace the row's pixels.
    """
    cols = np.arange(cam.width, dtype=np.float64)
    pts = np.stack([cols, np.full_like(cols, row)], axis=1)[:, None, :]
    n = undistort_points(
        pts, cam.K, cam.D, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    ).reshape(-1, 2)
    Xl = np.column_stack([n * depth, np.full(len(n), depth)])
    Xw = Xl @ cam.R + cam.C
    s, _, _ = world.rig.projector.project(Xw)
    out = []
    for e in edges:
        k = np.flatnonzero((s[:-1] - e) * (s[1:] - e) <= 0)
        if len(k) == 1:
            j = k[0]
            out.append(j + (e - s[j]) / (s[j + 1] - s[j]))
        else:
            out.append(np.nan)
    return np.array(out)


def test_plane_stripe_edges_where_geometry_predicts():
    """A fronto-parallel plane: rendered stripe edges are where geometry puts them (< 0.2 px)."""
    cfg = named_scene("plane")
    world = World(cfg, seed=3, scale=1.0)
    cam = world.rig.left
    img = cv2.imdecode(
        np.frombuffer(world.encode(world.render("left")), np.uint8), cv2.IMREAD_COLOR
    )
    lin = (img[..., 1].astype(np.float64) / 255.0) ** cfg.sensor.gamma  # undo the tone curve
    iv = white_intervals(world.profile.pattern)
    edges = np.concatenate([iv[:, 0], iv[:, 1]])
    errs = []
    for row in range(300, cam.height - 300, 97):
        pred = _predicted_edges(world, cam, cfg.plane.depth_mm, row, edges)
        sig = lin[row]
        for u in pred[np.isfinite(pred)]:
            if not (30 < u < cam.width - 30):
                continue
            lo, hi = int(u - 6), int(u + 7)
            win = sig[int(u - 12) : int(u + 13)]
            mid = 0.5 * (win.max() + win.min())
            seg = sig[lo:hi] - mid
            k = np.flatnonzero(np.sign(seg[:-1]) != np.sign(seg[1:]))
            if len(k) == 0:
                continue
            j = k[np.argmin(np.abs(lo + k - u))]
            meas = lo + j + seg[j] / (seg[j] - seg[j + 1])
            errs.append(meas - u)
    errs = np.array(errs)
    assert len(errs) > 1000
    assert np.abs(np.median(errs)) < 0.05, np.median(errs)
    assert np.percentile(np.abs(errs), 99) < 0.2, np.percentile(np.abs(errs), 99)
