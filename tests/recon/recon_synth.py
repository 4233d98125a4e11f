"""A tiny analytic stereo structured-light renderer for the reconstruction unit tests.

Two pinhole cameras (toed in to converge at the stand-off, optional Brown–Conrady distortion)
and a pinhole projector showing the bctscan stripe slide look at a union of analytic surfaces
(planes, spheres). Every pixel is one exact ray–surface intersection; the slide's edges are
blurred analytically with erf (projector defocus), the image with a small Gaussian (camera
optics), then noise and 8-bit quantisation. Independent of ``bctscan.sim`` on purpose: the
pipeline is developed and unit-tested against geometry we can write down.

Frames: the *rig* frame is centred between the cameras (x right, y down, z forward). Ground
truth and the calibration are expressed in the LEFT camera frame, as the pipeline outputs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.special import erf

from bctscan.calib._format import StereoCalibration
from bctscan.rig._pattern import landmark_columns
from bctscan.rig._profile import StripePattern


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


@dataclass
class Plane:
    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    def intersect(self, o, d):
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        p = np.asarray(self.point, float)
        den = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((p - o) @ n) / den
        t = np.where(np.abs(den) > 1e-12, t, np.inf)
        return np.where(t > 1e-6, t, np.inf)

    def normal_at(self, x):
        n = np.asarray(self.normal, float)
        return np.broadcast_to(n / np.linalg.norm(n), x.shape)

    def distance(self, x):
        n = np.asarray(self.normal, float)
        n = n / np.linalg.norm(n)
        return np.abs((x - np.asarray(self.point, float)) @ n)


@dataclass
class Sphere:
    centre: tuple[float, float, float]
    radius: float

    def intersect(self, o, d):
        c = np.asarray(self.centre, float)
        oc = o - c
        b = np.einsum("...i,...i->...", d, oc)
        cc = np.einsum("...i,...i->...", oc, oc) - self.radius**2
        disc = b * b - cc
        sq = np.sqrt(np.maximum(disc, 0))
        t = -b - sq
        t = np.where(disc >= 0, t, np.inf)
        return np.where(t > 1e-6, t, np.inf)

    def normal_at(self, x):
        v = x - np.asarray(self.centre, float)
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    def distance(self, x):
        return np.abs(np.linalg.norm(x - np.asarray(self.centre, float), axis=-1) - self.radius)


@dataclass
class SynthRig:
    """Geometry and photometry of the analytic rig (rig frame, mm, px)."""

    width: int = 1200
    height: int = 800
    focal_px: float = 1800.0
    baseline_mm: float = 400.0
    standoff_mm: float = 1300.0
    distortion: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    projector_offset: tuple = (0.0, -60.0, 0.0)
    projector_fov_deg: float = 40.0
    pattern: StripePattern = field(default_factory=StripePattern)
    defocus_px: float = 0.8  # projector px
    camera_blur_px: float = 0.7
    noise: float = 0.008
    ambient: float = 0.04
    hotspot: float = 0.5
    gain: float = 0.85
    landmark: bool = True  # False: a slide without the wide black stripe (for the error test)

    def cameras(self):
        """(C, R_c2w, K, D) for left and right, in the rig frame."""
        th = np.arctan2(self.baseline_mm / 2, self.standoff_mm)
        K = np.array(
            [
                [self.focal_px, 0, self.width / 2 + 3.0],
                [0, self.focal_px, self.height / 2 - 2.0],
                [0, 0, 1],
            ]
        )
        D = np.asarray(self.distortion, float)
        left = (np.array([-self.baseline_mm / 2, 0, 0]), _rot_y(th), K, D)
        right = (np.array([self.baseline_mm / 2, 0, 0]), _rot_y(-th), K.copy(), D.copy())
        return left, right

    def extrinsics(self):
        """R, T with x_right = R x_left + T."""
        (cl, rl, _, _), (cr, rr, _, _) = self.cameras()
        R = rr.T @ rl
        T = rr.T @ (cl - cr)
        return R, T

    def to_left(self, xw):
        (cl, rl, _, _), _ = self.cameras()
        return (xw - cl) @ rl  # == rl.T @ (x - cl)

    @property
    def projector_focal(self) -> float:
        return (self.pattern.width / 2) / np.tan(np.radians(self.projector_fov_deg / 2))


def calibration_for(rig: SynthRig) -> StereoCalibration:
    """The exact calibration of the analytic rig (true intrinsics/extrinsics)."""
    (_, _, K1, D1), (_, _, K2, D2) = rig.cameras()
    R, T = rig.extrinsics()
    size = (rig.width, rig.height)
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(K1, D1, K2, D2, size, R, T.reshape(3, 1), alpha=0)
    return StereoCalibration(
        image_size=size,
        K1=K1,
        D1=D1,
        K2=K2,
        D2=D2,
        R=R,
        T=T,
        R1=R1,
        R2=R2,
        P1=P1,
        P2=P2,
        Q=Q,
        rms_px=0.0,
    )


def _slide_intensity(
    pattern: StripePattern, u: np.ndarray, sigma: float, landmark: bool = True
) -> np.ndarray:
    """Blurred slide (0 black, 1 white) at continuous slide columns ``u``."""
    p = float(pattern.period_px)
    ph = float(pattern.phase_px)
    lo, hi = landmark_columns(pattern)
    k0 = np.floor((u - ph) / p)
    out = np.zeros_like(u)
    s = max(sigma, 1e-3) * np.sqrt(2)
    for dk in range(-3, 4):
        k = k0 + dk
        a = ph + k * p + p / 2
        b = ph + (k + 1) * p
        keep = (a >= 0) & (b <= pattern.width)
        if landmark:
            keep &= ~((a < hi) & (b > lo))
        out += np.where(keep, 0.5 * (erf((u - a) / s) - erf((u - b) / s)), 0.0)
    return out


def _pixel_rays(K, D, R_c2w, width, height):
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
    if np.any(D):
        und = cv2.undistortPoints(pts, K, D).reshape(-1, 2)
    else:
        und = np.stack([(pts[:, 0, 0] - K[0, 2]) / K[0, 0], (pts[:, 0, 1] - K[1, 2]) / K[1, 1]], -1)
    d = np.concatenate([und, np.ones((und.shape[0], 1))], 1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return (d @ R_c2w.T).reshape(height, width, 3)


def _cast(surfaces, o, d):
    ts = np.stack([s.intersect(o, d) for s in surfaces], 0)
    idx = np.argmin(ts, 0)
    t = np.take_along_axis(ts, idx[None], 0)[0]
    return t, idx


def render(rig: SynthRig, surfaces, *, seed: int = 0, albedo=None, saturate: float | None = None):
    """Render the stereo pair.

    Returns
    -------
    left, right : (H, W) uint8
    truth : dict with ``points`` (H, W, 3) float64 true points per left pixel (left camera
        frame, NaN where no lit surface) and ``lit`` (H, W) bool.
    """
    rng = np.random.default_rng(seed)
    P = np.asarray(rig.projector_offset, float)
    fp = rig.projector_focal
    cpx, cpy = rig.pattern.width / 2, rig.pattern.height / 2
    images, truth = [], {}
    for i, (C, Rc, K, D) in enumerate(rig.cameras()):
        d = _pixel_rays(K, D, Rc, rig.width, rig.height)
        o = np.broadcast_to(C, d.shape)
        t, idx = _cast(surfaces, o, d)
        hit = np.isfinite(t)
        X = o + d * np.where(hit, t, 0)[..., None]
        # projector
        v = X - P
        dist = np.linalg.norm(v, axis=-1)
        vd = v / np.maximum(dist, 1e-9)[..., None]
        tp, _ = _cast(surfaces, np.broadcast_to(P, vd.shape), vd)
        lit = hit & (np.abs(tp - dist) < 1e-3 * dist) & (v[..., 2] > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            up = fp * v[..., 0] / v[..., 2] + cpx
            vp = fp * v[..., 1] / v[..., 2] + cpy
        lit &= (up > 0) & (up < rig.pattern.width) & (vp > 0) & (vp < rig.pattern.height)
        n = np.zeros_like(X)
        for k, s in enumerate(surfaces):
            m = hit & (idx == k)
            n[m] = s.normal_at(X[m])
        cos_p = np.clip(-(n * vd).sum(-1), 0, 1)
        r = np.hypot((up - cpx) / cpx, (vp - cpy) / cpx)
        hot = 1.0 - rig.hotspot * np.clip(r, 0, 1) ** 2
        stripes = _slide_intensity(
            rig.pattern, np.where(lit, up, 0.0), rig.defocus_px, rig.landmark
        )
        a = np.full(t.shape, 0.7) if albedo is None else albedo(rig.to_left(X))
        img = np.where(hit, a * (rig.ambient + np.where(lit, hot * cos_p * stripes, 0.0)), 0.02)
        img = img * rig.gain
        if rig.camera_blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), rig.camera_blur_px)
        img = img + rng.normal(0, rig.noise, img.shape)
        if saturate is not None:
            img = img * saturate
        # an sRGB tone curve, as a DSLR's JPEG engine applies (the pipeline undoes it)
        x = np.clip(img, 0.0, 1.0)
        img = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
        images.append(np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
        truth[f"slide_u_{'left' if i == 0 else 'right'}"] = np.where(lit, up, np.nan)
        if i == 0:
            pts = rig.to_left(X)
            pts[~lit] = np.nan
            truth.update({"points": pts, "lit": lit})
    return images[0], images[1], truth


def surface_distance(rig: SynthRig, surfaces, points_left: np.ndarray) -> np.ndarray:
    """Distance (mm) from points in the left camera frame to the union of surfaces."""
    (cl, rl, _, _), _ = rig.cameras()
    xw = points_left @ rl.T + cl
    return np.min(np.stack([s.distance(xw) for s in surfaces], 0), 0)


def plane_scene(rig: SynthRig, tilt=(0.15, 0.05)):
    z = rig.standoff_mm
    return [Plane((0, 0, z), (-tilt[0], -tilt[1], -1.0))]


def torso_scene(rig: SynthRig):
    """A chest wall (plane) with two embedded spheres (breasts): occlusions under them."""
    z = rig.standoff_mm + 60
    return [
        Plane((0, 0, z), (0.0, 0.05, -1.0)),
        Sphere((-95, 40, z + 10), 90.0),
        Sphere((95, 40, z + 10), 90.0),
    ]


class Scene:
    """A rendered analytic scene: rig, surfaces, the pair, the truth, the exact calibration."""

    def __init__(self, rig, surfaces, left, right, truth, calib):
        self.rig, self.surfaces, self.left, self.right, self.truth, self.calib = (
            rig,
            surfaces,
            left,
            right,
            truth,
            calib,
        )


def make_scene(kind: str, **rig_kw) -> Scene:
    """Render ``"torso"`` or ``"plane"`` with a :class:`SynthRig` built from ``rig_kw``."""
    rig = SynthRig(**rig_kw)
    surfaces = torso_scene(rig) if kind == "torso" else plane_scene(rig)
    left, right, truth = render(rig, surfaces)
    return Scene(rig, surfaces, left, right, truth, calibration_for(rig))
