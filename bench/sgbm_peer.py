"""OpenCV StereoSGBM as the peer of the stripe pipeline (used by ``bench_pipeline.py``).

The pieces the benchmark shares between its parameter sweep (in process) and its timed run
(a fresh child process):

- :class:`SgbmConfig`: one matcher configuration (mode, block, P1/P2 scaling, uniqueness,
  disparity search range);
- :func:`lit_mask`: the lit stripe area of a stripe image, the same test for both methods;
- :func:`true_disparity_range`: the true disparities of the whole scene (the visible torso
  and the backdrop behind it) in the rectified frame, and :func:`search_range` from it;
- :func:`sgbm_points`: rectified pair -> masked disparities -> 3D points (``Q``), in the
  original left camera frame like the pipeline's output.

Run as a script it is the timed child: files in, points out::

    python bench/sgbm_peer.py LEFT RIGHT CALIB.json CONFIG.json OUT.ply

prints one JSON line: ``seconds`` (reading the images to the PLY on disk), per-step
``timings``, ``points`` and ``maxrss_kb`` (the child's own VmHWM).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np

#: Matcher modes swept: 5-path single pass, 3-way (4 paths, multithreaded), full 8-path.
MODES = {
    "SGBM": cv2.STEREO_SGBM_MODE_SGBM,
    "3WAY": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "HH": cv2.STEREO_SGBM_MODE_HH,
}

#: Lit-mask threshold: local max-min contrast above this fraction of its 99th percentile.
LIT_REL_THRESHOLD = 0.2


@dataclass(frozen=True)
class SgbmConfig:
    """One StereoSGBM configuration on grey images (``c = 1`` channel).

    Attributes
    ----------
    mode : {"SGBM", "3WAY", "HH"}
    block : int
        Odd block size, px.
    p_scale : float
        ``P1 = 8 * b^2 * p_scale``, ``P2 = 32 * b^2 * p_scale`` (OpenCV's suggested values at 1).
    uniqueness : int
        ``uniquenessRatio``, percent.
    min_disparity, num_disparities : int
        Search range (``num_disparities`` a multiple of 16).
    speckle_window, speckle_range : int
        Speckle filter (``speckleRange`` in px; OpenCV multiplies it by 16).
    disp12_max_diff : int
        Left-right check tolerance, px.
    """

    mode: str = "3WAY"
    block: int = 5
    p_scale: float = 1.0
    uniqueness: int = 10
    min_disparity: int = 0
    num_disparities: int = 16
    speckle_window: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1

    @property
    def P1(self) -> int:
        return int(round(8 * self.block**2 * self.p_scale))

    @property
    def P2(self) -> int:
        return int(round(32 * self.block**2 * self.p_scale))

    @property
    def label(self) -> str:
        return f"{self.mode} b{self.block} P x{self.p_scale:g} u{self.uniqueness}"

    def matcher(self):
        """The ``cv2.StereoSGBM`` object."""
        return cv2.StereoSGBM_create(
            minDisparity=self.min_disparity,
            numDisparities=self.num_disparities,
            blockSize=self.block,
            P1=self.P1,
            P2=self.P2,
            disp12MaxDiff=self.disp12_max_diff,
            uniquenessRatio=self.uniqueness,
            speckleWindowSize=self.speckle_window,
            speckleRange=self.speckle_range,
            mode=MODES[self.mode],
        )

    def hh_bytes(self, width: int, height: int) -> int:
        """Cost and aggregation volumes of the 8-path mode, bytes (0 for the other modes).

        Two int16 arrays of ``W' x H x D``, ``W'`` the columns that have the whole search
        range in the right image (as OpenCV sizes them; measured VmHWM at 1504 x 1000, 368
        disparities: 1.66 GiB for an estimate of 1.62 GB).
        """
        if self.mode != "HH":
            return 0
        d_max = self.min_disparity + self.num_disparities
        cols = width + min(self.min_disparity, 0) - max(d_max, 0)
        return 4 * max(cols, 0) * height * self.num_disparities

    def at_scale(self, s: float, *, block: bool = True, speckle: bool = True) -> SgbmConfig:
        """The same matcher for images scaled by ``s``: the block (``block``) and the speckle
        area and left-right tolerance (``speckle``) follow the scene."""
        out = self
        if block:
            out = replace(out, block=max(3, int(round(self.block * s)) | 1))
        if speckle:
            out = replace(
                out,
                speckle_window=int(round(self.speckle_window * s * s)),
                disp12_max_diff=max(1, int(round(self.disp12_max_diff * s))),
            )
        return out

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> SgbmConfig:
        return cls(**json.loads(text))


def lit_mask(
    grey: np.ndarray, period_px: float | None = None, *, rel: float = LIT_REL_THRESHOLD
) -> np.ndarray:
    """The lit stripe area of a stripe image (no white-slide image needed).

    Local contrast = running max - running min of the (sigma 1 px) smoothed image over a
    square of ``2 * round(P) + 1`` px (about two stripe periods ``P``, so it always holds a
    white and a black stripe); lit where the contrast exceeds ``rel`` times its 99th
    percentile. The running max/min spreads the lit area by one window beyond its edge (onto
    the backdrop): an erosion with the same window takes that back.

    Parameters
    ----------
    grey : (M, N) uint8/uint16/float ndarray
    period_px : float, optional
        Stripe period; measured with :func:`bctscan.recon.measure_stripes` when omitted.
    rel : float

    Returns
    -------
    (M, N) uint8 ndarray, 1 = lit
    """
    from bctscan.io import to_float01
    from bctscan.recon import measure_stripes

    f = to_float01(grey)
    if period_px is None:
        period_px = measure_stripes(f).period_px
    r = max(1, int(round(period_px)))
    k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * r + 1, 2 * r + 1))
    g = cv2.GaussianBlur(f, (0, 0), 1.0)
    c = cv2.dilate(g, k)
    c -= cv2.erode(g, k)
    # the percentile of a decimated copy: the same number, 16x cheaper
    thr = rel * float(np.percentile(c[::4, ::4], 99))
    return cv2.erode((c > thr).view(np.uint8), k)


def rectified_disparity(
    points: np.ndarray, rect
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Project original-left-frame points through the rectification.

    Returns
    -------
    x_left, y, x_right, disparity : (P,) ndarrays, rectified px (``disparity = x_left - x_right``)
    """
    X = np.asarray(points, np.float64) @ rect.R1.T
    h = np.c_[X, np.ones(len(X))]
    a, b = h @ rect.P1.T, h @ rect.P2.T
    xl, y, xr = a[:, 0] / a[:, 2], a[:, 1] / a[:, 2], b[:, 0] / b[:, 2]
    return xl, y, xr, xl - xr


def backdrop_points(capture: Path, truth, stride: int = 4) -> np.ndarray:
    """Points of the backdrop seen by the left camera where it misses the subject, left frame, mm.

    The virtual rig's black cloth behind the subject is not in the ground truth; its plane
    comes from the scene (``scene.json``, seed and scale from ``capture.json``).
    """
    from bctscan.sim import World, load_scene

    meta = json.loads((Path(capture) / "capture.json").read_text()).get("meta", {})
    world = World(
        load_scene(Path(capture) / "scene.json"),
        int(meta.get("seed", 0)),
        float(meta.get("scale", 1.0)),
    )
    cam = world.rig.left
    q0, n = world.backdrop(cam)
    q0c, nc = cam.to_camera(q0), cam.R @ n
    H, W = truth.visible.shape
    gy, gx = np.mgrid[0:H:stride, 0:W:stride]
    pix = np.stack([gx, gy], -1).reshape(-1, 1, 2).astype(np.float64)
    ray = np.c_[cv2.undistortPoints(pix, truth.K1, truth.D1).reshape(-1, 2), np.ones(pix.shape[0])]
    miss = ~np.isfinite(truth.points[::stride, ::stride].reshape(-1, 3)).all(1)
    ray = ray[miss]
    t = (q0c @ nc) / (ray @ nc)
    return ray[t > 0] * t[t > 0, None]


def true_disparity_range(truth, rect, backdrop: np.ndarray | None = None) -> dict:
    """Min/max true disparity, rectified frame, of the visible truth and of the backdrop.

    Only points landing inside both rectified images count.

    Returns
    -------
    dict
        ``torso``: (min, max) over the truth's ``visible`` pixels; ``backdrop``: (min, max)
        or None; ``scene``: the union.
    """
    w, h = rect.size

    def rng(P):
        xl, y, xr, d = rectified_disparity(P, rect)
        ok = (
            np.isfinite(d)
            & (xl >= 0)
            & (xl <= w - 1)
            & (xr >= 0)
            & (xr <= w - 1)
            & (y >= 0)
            & (y <= h - 1)
        )
        return (float(d[ok].min()), float(d[ok].max())) if ok.any() else None

    P = np.asarray(truth.points, np.float64)[np.asarray(truth.visible, bool)]
    torso = rng(P[np.isfinite(P).all(1)])
    back = rng(backdrop) if backdrop is not None and len(backdrop) else None
    parts = [r for r in (torso, back) if r is not None]
    scene = (min(r[0] for r in parts), max(r[1] for r in parts))
    return {"torso": torso, "backdrop": back, "scene": scene}


def search_range(
    d_range: tuple[float, float], margin_frac: float = 0.05, min_margin_px: float = 8.0
) -> tuple[int, int]:
    """``(minDisparity, numDisparities)`` covering ``d_range`` plus a margin, in steps of 16.

    The margin is ``margin_frac`` of the span, at least ``min_margin_px``.
    """
    lo, hi = d_range
    m = max(min_margin_px, margin_frac * (hi - lo))
    dmin = int(np.floor((lo - m) / 16.0)) * 16
    dmax = int(np.ceil((hi + m) / 16.0)) * 16
    return dmin, max(16, dmax - dmin)


def sgbm_points(
    left: np.ndarray,
    right: np.ndarray,
    rect,
    cfg: SgbmConfig,
    lit: np.ndarray | None,
    *,
    rectified: tuple | None = None,
    times: dict | None = None,
) -> np.ndarray:
    """StereoSGBM on the rectified pair; lit, valid disparities -> (P, 3) mm, original left frame.

    Parameters
    ----------
    left, right : (M, N) uint8 ndarray
        Original (unrectified) grey images.
    rect : bctscan.recon.Rectification
    cfg : SgbmConfig
    lit : (M, N) uint8 ndarray or None
        Lit mask of the original left image (:func:`lit_mask`); None keeps every pixel.
    rectified : (left_r, right_r, lit_r), optional
        Already rectified images and mask (the sweep reuses them).
    times : dict, optional
        Filled with seconds per step.
    """
    from bctscan.recon import rectify

    t = times if times is not None else {}
    t0 = time.perf_counter()
    if rectified is None:
        lr = rectify(left, rect, "left", interpolation=cv2.INTER_LINEAR)
        rr = rectify(right, rect, "right", interpolation=cv2.INTER_LINEAR)
        mr = (
            rectify(lit, rect, "left", interpolation=cv2.INTER_NEAREST) if lit is not None else None
        )
    else:
        lr, rr, mr = rectified
    t1 = time.perf_counter()
    d16 = cfg.matcher().compute(lr, rr)
    t2 = time.perf_counter()
    valid = d16 >= cfg.min_disparity * 16  # OpenCV marks misses as (minDisparity - 1) * 16
    if mr is not None:
        valid &= mr > 0
    xyz = cv2.reprojectImageTo3D(d16.astype(np.float32) * np.float32(1 / 16), rect.Q)
    pts = xyz[valid].astype(np.float64)
    pts = pts[np.isfinite(pts).all(1)] @ rect.R1  # rectified -> original left frame (R1^T p)
    t3 = time.perf_counter()
    t.update({"rectify": t1 - t0, "match": t2 - t1, "reproject": t3 - t2})
    return pts


def _vmhwm_kb() -> int:
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    try:
        with open("/proc/self/status") as fh:
            peak = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
    except (OSError, StopIteration):
        pass
    return peak


def _child(argv: list[str]) -> int:
    """Timed run: read both images, rectify, lit mask, match, reproject, write the PLY."""
    # A child started by fork+exec inherits the parent's peak RSS: reset it first.
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass
    from bctscan.calib import StereoCalibration
    from bctscan.io import read_image
    from bctscan.recon import ply_bytes, rectification

    left_p, right_p, calib_p, cfg_p, out_p = argv
    cal = StereoCalibration.load(calib_p)
    cfg = SgbmConfig.from_json(Path(cfg_p).read_text())
    times: dict = {}
    t0 = time.perf_counter()
    left = read_image(left_p, grey=True)
    right = read_image(right_p, grey=True)
    t1 = time.perf_counter()
    rect = rectification(cal)
    t2 = time.perf_counter()
    lit = lit_mask(left)
    t3 = time.perf_counter()
    pts = sgbm_points(left, right, rect, cfg, lit, times=times)
    t4 = time.perf_counter()
    Path(out_p).write_bytes(ply_bytes(pts, np.zeros((0, 3), np.int32)))
    t5 = time.perf_counter()
    times = {"read": t1 - t0, "rect_maps": t2 - t1, "lit_mask": t3 - t2, **times, "write": t5 - t4}
    print(
        json.dumps(
            {
                "seconds": t5 - t0,
                "timings": times,
                "points": int(pts.shape[0]),
                "maxrss_kb": _vmhwm_kb(),
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
