"""Chessboard calibration views, rendered analytically for both cameras.

Each pixel's ray (exact undistortion) meets the board plane; the board pattern is evaluated
in board coordinates, box-filtered over the pixel's footprint in closed form (the checker is
a product of two square waves, each of which integrates to a triangle wave), then lit by the
room, blurred, noised and JPEG-compressed like the scene images.

Board coordinates follow OpenCV's object points: inner corner ``(i, j)`` at
``(i * square, j * square, 0)``, ``i < cols``, ``j < rows``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from bctscan.sim._camera import PinholeCamera
from bctscan.sim._config import CalibViewParams


@dataclass(frozen=True)
class BoardPose:
    """Board-to-world pose: ``X_world = R @ X_board + O``."""

    R: np.ndarray
    O: np.ndarray  # noqa: E741 -- the pose's origin, as in the formula above


def board_json(p: CalibViewParams) -> bytes:
    """The board description written beside the views (``calib/board.json``).

    Parameters
    ----------
    p : CalibViewParams
        The rendered board.

    Returns
    -------
    bytes
        JSON: ``cols``, ``rows`` (inner corners), ``square_mm``, ``border_mm``.
    """
    return json.dumps(
        {"cols": p.cols, "rows": p.rows, "square_mm": p.square_mm, "border_mm": p.border_mm},
        indent=2,
    ).encode()


def _rot(rx: float, ry: float, rz: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Ry @ Rx @ Rz


def board_outline(p: CalibViewParams) -> np.ndarray:
    """(4, 3) corners of the whole board (white border included), board frame, mm.

    Parameters
    ----------
    p : CalibViewParams
        The board.

    Returns
    -------
    (4, 3) float64 ndarray
        The outline's corners in the board's frame, mm.
    """
    sq, m = p.square_mm, p.border_mm
    x0, x1 = -sq - m, p.cols * sq + m
    y0, y1 = -sq - m, p.rows * sq + m
    return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)


def board_poses(
    p: CalibViewParams, cams: list[PinholeCamera], standoff: float, rng: np.random.Generator
) -> list[BoardPose]:
    """``p.views`` board poses fully visible in every camera, spread over the image, tilted.

    Positions cycle through a 3x3 grid of image regions (plus the centre); tilts are drawn
    up to ``max_tilt_deg`` about both in-plane axes with a small roll.

    Parameters
    ----------
    p : CalibViewParams
        The board and how many views, how tilted.
    cams : list of PinholeCamera
        Every camera the board must be fully visible in.
    standoff : float
        Distance from the rig to the board's centre, mm.
    rng : numpy.random.Generator
        The random source (the world's seed).

    Returns
    -------
    list of BoardPose
        One pose per view.
    """
    sq = p.square_mm
    centre_b = np.array([(p.cols - 1) * sq / 2, (p.rows - 1) * sq / 2, 0.0])
    outline = board_outline(p)
    grid = [(gx, gy) for gy in (-1, 0, 1) for gx in (-1, 0, 1)]
    order = [4] + [i for i in range(9) if i != 4]
    poses: list[BoardPose] = []
    tmax = np.radians(p.max_tilt_deg)
    attempts = 0
    while len(poses) < p.views:
        attempts += 1
        if attempts > 20000:
            raise RuntimeError("could not place the calibration board in view of both cameras")
        k = len(poses)
        gx, gy = grid[order[k % 9]]
        shrink = 1.0 if attempts % 50 < 25 else 0.6
        d = rng.uniform(0.8, 1.15) * standoff
        tanx = 0.5 * cams[0].width / cams[0].K[0, 0]
        tany = 0.5 * cams[0].height / cams[0].K[1, 1]
        nx = (gx * 0.42 + rng.uniform(-0.12, 0.12)) * shrink
        ny = (gy * 0.42 + rng.uniform(-0.12, 0.12)) * shrink
        point = np.array([nx * tanx * d, ny * tany * d, d])
        # alternate the tilt's dominant axis; keep at least some tilt in every view
        a = rng.uniform(0.35, 1.0) * tmax
        phi = rng.uniform(0, 2 * np.pi)
        rx, ry = a * np.sin(phi), a * np.cos(phi)
        rz = rng.uniform(-0.25, 0.25)
        R = _rot(rx, ry, rz)
        O = point - R @ centre_b  # noqa: E741 -- the board origin O of BoardPose
        world = outline @ R.T + O
        ok = True
        for cam in cams:
            col, row, z = cam.project(world)
            mx, my = 0.03 * cam.width, 0.03 * cam.height
            if not (
                np.all(z > 0)
                and np.all(col > mx)
                and np.all(col < cam.width - mx)
                and np.all(row > my)
                and np.all(row < cam.height - my)
            ):
                ok = False
                break
            # the board must face the camera
            n = R[:, 2]
            if abs(np.dot(n, (point - cam.C) / np.linalg.norm(point - cam.C))) < np.cos(
                np.radians(p.max_tilt_deg + 8)
            ):
                ok = False
                break
        if ok:
            poses.append(BoardPose(R, O))
    return poses


def _tri(x: np.ndarray, period: float) -> np.ndarray:
    """Integral of the square wave (+1 on [0, s), -1 on [s, 2s)), s = period / 2."""
    s = period / 2.0
    m = np.mod(x, period)
    return np.where(m < s, m, period - m)


def _filtered_wave(x: np.ndarray, w: np.ndarray, period: float) -> np.ndarray:
    w = np.maximum(w, 1e-6)
    return (_tri(x + 0.5 * w, period) - _tri(x - 0.5 * w, period)) / w


def _filtered_box(x: np.ndarray, w: np.ndarray, lo: float, hi: float) -> np.ndarray:
    w = np.maximum(w, 1e-6)
    return np.clip((x - lo) / w + 0.5, 0, 1) - np.clip((x - hi) / w + 0.5, 0, 1)


def render_board_linear(
    cam: PinholeCamera,
    rays: np.ndarray,
    pose: BoardPose,
    p: CalibViewParams,
    background: np.ndarray,
    light: float = 1.0,
) -> np.ndarray:
    """Linear grey image (H, W) float32 of the board in front of ``background``.

    Parameters
    ----------
    cam : PinholeCamera
        The camera.
    rays : (H * W, 3) float ndarray
        Its pixel rays (world frame).
    pose : BoardPose
        Where the board is.
    p : CalibViewParams
        The board.
    background : (H, W) float32 ndarray
        What is behind the board (linear grey).
    light : float
        The board's illumination (1 = nominal).

    Returns
    -------
    (H, W) float32 ndarray
        Linear grey image.
    """
    H, W = cam.height, cam.width
    img = background.copy()
    outline = board_outline(p) @ pose.R.T + pose.O
    col, row, _ = cam.project(outline)
    c0, c1 = int(max(0, np.floor(col.min()) - 4)), int(min(W, np.ceil(col.max()) + 5))
    r0, r1 = int(max(0, np.floor(row.min()) - 4)), int(min(H, np.ceil(row.max()) + 5))
    d = rays.reshape(H, W, 3)[r0:r1, c0:c1]
    n = pose.R[:, 2]
    t = ((pose.O - cam.C) @ n) / (d @ n)
    Q = cam.C + d * t[..., None] - pose.O
    bx = Q @ pose.R[:, 0]
    by = Q @ pose.R[:, 1]
    gx = np.hypot(*np.gradient(bx))
    gy = np.hypot(*np.gradient(by))
    sq = p.square_mm
    sw = _filtered_wave(bx, gx, 2 * sq) * _filtered_wave(by, gy, 2 * sq)
    checker = 0.5 + 0.5 * sw  # 1 = white
    inner = _filtered_box(bx, gx, -sq, p.cols * sq) * _filtered_box(by, gy, -sq, p.rows * sq)
    board = _filtered_box(bx, gx, -sq - p.border_mm, p.cols * sq + p.border_mm) * _filtered_box(
        by, gy, -sq - p.border_mm, p.rows * sq + p.border_mm
    )
    white, black = 0.82, 0.045
    refl = white - (white - black) * inner * (1.0 - checker)
    # room light: a little stronger on the side facing the ceiling lamp
    lamp = np.array([0.2, -0.8, -0.55])
    lamp /= np.linalg.norm(lamp)
    shade = light * (0.8 + 0.2 * abs(float(n @ lamp))) * (1.0 - 0.06 * (by / (p.rows * sq) - 0.5))
    sub = img[r0:r1, c0:c1]
    img[r0:r1, c0:c1] = (sub * (1 - board) + refl * shade * board).astype(np.float32)
    return img


def room_background(cam: PinholeCamera, seed: int) -> np.ndarray:
    """A dim, smooth room behind the board (linear grey, H x W float32).

    Parameters
    ----------
    cam : PinholeCamera
        The camera (its image size).
    seed : int
        Seeds the room's shading.

    Returns
    -------
    (H, W) float32 ndarray
        Linear grey.
    """
    rng = np.random.default_rng([seed, 4242])
    H, W = cam.height, cam.width
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    xx /= W
    yy /= H
    g = (
        0.16
        + 0.05 * np.sin(2.1 * xx + rng.uniform(0, 6))
        + 0.04 * np.cos(1.7 * yy + rng.uniform(0, 6))
    )
    return g.astype(np.float32)
