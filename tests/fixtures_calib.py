"""Session fixtures for calibrations estimated from rendered chessboards.

- ``calib_default`` / ``calib_small``: :class:`~bctscan.calib.StereoCalibration` estimated
  from the ``calib/`` views of the ``sim_default`` / ``sim_small`` capture folders (the
  virtual rig's chessboards), never from the true parameters. The JSON is cached beside the
  cached scene (``<scene folder>.calib-<key>.json``; the capture folder itself is read-only),
  keyed by the views' checksums and the calibration code, so a changed scene or a changed
  calibration code recalibrates.
- ``synthetic_stereo_boards``: this module's own, independent chessboard renderer (known
  K, distortion, R, T), so that the calibration can be tested without the virtual rig.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

import bctscan.calib
from bctscan._cvcompat import undistort_points
from bctscan.calib import StereoCalibration


# --------------------------------------------------------------------------------------------
# calibrations of the virtual rig's capture folders
# --------------------------------------------------------------------------------------------
def _calib_code_key() -> str:
    h = hashlib.sha256()
    for p in sorted(Path(bctscan.calib.__file__).parent.glob("*.py")):
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def calib_cache_path(capture_dir: str | Path) -> Path:
    """Where the calibration of a capture folder's ``calib/`` views is cached (beside it)."""
    capture_dir = Path(capture_dir)
    calib = capture_dir / "calib"
    h = hashlib.sha256(_calib_code_key().encode())
    for p in sorted(calib.glob("*_*.jpg")) + [calib / "board.json"]:
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return capture_dir.parent / f"{capture_dir.name}.calib-{h.hexdigest()[:12]}.json"


def calibrate_capture(capture_dir: str | Path) -> StereoCalibration:
    """Calibrate from a virtual capture folder's ``calib/`` views, cached beside the folder."""
    capture_dir = Path(capture_dir)
    cache = calib_cache_path(capture_dir)
    if cache.is_file():
        try:
            return StereoCalibration.load(cache)
        except Exception:  # noqa: BLE001 - a damaged cache is simply rebuilt
            cache.unlink(missing_ok=True)
    from bctscan.validate import calibrate_capture as estimate

    cal = estimate(capture_dir)  # the app's and the validation run's rule
    for old in capture_dir.parent.glob(f"{capture_dir.name}.calib-*.json"):
        old.unlink(missing_ok=True)
    cal.save(cache)
    return cal


@pytest.fixture(scope="session")
def calib_default(sim_default) -> StereoCalibration:
    """Stereo calibration estimated from the default scene's rendered chessboards."""
    return calibrate_capture(sim_default)


@pytest.fixture(scope="session")
def calib_small(sim_small) -> StereoCalibration:
    """Stereo calibration estimated from the small scene's rendered chessboards."""
    return calibrate_capture(sim_small)


# --------------------------------------------------------------------------------------------
# an independent synthetic chessboard stereo renderer
# --------------------------------------------------------------------------------------------
def _rot_y(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


@dataclass
class SyntheticRig:
    """Two pinhole cameras with Brown–Conrady distortion; ``x_right = R @ x_left + T`` (mm)."""

    size: tuple[int, int]
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray

    @classmethod
    def default(cls, scale: float = 0.5, baseline_mm: float = 400.0, standoff_mm: float = 1300.0):
        """The paper's rig (D70s + 35 mm, 400 mm baseline, converging at 1.3 m), scaled."""
        w, h = round(3008 * scale), round(2000 * scale)
        f = 35.0 / 7.88e-3 * scale
        K1 = np.array([[f, 0, w / 2 + 6 * scale], [0, f * 1.0005, h / 2 - 4 * scale], [0, 0, 1]])
        K2 = np.array(
            [[f * 1.004, 0, w / 2 - 5 * scale], [0, f * 1.0045, h / 2 + 3 * scale], [0, 0, 1]]
        )
        D1 = np.array([-0.08, 0.06, 0.0004, -0.0003, 0.0])
        D2 = np.array([-0.07, 0.05, -0.0002, 0.0005, 0.0])
        toe = np.degrees(np.arctan2(baseline_mm / 2, standoff_mm))
        Rl, Rr = _rot_y(-toe), _rot_y(toe)  # rig -> camera
        Cl, Cr = np.array([-baseline_mm / 2, 0, 0]), np.array([baseline_mm / 2, 0, 0])
        R = Rr @ Rl.T
        T = Rr @ (Cl - Cr)
        return cls((w, h), K1, D1, K2, D2, R, T)

    def cameras(self):
        """(K, D, R_from_left, T_from_left) for the left and the right camera."""
        return [(self.K1, self.D1, np.eye(3), np.zeros(3)), (self.K2, self.D2, self.R, self.T)]


@dataclass
class SyntheticBoards:
    """Rendered views (files) with the truth they came from."""

    folder: Path
    rig: SyntheticRig
    cols: int
    rows: int
    square_mm: float
    left: list[Path] = field(default_factory=list)
    right: list[Path] = field(default_factory=list)
    poses: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # board -> left cam


def _undistort_map(K, D, size, step=8):
    """Normalised undistorted (x, y) for every pixel, (H, W, 2) float64.

    Exact on a grid, bilinear between.
    """
    w, h = size
    xs = np.arange(-2 * step, w + 3 * step, step, dtype=np.float64)
    ys = np.arange(-2 * step, h + 3 * step, step, dtype=np.float64)
    gx, gy = np.meshgrid(xs, ys)
    und = undistort_points(
        np.stack([gx, gy], -1).reshape(-1, 1, 2),
        K,
        D,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12),
    ).reshape(len(ys), len(xs), 2)
    rr, cc = np.meshgrid(
        (np.arange(h) + 2 * step) / step, (np.arange(w) + 2 * step) / step, indexing="ij"
    )
    return np.stack([map_coordinates(und[..., k], [rr, cc], order=1) for k in range(2)], -1)


def _board_texture(cols, rows, square_mm, texel_mm, margin_squares=0.8):
    """Board image, its texel size (mm) and the texture position (mm) of the first inner corner.

    The texel is ``square_mm / n`` exactly and the margin a whole number of texels, so every
    square edge falls on a texel boundary (no half-texel bias).
    """
    n = max(4, int(round(square_mm / texel_mm)))
    m = int(round(margin_squares * n))
    sq = np.indices(((rows + 1) * n, (cols + 1) * n)) // n
    board = np.where((sq[0] + sq[1]) % 2 == 0, 25.0, 225.0).astype(np.float32)
    tex = np.full(((rows + 1) * n + 2 * m, (cols + 1) * n + 2 * m), 225.0, np.float32)
    tex[m : m + board.shape[0], m : m + board.shape[1]] = board
    tex = cv2.GaussianBlur(tex, (0, 0), 1.0)
    texel = square_mm / n
    return tex, texel, (m + n) * texel


def render_stereo_boards(
    folder: Path,
    rig: SyntheticRig,
    n_views: int = 14,
    cols: int = 9,
    rows: int = 6,
    square_mm: float = 30.0,
    seed: int = 0,
    suffix: str = ".jpg",
    max_tilt_deg: float = 40.0,
    spread: float = 0.7,
) -> SyntheticBoards:
    """Render ``n_views`` chessboard pairs seen by ``rig`` into ``folder`` (left_NN / right_NN).

    Poses are drawn so the whole board (with its margin) is inside both images, at 1.0-1.6 m,
    tilted up to ``max_tilt_deg`` either way, aimed at points spread over the central
    ``spread`` fraction of the picture.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    w, h = rig.size
    maps = [_undistort_map(K, D, rig.size) for K, D, _, _ in rig.cameras()]
    f_px = rig.K1[0, 0]
    tex, texel, origin = _board_texture(cols, rows, square_mm, 1300.0 / f_px / 2.0)  # ~2 texels/px
    out = SyntheticBoards(folder, rig, cols, rows, square_mm)
    corners = np.zeros(((rows + 2) * (cols + 2), 3))
    g = np.mgrid[-1 : cols + 1, -1 : rows + 1].T.reshape(-1, 2) * square_mm
    corners[:, :2] = g
    bg_rng = np.random.default_rng(seed + 1000)
    i = 0
    attempts = 0
    while i < n_views:
        attempts += 1
        assert attempts < 5000, "cannot place the board"
        z = rng.uniform(1000, 1600)
        # aim somewhere across the common field of view
        u = rng.uniform(0.5 - spread / 2, 0.5 + spread / 2) * w
        v = rng.uniform(0.5 - spread / 2, 0.5 + spread / 2) * h
        ray = np.linalg.solve(rig.K1, [u, v, 1.0])
        centre = ray / ray[2] * z
        tilt = rng.uniform(-max_tilt_deg, max_tilt_deg, size=2)
        roll = rng.uniform(-15, 15)
        Rb = cv2.Rodrigues(np.radians([tilt[1], tilt[0], roll]))[0]
        tb = centre - Rb @ np.array([(cols - 1) * square_mm / 2, (rows - 1) * square_mm / 2, 0])
        ok = True
        for K, D, Rc, Tc in rig.cameras():
            Rcb, tcb = Rc @ Rb, Rc @ tb + Tc
            p, _ = cv2.projectPoints(corners, cv2.Rodrigues(Rcb)[0], tcb, K, D)
            p = p.reshape(-1, 2)
            if p.min() < 10 or p[:, 0].max() > w - 10 or p[:, 1].max() > h - 10:
                ok = False
                break
        if not ok:
            continue
        for side, (_K, _D, Rc, Tc), nmap in zip(("left", "right"), rig.cameras(), maps):
            Rcb, tcb = Rc @ Rb, Rc @ tb + Tc
            H = np.column_stack([Rcb[:, 0], Rcb[:, 1], tcb])
            Hi = np.linalg.inv(H)
            x, y = nmap[..., 0], nmap[..., 1]
            den = Hi[2, 0] * x + Hi[2, 1] * y + Hi[2, 2]
            bx = (Hi[0, 0] * x + Hi[0, 1] * y + Hi[0, 2]) / den
            by = (Hi[1, 0] * x + Hi[1, 1] * y + Hi[1, 2]) / den
            mx = ((bx + origin) / texel - 0.5).astype(np.float32)
            my = ((by + origin) / texel - 0.5).astype(np.float32)
            img = cv2.remap(
                tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1
            )
            bg = 95 + 30 * np.sin(np.arange(w)[None, :] / 97.0 + i) * np.cos(
                np.arange(h)[:, None] / 131.0
            )
            img = np.where(img < 0, bg, img)
            img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7)
            img = img + bg_rng.normal(0, 2.0, img.shape)
            img8 = np.clip(img, 0, 255).astype(np.uint8)
            path = folder / f"{side}_{i + 1:02d}{suffix}"
            cv2.imwrite(str(path), img8, [cv2.IMWRITE_JPEG_QUALITY, 95] if suffix == ".jpg" else [])
            (out.left if side == "left" else out.right).append(path)
        out.poses.append((Rb, tb))
        i += 1
    return out


@pytest.fixture(scope="session")
def synthetic_stereo_boards(tmp_path_factory) -> SyntheticBoards:
    """14 rendered 1504x1000 chessboard pairs (9x6 inner corners, 30 mm) with known truth."""
    return render_stereo_boards(
        tmp_path_factory.mktemp("synthetic_boards"), SyntheticRig.default(0.5)
    )
