"""Rendered ChArUco stereo photographs with known cameras (no real ChArUco photographs here).

The board image comes from ``cv2.aruco.CharucoBoard.generateImage``; every camera pixel is
traced through the lens (exact inverse distortion on a grid, bilinear between) onto the board
plane and samples the board there, as :func:`fixtures_calib.render_stereo_boards` does for the
chessboard. Poses are drawn so that the board is partly outside the picture in some views.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from bctscan.calib import CharucoSpec
from tests.fixtures_calib import SyntheticRig, _undistort_map


@dataclass
class CharucoRender:
    folder: Path
    rig: SyntheticRig
    spec: CharucoSpec
    legacy: bool
    left: list[Path] = field(default_factory=list)
    right: list[Path] = field(default_factory=list)
    partial: int = 0  # views with some board corners outside an image


def render_charuco_pairs(
    folder: Path,
    rig: SyntheticRig,
    spec: CharucoSpec,
    *,
    n_views: int = 12,
    seed: int = 0,
    legacy: bool = False,
    texels_per_mm: float = 3.0,
    max_tilt_deg: float = 40.0,
    noise: float = 2.0,
    blur_px: float = 0.8,
) -> CharucoRender:
    """Render ``n_views`` pairs ``left_NN.png`` / ``right_NN.png`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    board = spec.board(legacy)
    margin = int(round(0.5 * spec.square_mm * texels_per_mm))
    wt = int(round(spec.cols * spec.square_mm * texels_per_mm)) + 2 * margin
    ht = int(round(spec.rows * spec.square_mm * texels_per_mm)) + 2 * margin
    tex = board.generateImage((wt, ht), marginSize=margin, borderBits=1).astype(np.float32)
    tex = 25.0 + tex * (200.0 / 255.0)
    tex = cv2.GaussianBlur(tex, (0, 0), 0.7)
    margin_mm = margin / texels_per_mm
    w, h = rig.size
    maps = [_undistort_map(K, D, rig.size) for K, D, _, _ in rig.cameras()]
    out = CharucoRender(folder, rig, spec, legacy)
    corners = board.getChessboardCorners().astype(np.float64)
    bw, bh = spec.cols * spec.square_mm, spec.rows * spec.square_mm
    noise_rng = np.random.default_rng(seed + 77)
    i = attempts = 0
    while i < n_views:
        attempts += 1
        assert attempts < 5000, "cannot place the board"
        z = rng.uniform(900, 1500)
        u = rng.uniform(0.05, 0.95) * w
        v = rng.uniform(0.05, 0.95) * h
        ray = np.linalg.solve(rig.K1, [u, v, 1.0])
        centre = ray / ray[2] * z
        tilt = rng.uniform(-max_tilt_deg, max_tilt_deg, size=2)
        Rb = cv2.Rodrigues(np.radians([tilt[1], tilt[0], rng.uniform(-20, 20)]))[0]
        tb = centre - Rb @ np.array([bw / 2, bh / 2, 0])
        inside = []
        for K, D, Rc, Tc in rig.cameras():
            Rcb, tcb = Rc @ Rb, Rc @ tb + Tc
            p, _ = cv2.projectPoints(corners, cv2.Rodrigues(Rcb)[0], tcb, K, D)
            p = p.reshape(-1, 2)
            inside.append((p[:, 0] > 5) & (p[:, 0] < w - 5) & (p[:, 1] > 5) & (p[:, 1] < h - 5))
        both = inside[0] & inside[1]
        if both.mean() < 0.35:
            continue
        if not inside[0].all() or not inside[1].all():
            out.partial += 1
        for side, (_K, _D, Rc, Tc), nmap in zip(("left", "right"), rig.cameras(), maps):
            Rcb, tcb = Rc @ Rb, Rc @ tb + Tc
            Hi = np.linalg.inv(np.column_stack([Rcb[:, 0], Rcb[:, 1], tcb]))
            x, y = nmap[..., 0], nmap[..., 1]
            den = Hi[2, 0] * x + Hi[2, 1] * y + Hi[2, 2]
            bx = (Hi[0, 0] * x + Hi[0, 1] * y + Hi[0, 2]) / den
            by = (Hi[1, 0] * x + Hi[1, 1] * y + Hi[1, 2]) / den
            mx = ((bx + margin_mm) * texels_per_mm - 0.5).astype(np.float32)
            my = ((by + margin_mm) * texels_per_mm - 0.5).astype(np.float32)
            img = cv2.remap(
                tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1
            )
            bg = 100 + 30 * np.sin(np.arange(w)[None, :] / 83.0 + i) * np.cos(
                np.arange(h)[:, None] / 117.0
            )
            img = np.where(img < 0, bg, img)
            img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur_px)
            img = img + noise_rng.normal(0, noise, img.shape)
            path = folder / f"{side}_{i + 1:02d}.png"
            cv2.imwrite(str(path), np.clip(img, 0, 255).astype(np.uint8))
            (out.left if side == "left" else out.right).append(path)
        i += 1
    return out
