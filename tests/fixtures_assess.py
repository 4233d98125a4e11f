"""Synthetic shapes with known geometry for the assess and report tests (owned by assess).

Frames as in the library: mm, left-camera frame, x right, y down, z forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest


@dataclass
class SynthTruth:
    """Duck-typed stand-in for :class:`bctscan.sim.GroundTruth`."""

    vertices: np.ndarray
    faces: np.ndarray
    face_roi: np.ndarray
    visible: np.ndarray
    points: np.ndarray
    side_K: np.ndarray
    side_R: np.ndarray
    side_T: np.ndarray


def grid_faces(nr: int, nc: int, *, wrap_cols: bool = False) -> np.ndarray:
    """Two triangles per grid cell of an nr x nc vertex grid (row-major)."""
    r, c = np.meshgrid(np.arange(nr - 1), np.arange(nc if wrap_cols else nc - 1), indexing="ij")
    r, c = r.ravel(), c.ravel()
    c1 = (c + 1) % nc
    a, b, d, e = r * nc + c, r * nc + c1, (r + 1) * nc + c, (r + 1) * nc + c1
    return np.concatenate([np.stack([a, d, b], 1), np.stack([b, d, e], 1)]).astype(np.int32)


def plane_mesh(size: float = 200.0, n: int = 41, z: float = 1000.0):
    """Square plane z = const facing the camera (normals towards -z)."""
    x = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(x, x)
    v = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
    return v, grid_faces(n, n)


def torso_surface(
    y: np.ndarray,
    th: np.ndarray,
    *,
    z0: float = 1450.0,
    a: float = 160.0,
    b: float = 110.0,
    breast_mm=(38.0, 38.0),
) -> np.ndarray:
    """A torso-like surface: elliptic cylinder about a vertical axis plus two breasts.

    ``th`` = 0 is the front (towards the cameras, -z). Breasts at th = -/+0.5 (image left/
    right), y = +60 mm (below the centre), amplitudes ``breast_mm``.
    """
    r_extra = np.zeros(np.broadcast(y, th).shape)
    for amp, t0 in zip(breast_mm, (-0.5, 0.5)):
        r_extra = r_extra + amp * np.exp(
            -(((th - t0) * 150.0) ** 2 + (y - 60.0) ** 2) / (2 * 45.0**2)
        )
    x = (a + r_extra) * np.sin(th)
    z = z0 - (b + r_extra) * np.cos(th)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1).astype(np.float64)


def torso_mesh(nr: int = 121, nc: int = 180, *, front_only: bool = False, breast_mm=(38.0, 38.0)):
    """(vertices, faces, face_roi) of the synthetic torso, 600 mm tall."""
    y = np.linspace(-300.0, 300.0, nr)
    if front_only:
        th = np.linspace(-1.3, 1.3, nc)
    else:
        th = np.linspace(-np.pi, np.pi, nc, endpoint=False)
    Y, TH = np.meshgrid(y, th, indexing="ij")
    v = torso_surface(Y, TH, breast_mm=breast_mm).reshape(-1, 3)
    f = grid_faces(nr, nc, wrap_cols=not front_only)
    cen = v[f].mean(axis=1)
    th_c = np.arctan2(cen[:, 0], -(cen[:, 2] - 1450.0))
    roi = (cen[:, 1] > -100.0) & (cen[:, 1] < 160.0) & (np.abs(th_c) < 1.1)
    return v, f, roi


def side_camera(width: int = 1600, height: int = 1200, f: float = 1800.0, distance: float = 1500.0):
    """Side camera on the torso's right (+x), upright, looking at the torso axis."""
    C = np.array([distance, 0.0, 1450.0])
    fwd = np.array([-1.0, 0.0, 0.0])
    down = np.array([0.0, 1.0, 0.0])
    x = np.cross(down, fwd)
    R = np.stack([x, down, fwd])
    T = -R @ C
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
    return K, R, T, (width, height)


def make_truth(nr: int = 121, nc: int = 180, image=(160, 120)) -> SynthTruth:
    """The torso as ground truth: its front sampled on an image-like grid as coverage points."""
    v, f, roi = torso_mesh(nr, nc)
    w, h = image
    yy = np.linspace(-290.0, 290.0, h)
    tt = np.linspace(-1.2, 1.2, w)
    Y, TH = np.meshgrid(yy, tt, indexing="ij")
    # exact points on the mesh: project the analytic surface onto the mesh's triangles
    from bctscan.assess import closest_points

    pts = closest_points(torso_surface(Y, TH).reshape(-1, 3), v, f).points.reshape(h, w, 3)
    K, R, T, _ = side_camera()
    return SynthTruth(v, f, roi, np.ones((h, w), bool), pts.astype(np.float32), K, R, T)


@pytest.fixture(scope="session")
def synth_truth() -> SynthTruth:
    return make_truth()


def render_silhouette(
    vertices,
    faces,
    K,
    R,
    T,
    size,
    *,
    supersample: int = 4,
    fg: float = 200.0,
    bg: float = 40.0,
    noise: float = 0.0,
    seed: int = 0,
) -> np.ndarray:
    """Anti-aliased side photograph: bright torso on a dark background, uint8 (H, W)."""
    import cv2

    w, h = size
    s = supersample
    xs = vertices @ R.T + T
    uv = (xs @ K.T)[:, :2] / (xs @ K.T)[:, 2:3]
    # pixel centres at integers: supersampled pixel centre (i + 0.5) / s - 0.5
    big = np.zeros((h * s, w * s), np.uint8)
    pts = np.round(((uv + 0.5) * s - 0.5) * 16).astype(np.int32)
    for tri in pts[faces]:  # one call per triangle: a polygon list is filled even-odd
        cv2.fillConvexPoly(big, tri, 255, lineType=cv2.LINE_8, shift=4)
    m = big.reshape(h, s, w, s).mean(axis=(1, 3)) / 255.0
    img = bg + (fg - bg) * m
    if noise:
        img = img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
